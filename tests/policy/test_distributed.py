"""Multi-process training: `accelerate launch` of lerobot-train with two CPU processes (DDP over gloo).

The same command trains on GPUs with `--num_processes=<GPUs>` and on several machines with
`--num_machines`, `--machine_rank` and `--main_process_ip` (see
docs/lerobot_versions.md#distributed-training).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import safetensors.torch
import torch
from policy_helpers import run_cli, synthetic_train_flags

import lerobot_pointflowmatch  # noqa: F401  (registers the policy type)
from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.cli import console_script
from lerobot_pointflowmatch.data.synthetic import write_synthetic_dataset

pytestmark = pytest.mark.slow


def accelerate_train(args: list[str], cwd: Path) -> str:
    command = [
        "accelerate",
        "launch",
        # accelerate's multi-process launcher (torchrun); with no GPU each process runs on the CPU.
        "--multi_gpu",
        "--num_processes=2",
        "--num_machines=1",
        "--mixed_precision=no",
        "--dynamo_backend=no",
        console_script("lerobot-train"),
        *args,
    ]
    result = run_cli(command, cwd, env={"OMP_NUM_THREADS": "1"}, timeout=900)
    return result.stdout + result.stderr


def weights(model_dir: Path) -> dict[str, torch.Tensor]:
    return safetensors.torch.load_file(model_dir / "model.safetensors")


def ema_updates(checkpoint: Path) -> int:
    """Optimizer steps the checkpoint's EMA averaged: the policy's own counter (LeRobot 0.4.4,
    0.6) or that of lerobot-train's EMA (0.7)."""
    if compat.POLICY_EMA:
        return int(weights(checkpoint / "pretrained_model")["ema_num_updates"])
    with safetensors.safe_open(checkpoint / "training_state" / "ema_state.safetensors", "pt") as file:
        return int(file.metadata()["num_updates"])


def test_two_processes_train_checkpoint_and_resume(tmp_path):
    root = tmp_path / "reach"
    write_synthetic_dataset(root, num_episodes=4, n_points=64, seed=0)
    out = tmp_path / "run"
    log = accelerate_train(
        [
            *synthetic_train_flags(root),
            "--policy.pointnet_norm=batch",  # BatchNorm buffers are broadcast by DDP each step
            "--steps=12",
            "--batch_size=4",
            "--save_freq=6",
            "--log_freq=6",
            "--num_workers=0",
            *compat.train_cli_flags(),
            *compat.ema_train_flags(),
            f"--output_dir={out}",
        ],
        cwd=tmp_path,
    )
    # "4 x 2 = 8" on LeRobot 0.4.4 and 0.6, "4 x 2 dp workers x 1 grad accum = 8" on 0.7.
    two_processes = r"Effective batch size: 4 x 2 (dp workers x 1 grad accum )?= 8"
    assert re.search(two_processes, log), "did not run two processes"
    checkpoints = out / "checkpoints"
    first = weights(checkpoints / "000012" / "pretrained_model")
    assert ema_updates(checkpoints / "000012") == 12  # once per optimizer step, not per process

    log = accelerate_train(
        [
            "--resume=true",
            f"--config_path={checkpoints / 'last' / 'pretrained_model' / 'train_config.json'}",
            "--steps=18",
        ],
        cwd=tmp_path,
    )
    assert re.search(two_processes, log)
    resumed = weights(checkpoints / "000018" / "pretrained_model")
    assert ema_updates(checkpoints / "000018") == 18
    assert resumed.keys() == first.keys()
    changed = [k for k in first if first[k].is_floating_point() and not torch.equal(first[k], resumed[k])]
    assert len(changed) > len(first) // 2  # training went on from the checkpoint

    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import PointFlowMatchPolicy

    model_dir = checkpoints / "000018" / "pretrained_model"
    policy = PointFlowMatchPolicy.from_pretrained(model_dir).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model_dir))
    obs = {"observation.state": torch.zeros(10), "observation.pointcloud": torch.rand(64, 3) * 0.3}
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (1, 10) and bool(torch.isfinite(action).all())
