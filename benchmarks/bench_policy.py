"""Time ``select_action`` and one training step of PointFlowMatch (CPU and paper presets)
beside LeRobot's built-in ``diffusion`` policy at a comparable U-Net size, in one run.

    python benchmarks/bench_policy.py [--repeats 5] [--threads 2] [--skip-paper]

Each number is the median over ``--repeats`` after one warm-up. A training step is the
policy's forward + backward + AdamW step on a random batch already in memory (no data
loading). ``select_action`` is one call with an empty action queue, so it encodes the
observation and integrates the full flow (k steps) or the full reverse diffusion.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
from bench_latency import preset_policy  # this folder is on sys.path when a script of it runs
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_pointflowmatch  # noqa: F401  (registers the policy)
from lerobot_pointflowmatch import PointFlowMatchConfig, PointFlowMatchPolicy

REPO = Path(__file__).resolve().parents[1]


def preset(name: str) -> tuple[dict, int]:
    """The policy section of ``configs/<name>.json`` as config kwargs, and its batch size."""
    run = json.loads((REPO / "configs" / f"{name}.json").read_text())
    return preset_policy(name) | {"device": "cpu", "push_to_hub": False}, run["batch_size"]


def median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up (allocations, lazy init)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def train_step_of(policy, batch: dict):
    """A function doing one AdamW step of ``policy`` on ``batch`` (and its EMA update, if any)."""
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-4)

    def train_step():
        policy.train()
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if hasattr(policy, "update"):
            policy.update()

    return train_step


def time_policy(policy, batch: dict, obs: dict, repeats: int) -> tuple[float, float]:
    """(train step seconds, select_action seconds)."""
    train_step = train_step_of(policy, batch)

    def act():
        policy.eval()
        policy.reset()
        with torch.no_grad():
            policy.select_action(obs)

    return median_seconds(train_step, repeats), median_seconds(act, repeats)


def pointflowmatch_case(kwargs: dict, batch_size: int, n_points: int):
    config = PointFlowMatchConfig(**kwargs)
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.pointcloud": PolicyFeature(FeatureType.STATE, (n_points, config.point_dim)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    policy = PointFlowMatchPolicy(config)
    t = config.n_obs_steps
    batch = {
        "observation.state": torch.randn(batch_size, t, 10),
        "observation.pointcloud": torch.rand(batch_size, t, n_points, config.point_dim),
        "action": torch.randn(batch_size, config.horizon, 10),
        "action_is_pad": torch.zeros(batch_size, config.horizon, dtype=torch.bool),
    }
    obs = {"observation.state": torch.randn(1, 10), "observation.pointcloud": torch.rand(1, n_points, 3)}
    return policy, batch, obs, config


def diffusion_case(down_dims: tuple[int, ...], horizon: int, batch_size: int, image_size: int):
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    config = DiffusionConfig(
        device="cpu",
        push_to_hub=False,
        n_obs_steps=2,
        horizon=horizon,
        n_action_steps=1,
        down_dims=down_dims,
        crop_shape=None,
        pretrained_backbone_weights=None,  # no downloads: the backbone starts from random weights
        use_group_norm=True,  # as on 0.4.4 (LeRobot 0.6+ default to batch norm)
    )
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    policy = DiffusionPolicy(config)
    batch = {
        "observation.state": torch.randn(batch_size, 2, 10),
        "observation.image": torch.rand(batch_size, 2, 3, image_size, image_size),
        "action": torch.randn(batch_size, horizon, 10),
        "action_is_pad": torch.zeros(batch_size, horizon, dtype=torch.bool),
    }
    obs = {
        "observation.state": torch.randn(1, 10),
        "observation.image": torch.rand(1, 3, image_size, image_size),
    }
    return policy, batch, obs, config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--cpu-points", type=int, default=256, help="cloud size for the CPU preset")
    parser.add_argument("--paper-points", type=int, default=4096, help="cloud size for the paper preset")
    parser.add_argument("--paper-batch", type=int, default=None, help="default: the preset's batch size")
    parser.add_argument("--image-size", type=int, default=84, help="diffusion's camera image side")
    parser.add_argument("--skip-paper", action="store_true", help="skip the (slow on a CPU) paper-size rows")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    cpu_kwargs, cpu_batch = preset("cpu")
    paper_kwargs, paper_batch = preset("paper")
    paper_batch = args.paper_batch or paper_batch
    cases = [
        ("pointflowmatch cpu", lambda: pointflowmatch_case(cpu_kwargs, cpu_batch, args.cpu_points)),
        (
            "diffusion, cpu-size U-Net",
            lambda: diffusion_case(
                cpu_kwargs["down_dims"], cpu_kwargs["horizon"], cpu_batch, args.image_size
            ),
        ),
    ]
    if not args.skip_paper:
        cases += [
            (
                "pointflowmatch paper",
                lambda: pointflowmatch_case(paper_kwargs, paper_batch, args.paper_points),
            ),
            (
                "diffusion, paper-size U-Net",
                lambda: diffusion_case(
                    paper_kwargs["down_dims"], paper_kwargs["horizon"], paper_batch, args.image_size
                ),
            ),
        ]

    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, median of {args.repeats} repeats\n")
    header = (
        "| policy | params (M) | input | inference steps | batch | train step (ms) | select_action (ms) |"
    )
    print(header)
    print("|---|---:|---|---:|---:|---:|---:|")
    for name, build in cases:
        policy, batch, obs, config = build()
        params = sum(p.numel() for p in policy.parameters() if p.requires_grad) / 1e6
        if name.startswith("pointflowmatch"):
            source = f"{batch['observation.pointcloud'].shape[2]} points"
            steps = config.num_inference_steps
        else:
            source = f"image {args.image_size}px"
            steps = config.num_inference_steps or config.num_train_timesteps
        train_s, act_s = time_policy(policy, batch, obs, args.repeats)
        bs = batch["action"].shape[0]
        print(
            f"| {name} | {params:.2f} | {source} | {steps} | {bs} "
            f"| {train_s * 1e3:.0f} | {act_s * 1e3:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
