"""Cost as the work grows: one policy call and one training step of PointFlowMatch against the
number of points, the horizon and the batch size, from the Panda CPU preset (configs/cpu.json).

    python benchmarks/bench_scaling.py                          # every axis, a table
    python benchmarks/bench_scaling.py --json docs/speed/scaling_cpu.json --plot docs/speed/scaling_cpu.png
    python benchmarks/bench_scaling.py --quick                  # a smoke test

One axis changes at a time, the others at the preset (256 points, horizon 16, batch 32):

- points N = 256, 512, 1024, 4096: the PointNet's per-point layers run on every point of the
  n_obs_steps frames, so its time (the call's "encoder" column, and most of a training step)
  should grow linearly in N; the U-Net does not see N.
- horizon H = 4, 16, 32: the U-Net's convolutions run over H steps (H/2, H/4 at the deeper
  levels), so a U-Net step should grow at most linearly in H; at these tiny lengths the fixed
  cost per layer dominates. At inference a convolution over at most 8 steps runs as one
  matrix product (``models/unet1d.py``, ``conv``), so H = 32's first levels take torch's
  convolution and its deeper ones the product: two code paths along this axis.
- batch B = 8, 32, 128 (the training step only; a robot's call is batch 1): linear in B once the
  per-operation overhead is amortized.

A call is ``bench_latency.py``'s: raw observation -> pre-processor -> a new chunk (encoder once,
U-Net k times at the preset's k) -> post-processor, batch 1, median of ``--calls`` after warm-up.
A training step is forward + backward + AdamW on a random batch in memory (no data loading),
median of ``--repeats``. Each row's "x first" columns are its time over the axis's first row's.
"""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from pathlib import Path
from typing import Any

import torch
from bench_latency import (  # this folder is on sys.path when a script of it runs
    PANDA_DIM,
    CaseSpec,
    build_case,
    environment,
    measure,
    pointflowmatch_config,
    preset_policy,
)
from bench_policy import median_seconds, pointflowmatch_case, train_step_of

from lerobot_pointflowmatch.geometry.layout import EE_SPEC

BASE = {"points": 256, "horizon": 16, "batch": 32}
AXES = {"points": (256, 512, 1024, 4096), "horizon": (4, 16, 32), "batch": (8, 32, 128)}
GROWTH = {
    "points": "linear in N (the PointNet's per-point layers)",
    "horizon": "at most linear in H (the U-Net's convolutions); flat while the per-layer cost dominates",
    "batch": "linear in B once the per-operation overhead is amortized (training only)",
}


def call_ms(settings: dict[str, int], threads: int, calls: int) -> dict[str, float]:
    """Median ms of one chunk-predicting call at ``settings``: total, encoder and U-Net."""
    base = preset_policy("cpu") | {
        "horizon": settings["horizon"],
        "n_action_steps": min(8, settings["horizon"]),
    }
    spec = CaseSpec(
        f"scaling_{settings['points']}_{settings['horizon']}",
        "PointFlowMatch, Panda CPU preset",
        "pointflowmatch",
        partial(pointflowmatch_config, base, None, EE_SPEC, "cpu"),
        PANDA_DIM,
        PANDA_DIM,
        points=settings["points"],
    )
    result = measure(build_case(spec), threads, warmup=5, calls=calls)
    return {part: result["ms"][part]["median"] for part in ("total", "encoder", "unet")}


def train_step_ms(settings: dict[str, int], repeats: int) -> float:
    """Median ms of one training step at ``settings``."""
    kwargs = preset_policy("cpu") | {
        "device": "cpu",
        "push_to_hub": False,
        "action_layout": EE_SPEC,
        "horizon": settings["horizon"],
        "n_action_steps": min(8, settings["horizon"]),
    }
    policy, batch, _, _ = pointflowmatch_case(kwargs, settings["batch"], settings["points"])
    return 1e3 * median_seconds(train_step_of(policy, batch), repeats)


