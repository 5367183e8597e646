"""Record with pfm-record, train with lerobot-train, evaluate with lerobot-eval on the
simulator: the CLIs a user runs, end to end, with a tiny policy."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from policy_helpers import check_eval_info, video_frames

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.cli import console_script

pytestmark = pytest.mark.slow
TASK = "close_door"
N_POINTS = 64


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    assert result.returncode == 0, f"{args[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    return result


def test_record_train_and_lerobot_eval(tmp_path):
    data = tmp_path / "data"
    recorded = run(
        [console_script("pfm-record"), "--task", TASK, "--num-episodes", "2", "--root", str(data),
         "--points", str(N_POINTS), "--cameras", "front", "left_shoulder"],
        tmp_path,
    )  # fmt: skip
    assert "kept 2/" in recorded.stdout
    info = json.loads((data / "meta" / "info.json").read_text())
    assert info["features"]["observation.pointcloud"]["shape"] == [N_POINTS, 3]
    assert {"observation.state", "action"} <= set(info["features"])

    # The pre-processor samples the recorded clouds down to 32 points: the policy still asks the
    # env for the clouds it was trained on (LeRobot 0.7's validate_checkpoint compares them). The
    # EMA is LeRobot's on 0.7 (compat.ema_train_flags), the policy's own on the other lines.
    train = tmp_path / "train"
    run(
        [console_script("lerobot-train"),
         "--policy.type=pointflowmatch", f"--dataset.repo_id=local/pfm_{TASK}",
         f"--dataset.root={data}", "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.horizon=8",
         "--policy.cloud.num_points=32", "--steps=10", "--batch_size=4", "--save_freq=10", "--num_workers=0",
         *compat.train_cli_flags(), *compat.ema_train_flags(), f"--output_dir={train}"],
        tmp_path,
    )  # fmt: skip
    checkpoint = compat.inference_model_dir(train / "checkpoints" / "last")
    saved = json.loads((checkpoint / "config.json").read_text())
    assert saved["input_features"]["observation.pointcloud"]["shape"] == [N_POINTS, 3]
    if not compat.POLICY_EMA:  # lerobot-train's EMA: its weights, beside the live ones
        import safetensors.torch

        assert checkpoint.name == "pretrained_model_ema"
        ema = safetensors.torch.load_file(checkpoint / "model.safetensors")
        live = safetensors.torch.load_file(checkpoint.parent / "pretrained_model" / "model.safetensors")
        assert ema.keys() == live.keys() and not any(k.startswith("ema_model.") for k in ema)
        assert any(not ema[k].equal(live[k]) for k in ema if ema[k].is_floating_point())

    out = tmp_path / "eval"
    run(
        [console_script("lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=panda_pointcloud",
         f"--env.task={TASK}", f"--env.cloud.num_points={N_POINTS}",
         "--env.cloud.cameras=[front,left_shoulder]", "--env.episode_length=15", "--eval.n_episodes=2",
         "--eval.batch_size=1", "--policy.device=cpu", "--env.video_episodes=1",
         f"--output_dir={out}"],
        tmp_path,
    )  # fmt: skip
    check_eval_info(out, 2, (256, 256, 3))  # the video camera's 256 px frames, one per step
    # The env counts episodes as lerobot-eval does: its second video is past video_episodes.
    second = video_frames(sorted((out / "videos").rglob("eval_episode_1.mp4"))[0])
    assert len(second) >= 2 and max(frame.max() for frame in second) < 16  # black, up to the codec


def test_lerobot_train_periodic_evaluation_in_the_simulator(tmp_path):
    from lerobot_pointflowmatch.data.record import record_dataset

    data = tmp_path / "data"
    record_dataset(data, TASK, 1, env_kwargs={"num_points": N_POINTS, "cameras": ("front",)}, progress=False)
    out = tmp_path / "train"
    run(
        [console_script("lerobot-train"),
         "--policy.type=pointflowmatch", f"--dataset.repo_id=local/pfm_{TASK}",
         f"--dataset.root={data}", "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.horizon=8",
         "--steps=2", "--batch_size=2", "--save_freq=2", "--num_workers=0",
         "--env.type=panda_pointcloud", f"--env.task={TASK}", f"--env.cloud.num_points={N_POINTS}",
         "--env.cloud.cameras=[front]", "--env.episode_length=3", *compat.train_cli_flags(eval_freq=2),
         "--eval.n_episodes=1",
         "--eval.batch_size=1", f"--output_dir={out}"],
        tmp_path,
    )  # fmt: skip
    assert list((out / "eval").rglob("eval_episode_0.mp4")), "no periodic evaluation ran"
