"""Slow: the Meta-World env through LeRobot's own CLIs. Expert demos recorded through the env
(``pfm-record --suite metaworld``'s recorder) train a tiny PointFlowMatch with lerobot-train,
whose periodic evaluation runs in the env (``--env.type=metaworld_pointcloud``), and
``lerobot-eval`` evaluates the checkpoint there (LeRobot's env factory, observation
conversion, results and videos).

The training is far too short to succeed: what is checked is that the env's observations reach
the policy as ``observation.state`` (9,) and ``observation.pointcloud``, that its 4-D actions
drive the env, and that LeRobot writes its results and videos.
"""

from __future__ import annotations

from pathlib import Path

import pytest

# A module of the package itself: where Meta-World is missing, "metaworld" alone would import
# this test folder as a namespace package (tests/envs is on sys.path).
pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")

from policy_helpers import check_eval_info, run_cli  # noqa: E402

from lerobot_pointflowmatch import compat  # noqa: E402
from lerobot_pointflowmatch.data.record import record_dataset  # noqa: E402

pytestmark = pytest.mark.slow
TASK = "drawer-open-v3"
N_POINTS = 64
STEPS = 4  # of training
CLI_ENV = {"OMP_NUM_THREADS": "1"}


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
    record_dataset(
        data,
        TASK,
        2,
        f"local/{data.name}",
        env_kwargs={"num_points": N_POINTS},
        progress=False,
        suite="metaworld",
    )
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
    check_eval_info(out, 2, (96, 96, 3), min_frames=episode_length)
