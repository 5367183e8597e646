"""Time one training step and ``select_action`` per objective (cfm, cfm_so3, ddim) and per
number of inference steps k, on the CPU preset.

    python benchmarks/bench_objectives.py [--repeats 7] [--threads 2] [--k 1 2 4 8 16 50]

Every number is the median over ``--repeats`` after one warm-up (see ``bench_policy.py``):
a training step is forward + backward + AdamW + EMA on a batch already in memory;
``select_action`` is one call with an empty action queue (encode the observation, then k
network evaluations), batch 1. The paper's k-sweep (its hardware not stated) is printed
beside ours for reference.
"""

from __future__ import annotations

import argparse

import torch
from bench_policy import median_seconds, pointflowmatch_case, preset, train_step_of

from lerobot_pointflowmatch.flows import objective_configs
from lerobot_pointflowmatch.geometry import so3
from lerobot_pointflowmatch.geometry.rotations import matrix_to_rot6d

PAPER_MS = {
    "cfm": {1: 29, 2: 49, 4: 85, 8: 149, 16: 189, 50: 354},
    "ddim": {1: 30, 2: 50, 4: 89, 8: 149, 16: 190, 50: 362},
}


def valid_actions(batch: int, horizon: int) -> torch.Tensor:
    """(B, H, 10) actions in [-1, 1] whose rot6d are real rotations (cfm_so3 requires them)."""
    xyz = torch.rand(batch, horizon, 3) * 2 - 1
    rot = matrix_to_rot6d(so3.IGSO3(2.0).sample((batch, horizon)))
    grip = torch.rand(batch, horizon, 1) * 2 - 1
    return torch.cat([xyz, rot, grip], dim=-1)


def time_objective(kwargs: dict, args) -> tuple[float, float, list[float]]:
    """(trainable params in M, train step ms, select_action ms per k in ``args.k``)."""
    policy, batch, obs, config = pointflowmatch_case(kwargs, args.batch, args.points)
    batch["action"] = valid_actions(args.batch, config.horizon)
    train_step = train_step_of(policy, batch)

    def act():
        policy.reset()
        with torch.no_grad():
            policy.select_action(obs)

    train_ms = median_seconds(train_step, args.repeats) * 1e3
    policy.eval()
    act_ms = []
    for k in args.k:
        policy.config.num_inference_steps = k
        act_ms.append(median_seconds(act, args.repeats) * 1e3)
    params = sum(p.numel() for p in policy.parameters() if p.requires_grad) / 1e6
    return params, train_ms, act_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--points", type=int, default=256, help="cloud size")
    parser.add_argument("--batch", type=int, default=32, help="training batch (the CPU preset's)")
    parser.add_argument("--k", type=int, nargs="+", default=[1, 2, 4, 8, 16, 50])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    kwargs, _ = preset("cpu")

    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, median of {args.repeats} repeats, "
        f"CPU preset, {args.points} points, training batch {args.batch}\n"
    )
    print("| objective | params (M) | train step (ms) | " + " | ".join(f"k={k} (ms)" for k in args.k) + " |")
    print("|---|---:|---:|" + "---:|" * len(args.k))
    for objective in objective_configs():
        params, train_ms, act_ms = time_objective(kwargs | {"objective": objective}, args)
        cells = " | ".join(f"{ms:.1f}" for ms in act_ms)
        print(f"| {objective} | {params:.2f} | {train_ms:.0f} | {cells} |", flush=True)
    for objective, times in PAPER_MS.items():
        cells = " | ".join(str(times.get(k, "-")) for k in args.k)
        print(f"| paper {objective} (paper size, hardware not stated) | | | {cells} |")


if __name__ == "__main__":
    main()