def run(
    args: argparse.Namespace, axes: dict[str, tuple[int, ...]], base: dict[str, int]
) -> list[dict[str, Any]]:
    rows = []
    for axis, values in axes.items():
        for value in values:
            settings = base | {axis: value}
            row: dict[str, Any] = {"axis": axis, "value": value, **settings}
            if axis != "batch":
                row["call_ms"] = call_ms(settings, args.threads, args.calls)
            row["train_step_ms"] = train_step_ms(settings, args.repeats)
            rows.append(row)
            print(f"  {axis} = {value}: done", file=sys.stderr)
    return rows


def ratio(rows: list[dict[str, Any]], row: dict[str, Any], get) -> str:
    first = next(r for r in rows if r["axis"] == row["axis"])
    return f"{get(row) / get(first):.2f}x"


def print_table(rows: list[dict[str, Any]]) -> None:
    print(
        "| axis | value | call ms | call x first | encoder ms | encoder x first | U-Net ms | "
        "train step ms | train x first | expected growth |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for row in rows:
        if "call_ms" in row:
            call = row["call_ms"]
            cells = [
                f"{call['total']:.2f}",
                ratio(rows, row, lambda r: r["call_ms"]["total"]),
                f"{call['encoder']:.2f}",
                ratio(rows, row, lambda r: r["call_ms"]["encoder"]),
                f"{call['unet']:.2f}",
            ]
        else:
            cells = ["–"] * 5
        train = [f"{row['train_step_ms']:.0f}", ratio(rows, row, lambda r: r["train_step_ms"])]
        print(
            f"| {row['axis']} | {row['value']} | " + " | ".join([*cells, *train, GROWTH[row["axis"]]]) + " |"
        )


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """One panel per axis: call and training-step time against the value, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = list(dict.fromkeys(r["axis"] for r in rows))
    fig, panels = plt.subplots(1, len(axes), figsize=(4 * len(axes), 3.4))
    for panel, axis in zip(panels, axes, strict=True):
        mine = [r for r in rows if r["axis"] == axis]
        values = [r["value"] for r in mine]
        panel.plot(values, [r["train_step_ms"] for r in mine], "o-", label="training step")
        if all("call_ms" in r for r in mine):
            panel.plot(values, [r["call_ms"]["total"] for r in mine], "s-", label="policy call")
            panel.plot(values, [r["call_ms"]["encoder"] for r in mine], "^--", label="call: PointNet")
        linear = [mine[0]["train_step_ms"] * v / values[0] for v in values]
        panel.plot(values, linear, ":", color="gray", label="linear from the first")
        panel.set_xscale("log", base=2)
        panel.set_yscale("log")
        panel.set_xlabel({"points": "points N", "horizon": "horizon H", "batch": "batch B"}[axis])
        panel.set_ylabel("ms")
        panel.set_xticks(values, [str(v) for v in values])
        panel.grid(alpha=0.3)
    panels[0].legend(fontsize=7)
    fig.suptitle("PointFlowMatch, Panda CPU preset: cost against points, horizon and batch", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--calls", type=int, default=50, help="timed policy calls per row")
    parser.add_argument("--repeats", type=int, default=5, help="timed training steps per row")
    parser.add_argument("--quick", action="store_true", help="tiny axes, few repeats: a smoke test")
    parser.add_argument("--json", type=Path, help="write the rows and the machine here")
    parser.add_argument("--plot", type=Path, help="write the plot here (PNG)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    axes, base = AXES, BASE
    if args.quick:
        axes = {"points": (32, 64), "horizon": (4, 8), "batch": (2, 4)}
        base = {"points": 32, "horizon": 8, "batch": 2}
        args = argparse.Namespace(**(vars(args) | {"calls": 3, "repeats": 1}))
    rows = run(args, axes, base)
    print_table(rows)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "benchmark": "bench_scaling",
            **environment("cpu"),
            "threads": args.threads,
            "base": base,
            "rows": rows,
        }
        args.json.write_text(json.dumps(record, indent=1) + "\n")
    if args.plot:
        plot(rows, args.plot)


if __name__ == "__main__":
    main()
