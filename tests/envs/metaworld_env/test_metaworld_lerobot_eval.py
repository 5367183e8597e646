"""Slow: the Meta-World env through LeRobot's own CLIs. Expert demos recorded through the env
train a tiny PointFlowMatch with lerobot-train, whose periodic evaluation runs in the env
(``--env.type=metaworld_pointcloud``), and ``lerobot-eval`` evaluates the checkpoint there
(LeRobot's env factory, observation conversion, results and videos).

The training is far too short to succeed: what is checked is that the env's observations reach
the policy as ``observation.state`` (9,) and ``observation.pointcloud``, that its 4-D actions
drive the env, and that LeRobot writes its results and videos.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

# A module of the package itself: where Meta-World is missing, "metaworld" alone would import
# this test folder as a namespace package (tests/envs is on sys.path).
pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")

from policy_helpers import run_cli  # noqa: E402

from lerobot_pointflowmatch import compat  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld import defaults  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.env import MetaWorldPointCloudEnv  # noqa: E402

pytestmark = pytest.mark.slow
TASK = "drawer-open-v3"
N_POINTS = 64
FRAMES = 24  # per demo: the expert's approach to the handle
STEPS = 4  # of training
CLI_ENV = {"OMP_NUM_THREADS": "1"}


def record_demos(root: Path, seeds=(0, 1)) -> None:
    """Expert episodes through the env as a LeRobotDataset: DP3's state, the env's cloud and the
    expert's (clipped) actions, named as the env names them."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (9,), "names": list(defaults.STATE_NAMES)},
        "observation.pointcloud": {"dtype": "float32", "shape": (N_POINTS, 3), "names": ["points", "xyz"]},
        "action": {"dtype": "float32", "shape": (4,), "names": list(defaults.ACTION_NAMES)},
    }
    dataset = LeRobotDataset.create(
        repo_id=f"local/{root.name}", fps=defaults.FPS, features=features, root=root, use_videos=False
    )
    env = MetaWorldPointCloudEnv(TASK, render_mode=None, num_points=N_POINTS)
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            for _ in range(FRAMES):
                action = env.expert_action()
                dataset.add_frame(
                    {
                        "observation.state": obs["agent_pos"],
                        "observation.pointcloud": obs["pointcloud"],
                        "action": action,
                        "task": env.task_description,
                    }
                )
                obs, *_ = env.step(action)
            dataset.save_episode()
    finally:
        env.close()
    dataset.finalize()


def env_flags(episode_length: int) -> list[str]:
    return [
        "--env.type=metaworld_pointcloud",
        f"--env.task={TASK}",
        f"--env.cloud.num_points={N_POINTS}",
        f"--env.episode_length={episode_length}",
        "--env.video_height=96",
        "--env.video_width=96",
    ]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    """(checkpoint, training output dir) of lerobot-train with periodic evaluation in the env."""
    base = tmp_path_factory.mktemp("metaworld")
    data, out = base / "data", base / "train"
    record_demos(data)
    run_cli(
        ["lerobot-train", "--policy.type=pointflowmatch", f"--dataset.repo_id=local/{data.name}",
         f"--dataset.root={data}", "--policy.device=cpu", "--policy.push_to_hub=false",
         "--policy.horizon=8", "--policy.down_dims=[32,64,128]", "--policy.action_layout=dxyz:3, gripper",
         f"--steps={STEPS}", "--batch_size=4", f"--save_freq={STEPS}", "--num_workers=0",
         *env_flags(episode_length=3), *compat.train_cli_flags(eval_freq=STEPS), "--eval.n_episodes=1",
         "--eval.batch_size=1", f"--output_dir={out}"],
        base,
        env=CLI_ENV,
    )  # fmt: skip
    return out / "checkpoints" / f"{STEPS:06d}" / "pretrained_model", out


def test_lerobot_train_evaluates_periodically_in_the_metaworld_env(trained):
    _, out = trained
    assert list((out / "eval").rglob("eval_episode_0.mp4")), "no periodic evaluation ran"


def test_lerobot_eval_runs_the_checkpoint_in_the_metaworld_env(trained, tmp_path):
    checkpoint, _ = trained
    out = tmp_path / "eval"
    episode_length = 6
    run_cli(
        ["lerobot-eval", f"--policy.path={checkpoint}", *env_flags(episode_length), "--eval.n_episodes=2",
         "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={out}"],
        tmp_path,
        env=CLI_ENV,
    )  # fmt: skip
    result = json.loads((out / "eval_info.json").read_text())
    overall = result["overall"]
    assert overall["n_episodes"] == 2 and 0.0 <= overall["pc_success"] <= 100.0
    successes = result["per_task"][0]["metrics"]["successes"]
    assert len(successes) == 2 and all(isinstance(s, bool) for s in successes)
    assert overall["video_paths"] and all(Path(p).exists() for p in overall["video_paths"])
    import av

    with av.open(overall["video_paths"][0]) as video:
        frames = [frame.to_ndarray(format="rgb24") for frame in video.decode(video=0)]
    assert len(frames) >= episode_length and frames[0].shape == (96, 96, 3)
    assert not np.array_equal(frames[0], frames[-1])  # the arm moved
