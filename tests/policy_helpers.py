"""Helpers of the policy tests: tiny configs and in-memory batches built from the synthetic task.

The batches are built the way LeRobot's data loader builds them (history and chunk
indices clamped to the episode, which repeats the first/last frame), without writing a
dataset, so the model tests stay fast.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_pointflowmatch import PointFlowMatchConfig, PointFlowMatchPolicy
from lerobot_pointflowmatch import make_pointflowmatch_pre_post_processors as make_processors
from lerobot_pointflowmatch.cli import console_script
from lerobot_pointflowmatch.data.synthetic import synthetic_episode
from lerobot_pointflowmatch.geometry.layout import EE_SPEC

N_POINTS = 128


def tiny_config(n_points: int = N_POINTS, **overrides) -> PointFlowMatchConfig:
    """A config small enough to train in seconds, with features set: the synthetic task's 10-D
    end effector, declared as the dataset would (``pfm-synthetic`` names its action dims)."""
    defaults = dict(
        device="cpu",
        action_layout=EE_SPEC,
        horizon=8,
        down_dims=(32, 64, 128),
        pointnet_point_dims=(32, 64, 128),
        pointnet_head_dims=(64, 64),
        time_embed_dim=32,
        num_inference_steps=8,
        optimizer_lr=1e-3,
        ema_half_life_steps=20,
    )
    config = PointFlowMatchConfig(**(defaults | overrides))
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.pointcloud": PolicyFeature(FeatureType.STATE, (n_points, config.point_dim)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    return config


def episode_samples(seeds, config: PointFlowMatchConfig, n_points: int = N_POINTS) -> dict[str, torch.Tensor]:
    """Every frame of every episode as a training sample.

    Returns:
        ``observation.state`` (M, T, 10), ``observation.pointcloud`` (M, T, N, 3),
        ``action`` (M, H, 10), ``frame`` (M,) and ``episode`` (M,).
    """
    out = {k: [] for k in ("observation.state", "observation.pointcloud", "action", "frame", "episode")}
    obs_offsets = np.array(config.observation_delta_indices)
    act_offsets = np.array(config.action_delta_indices)
    for episode, seed in enumerate(seeds):
        data = synthetic_episode(seed, n_points)
        length = len(data["action"])
        for t in range(length):
            obs_idx = np.clip(t + obs_offsets, 0, length - 1)
            act_idx = np.clip(t + act_offsets, 0, length - 1)
            out["observation.state"].append(data["observation.state"][obs_idx])
            out["observation.pointcloud"].append(data["observation.pointcloud"][obs_idx])
            out["action"].append(data["action"][act_idx])
            out["frame"].append(t)
            out["episode"].append(episode)
    return {k: torch.as_tensor(np.stack(v)) for k, v in out.items()}


def stats_of(samples: dict[str, torch.Tensor]) -> dict[str, dict[str, np.ndarray]]:
    """Per-channel min/max/mean/std like LeRobot's dataset statistics."""
    stats = {}
    for key in ("observation.state", "observation.pointcloud", "action"):
        flat = samples[key].reshape(-1, samples[key].shape[-1]).double().numpy()
        stats[key] = {
            "min": flat.min(0),
            "max": flat.max(0),
            "mean": flat.mean(0),
            "std": flat.std(0),
        }
    return stats


def train(
    policy: PointFlowMatchPolicy, batches: dict[str, torch.Tensor], steps: int, batch_size: int, seed: int = 0
):
    """Plain AdamW loop over normalized samples, with the policy's EMA hook."""
    torch.manual_seed(seed)
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=policy.config.optimizer_lr)
    n = batches["action"].shape[0]
    policy.train()
    losses = []
    for _ in range(steps):
        idx = torch.randint(0, n, (batch_size,))
        loss, _ = policy.forward({k: v[idx] for k, v in batches.items()})
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        policy.update()
        losses.append(loss.item())
    policy.eval()
    return losses


def build(config: PointFlowMatchConfig, samples: dict[str, torch.Tensor]):
    """Policy and processors with statistics from ``samples``."""
    torch.manual_seed(0)
    policy = PointFlowMatchPolicy(config)
    pre, post = make_processors(config, stats_of(samples))
    return policy, pre, post


def run_cli(
    command: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float | None = None
) -> subprocess.CompletedProcess:
    """Run a console script of this environment offline (``command[0]`` is its name); fail
    the test with the tail of its output when it exits non-zero."""
    full_env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"} | (env or {})
    result = subprocess.run(
        [console_script(command[0]), *command[1:]],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert result.returncode == 0, f"{command[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    return result


def video_frames(path: Path | str) -> list[np.ndarray]:
    """The (H, W, 3) uint8 frames of an evaluation video."""
    import av

    with av.open(str(path)) as video:
        return [frame.to_ndarray(format="rgb24") for frame in video.decode(video=0)]


def check_eval_info(
    out: Path, n_episodes: int, frame_shape: tuple[int, int, int], min_frames: int = 2
) -> None:
    """lerobot-eval's ``out/eval_info.json``: ``n_episodes`` boolean successes, a rate, and
    playable videos of at least ``min_frames`` ``frame_shape`` frames in which something moved."""
    import json

    result = json.loads((out / "eval_info.json").read_text())
    overall = result["overall"]
    assert overall["n_episodes"] == n_episodes and 0.0 <= overall["pc_success"] <= 100.0
    successes = result["per_task"][0]["metrics"]["successes"]
    assert len(successes) == n_episodes and all(isinstance(s, bool) for s in successes)
    assert overall["video_paths"] and all(Path(p).exists() for p in overall["video_paths"])
    frames = video_frames(overall["video_paths"][0])
    assert len(frames) >= min_frames and frames[0].shape == frame_shape
    assert not np.array_equal(frames[0], frames[-1])  # the arm moved


def synthetic_train_flags(root: Path) -> list[str]:
    """lerobot-train's flags for a tiny PointFlowMatch on the synthetic dataset at ``root``."""
    return [
        "--policy.type=pointflowmatch",
        "--dataset.repo_id=local/pfm_synthetic_reach",
        f"--dataset.root={root}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.horizon=8",
    ]
