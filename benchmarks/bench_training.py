"""Training throughput of lerobot-train: samples per second of one step, and where the step goes
(data loading, the pre-processor, forward, backward, the optimizer), for PointFlowMatch's presets
beside LeRobot's ``diffusion`` on the image, same machine and batch.

    python benchmarks/bench_training.py                       # every row, about 15 minutes here
    python benchmarks/bench_training.py --rows pfm_cpu diffusion_image --steps 30
    python benchmarks/bench_training.py --quick               # smoke test, about 2 minutes
    python benchmarks/bench_training.py --json /tmp/training.json

Rows (``--rows``):

- ``pfm_cpu``: ``lerobot-train --config_path configs/cpu.json`` (the CPU preset: batch, data-loader
  workers and policy as the file gives them) with the main job's weight average (LeRobot 0.7's
  ``--ema``), on a Panda ``open_drawer`` dataset of 256-point clouds.
- ``pfm_metaworld``: ``--config_path configs/metaworld.json`` (the Meta-World preset) on the same
  task recorded with 512-point clouds (Meta-World's size; the state and action are the Panda's).
- ``pfm_cpu_lerobot_reads``, ``pfm_metaworld_lerobot_reads``: the same with
  ``PFM_FAST_DATASET=0``, LeRobotDataset reading its table as LeRobot does (the other rows run
  with the variable unset: a PointFlowMatch config turns the plugin's tensor-column reads on).
- ``diffusion_image``: LeRobot's ``diffusion`` on the 96 px ``front`` image of the same scenes
  (the benchmark's image baseline, the ``cpu_long`` budget's flags: random-weight ResNet-18 with
  group norm, U-Net widths 32, 64, 128, 84 px crop), at the CPU preset's batch and workers.

Each row is one real ``lerobot-train`` run in a process of its own (LeRobot's own loop, data
loader, accelerate and optimizer), with timers wrapped around the calls it makes: the wait for
the next batch (``data``), ``_preprocess_dataset_batch`` (``prep``: the pre-processor, the
point-cloud steps included), the policy's forward, ``accelerator.backward`` and the rest of
``update_policy`` (``optim``: gradient clipping, AdamW, the schedule, the EMA). The first
``--warmup`` steps are dropped (worker start-up, first allocations); the table gives medians of
the next ``--steps``, samples per second from the median step, and each part's share of the
summed step time. Needs LeRobot 0.7 (the names of its training loop).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TASK = "open_drawer"
PARTS = ("data", "prep", "forward", "backward", "optim")
DATA_SHARE_TARGET = 0.10  # the bound on data loading's share of a step
FAST_DATASET = "PFM_FAST_DATASET"  # the plugin's faster dataset reads (docs/training.md)
DATASETS = {  # the dataset each row reads
    "pfm_cpu": "cloud256",
    "pfm_cpu_lerobot_reads": "cloud256",
    "pfm_metaworld": "cloud512",
    "pfm_metaworld_lerobot_reads": "cloud512",
    "diffusion_image": "image",
}


def diffusion_image_flags() -> list[str]:
    """The benchmark's image baseline for LeRobot's diffusion on the Panda (the harness's
    ``IMAGE_BASELINE_FLAGS`` and the ``cpu_long`` budget's diffusion flags, read from
    ``benchmarking/``: installed by ``make setup``, else imported from the clone)."""
    try:
        from pfm_benchmark import budgets, commands
    except ImportError:
        sys.path.insert(0, str(REPO / "benchmarking"))
        from pfm_benchmark import budgets, commands
    return [
        "--policy.type=diffusion",
        *commands.IMAGE_BASELINE_FLAGS,
        *budgets.BUDGETS["cpu_long"].diffusion_flags,
    ]


def preset(name: str) -> dict:
    return json.loads((REPO / "configs" / f"{name}.json").read_text())


def rows(data: dict[str, Path]) -> dict[str, dict]:
    """Each row: its lerobot-train flags, the dataset it reads (None where ``data`` lacks it: a
    row not asked for) and its batch size."""
    from lerobot_pointflowmatch import compat

    cpu, metaworld = preset("cpu"), preset("metaworld")
    ema = compat.ema_train_flags(True, cpu["policy"]["ema_half_life_steps"])
    table = {
        "pfm_cpu": {
            "what": "PointFlowMatch, CPU preset (configs/cpu.json), 256 points",
            "flags": [f"--config_path={REPO / 'configs' / 'cpu.json'}", *ema],
            "data": data.get("cloud256"),
            "batch": cpu["batch_size"],
        },
        "pfm_metaworld": {
            "what": "PointFlowMatch, Meta-World preset (configs/metaworld.json), 512 points",
            "flags": [f"--config_path={REPO / 'configs' / 'metaworld.json'}"],
            "data": data.get("cloud512"),
            "batch": metaworld["batch_size"],
        },
        "diffusion_image": {
            "what": "LeRobot diffusion, 96 px front image (the benchmark's image baseline)",
            "flags": [
                *diffusion_image_flags(),
                f"--batch_size={cpu['batch_size']}",
                f"--num_workers={cpu['num_workers']}",
            ],
            "data": data.get("image"),
            "batch": cpu["batch_size"],
        },
    }
    for name in ("pfm_cpu", "pfm_metaworld"):  # LeRobot's own reads, beside the plugin's
        table[f"{name}_lerobot_reads"] = table[name] | {
            "what": table[name]["what"] + f", {FAST_DATASET}=0",
            "env": {FAST_DATASET: "0"},
        }
    return table


# ----------------------------------------------------------------------------- one row (worker)
def timed_training(argv: list[str], out: Path) -> None:
    """Run lerobot-train's ``main`` on ``argv`` with timers around its calls; write the per-step
    seconds of each part (lists) to ``out`` as JSON."""
    from lerobot.scripts import lerobot_train

    steps: list[dict[str, float]] = []
    state = {"last_end": None, "forward": 0.0, "backward": 0.0, "prep": 0.0}

    def timed(fn, name):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                state[name] += time.perf_counter() - start

        return wrapper

    original_update = lerobot_train.update_policy
    original_prep = lerobot_train._preprocess_dataset_batch

    def update_policy(metrics, policy, batch, optimizer, grad_clip_norm, accelerator, **kwargs):
        # The policy is called as policy(batch): nn.Module.__call__ looks its forward up on the
        # instance first, so one instance attribute times it (once per policy object).
        if "forward" not in policy.__dict__:
            policy.forward = timed(type(policy).forward.__get__(policy), "forward")
        if "backward" not in accelerator.__dict__:
            accelerator.backward = timed(type(accelerator).backward.__get__(accelerator), "backward")
        start = time.perf_counter()
        state["forward"] = state["backward"] = 0.0
        result = original_update(metrics, policy, batch, optimizer, grad_clip_norm, accelerator, **kwargs)
        end = time.perf_counter()
        update = end - start
        gap = (start - state["last_end"]) if state["last_end"] is not None else float("nan")
        steps.append(
            {
                "data": gap - state["prep"],
                "prep": state["prep"],
                "forward": state["forward"],
                "backward": state["backward"],
                "optim": update - state["forward"] - state["backward"],
            }
        )
        state["last_end"], state["prep"] = end, 0.0
        return result

    lerobot_train.update_policy = update_policy
    lerobot_train._preprocess_dataset_batch = timed(original_prep, "prep")
    sys.argv = ["lerobot-train", *argv]
    lerobot_train.main()
    out.write_text(json.dumps(steps))


# ----------------------------------------------------------------------------- driver
def record_demos(root: Path, episodes: int, points: int, image: bool) -> Path:
    """``episodes`` expert demos of the task at ``root``: clouds of ``points``, and the 96 px
    front image when ``image``."""
    from lerobot_pointflowmatch.data.record import record_dataset

    env = {"num_points": points} | ({"image_cameras": ("front",), "image_size": (96, 96)} if image else {})
    record_dataset(root, TASK, episodes, env_kwargs=env, progress=False)
    return root


def run_row(name: str, row: dict, warmup: int, steps: int, work: Path) -> dict:
    from lerobot_pointflowmatch import compat

    out = work / f"{name}.json"
    argv = [
        *row["flags"],
        f"--dataset.repo_id=local/pfm_{TASK}",
        f"--dataset.root={row['data']}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--steps={warmup + steps}",
        f"--log_freq={warmup + steps}",
        "--save_checkpoint=false",
        *compat.train_cli_flags(eval_freq=0),
        f"--output_dir={work / name}",
    ]
    env = {k: v for k, v in os.environ.items() if k != FAST_DATASET} | row.get("env", {})
    env |= {"HF_HUB_OFFLINE": "1", "PYTHONPATH": os.pathsep.join([str(REPO), *sys.path])}
    command = [sys.executable, __file__, "--worker", str(out), "--", *argv]
    result = subprocess.run(command, capture_output=True, text=True, env=env)
    if result.returncode != 0:
        raise SystemExit(f"{name}: lerobot-train failed (exit {result.returncode}):\n{result.stderr[-4000:]}")
    measured = json.loads(out.read_text())[warmup:]
    if not measured:
        raise SystemExit(f"{name}: no step was timed after the {warmup} warm-up steps.")
    per_step = [sum(s[p] for p in PARTS) for s in measured]
    total = sum(per_step)
    step_s = statistics.median(per_step)
    return {
        "what": row["what"],
        "batch": row["batch"],
        "steps": len(measured),
        "step_ms": step_s * 1000,
        "samples_per_s": row["batch"] / step_s,
        "median_ms": {p: statistics.median(s[p] for s in measured) * 1000 for p in PARTS},
        "share": {p: sum(s[p] for s in measured) / total for p in PARTS},
    }


def print_table(results: dict[str, dict], threads: int) -> None:
    import lerobot

    print(
        f"\nlerobot-train steps, LeRobot {lerobot.__version__}, CPU, {threads} torch threads, "
        f"{os.cpu_count()} cores; medians in ms (share of the summed step time)"
    )
    print("| row | batch | samples/s | step | " + " | ".join(PARTS) + " |")
    print("|---|---:|---:|---:|" + "---:|" * len(PARTS))
    for name, r in results.items():
        parts = " | ".join(f"{r['median_ms'][p]:.0f} ({100 * r['share'][p]:.0f} %)" for p in PARTS)
        print(f"| {name} | {r['batch']} | {r['samples_per_s']:.0f} | {r['step_ms']:.0f} | {parts} |")
    for name, r in results.items():
        verdict = "under" if r["share"]["data"] < DATA_SHARE_TARGET else "NOT under"
        print(
            f"{name}: data loading {100 * r['share']['data']:.1f} % of a step, {verdict} 10 %. {r['what']}."
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=list(DATASETS))
    parser.add_argument("--warmup", type=int, default=10, help="steps dropped first")
    parser.add_argument("--steps", type=int, default=50, help="timed steps after the warm-up")
    parser.add_argument("--episodes", type=int, default=10, help="demos recorded per dataset")
    parser.add_argument("--quick", action="store_true", help="smoke test: 3 episodes, 2 + 4 steps")
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args, rest = parser.parse_known_args()
    if args.worker is not None:
        timed_training([a for a in rest if a != "--"], args.worker)
        return
    if rest:
        parser.error(f"unrecognized arguments: {rest}")
    episodes = args.episodes
    if args.quick:
        episodes, args.warmup, args.steps = 3, 2, 4
    import torch

    with tempfile.TemporaryDirectory(prefix="pfm_bench_training_") as tmp:
        work = Path(tmp)
        data = {}
        for name in args.rows:
            if name not in DATASETS:
                parser.error(f"unknown row {name!r}; rows: {list(DATASETS)}")
            kind = DATASETS[name]
            if kind not in data:
                points = 512 if kind == "cloud512" else 256
                data[kind] = record_demos(work / kind, episodes, points, image=kind == "image")
        table = rows(data)
        results = {}
        for name in args.rows:
            print(
                f"[{time.strftime('%H:%M:%S')}] {name}: lerobot-train, {args.warmup} + {args.steps} steps",
                flush=True,
            )
            results[name] = run_row(name, table[name], args.warmup, args.steps, work)
    print_table(results, torch.get_num_threads())
    if args.json:
        from bench_latency import environment  # this folder is on sys.path when a script of it runs

        record = environment("cpu") | {
            "threads": torch.get_num_threads(),
            "warmup": args.warmup,
            "rows": results,
        }
        args.json.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
