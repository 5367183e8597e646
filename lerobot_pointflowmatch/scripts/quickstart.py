"""``pfm-quickstart``: the main job on the embedded defaults, end to end on the CPU.

1. record expert demos of the synthetic reaching task as a LeRobotDataset,
2. train PointFlowMatch on them with ``lerobot-train`` (the CPU preset: the config defaults),
3. evaluate the trained checkpoint closed loop on scenes whose seeds were not used in training,
4. print the success rate and where the dataset, checkpoint and logs are.

The simulator (a MuJoCo Panda) is not there yet, so demos and evaluation use the synthetic
task of :mod:`lerobot_pointflowmatch.data.synthetic` with ideal kinematics.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from lerobot_pointflowmatch.scripts.make_synthetic import dir_size_mb

EVAL_SEED_OFFSET = 100_000  # evaluation scenes use seeds far from the training ones


def console_script(name: str) -> str:
    """A console script of this interpreter's environment (it may not be on PATH)."""
    beside = Path(sys.executable).with_name(name)
    found = str(beside) if beside.exists() else shutil.which(name)
    if not found:
        raise SystemExit(f"{name} not found: is lerobot installed in this environment?")
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="Any --policy.<field>=<value> is passed on to lerobot-train, "
        "e.g. --policy.down_dims=[64,128,256].",
    )
    parser.add_argument("--output-dir", type=Path, default=None, help="default: outputs/quickstart/<time>")
    parser.add_argument("--num-episodes", type=int, default=40, help="expert demos to record")
    parser.add_argument("--points", type=int, default=256, help="points per cloud")
    parser.add_argument("--steps", type=int, default=1000, help="training steps")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument(
        "--num-workers",
        type=int,
        default=1,
        help="data-loader workers. LeRobot's loader spends ~25 ms per point-cloud sample, so one "
        "worker loads while the training process (one torch thread, see --train-threads) computes",
    )
    parser.add_argument(
        "--train-threads",
        type=int,
        default=1,
        help="torch threads of lerobot-train (OMP_NUM_THREADS); more threads than free cores make "
        "every small op wait on its peers",
    )
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--num-inference-steps", type=int, default=None, help="k at evaluation")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def step(message: str) -> None:
    print(f"[{datetime.now():%H:%M:%S}] {message}", flush=True)


def main(argv: list[str] | None = None) -> None:
    import datasets

    datasets.disable_progress_bars()  # one "Map" bar per saved episode drowns the output
    args, train_overrides = build_parser().parse_known_args(argv)
    unknown = [a for a in train_overrides if not a.startswith("--policy.")]
    if unknown:
        raise SystemExit(
            f"unknown arguments {unknown}; only --policy.* overrides are passed to lerobot-train"
        )
    run_dir = args.output_dir or Path("outputs/quickstart") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if run_dir.exists():
        raise SystemExit(f"{run_dir} already exists; choose another --output-dir (nothing was touched).")
    run_dir.mkdir(parents=True)
    data_dir, train_dir = run_dir / "data", run_dir / "train"
    total_start = time.perf_counter()

    step(f"1/3 recording {args.num_episodes} expert demos ({args.points} points per cloud) to {data_dir}")
    from lerobot_pointflowmatch.data.synthetic import write_synthetic_dataset

    repo_id = "local/pfm_synthetic_reach"
    dataset = write_synthetic_dataset(data_dir, repo_id, args.num_episodes, args.points, args.seed)
    step(f"    {dataset.meta.total_frames} frames, {dir_size_mb(data_dir):.1f} MB")

    step(f"2/3 training with lerobot-train for {args.steps} steps (log: {run_dir / 'train.log'})")
    command = [
        console_script("lerobot-train"),
        "--policy.type=pointflowmatch",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={data_dir}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--steps={args.steps}",
        f"--batch_size={args.batch_size}",
        f"--save_freq={args.steps}",
        f"--log_freq={max(1, args.steps // 20)}",
        f"--num_workers={args.num_workers}",
        f"--seed={args.seed}",
        "--wandb.enable=false",
        f"--output_dir={train_dir}",
        *train_overrides,
    ]
    env = os.environ | {
        "HF_HUB_OFFLINE": "1",
        "WANDB_MODE": "disabled",
        "PYTHONUNBUFFERED": "1",
        "OMP_NUM_THREADS": str(args.train_threads),
    }
    train_start = time.perf_counter()
    with open(run_dir / "train.log", "w") as log:
        log.write(" ".join(command) + "\n")
        process = subprocess.Popen(
            command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for line in process.stdout:
            log.write(line)
            log.flush()
            if " step:" in line:  # lerobot-train's periodic log line, after a tqdm fragment
                print("    " + line[line.index(" step:") + 1 :].strip(), flush=True)
            elif "Error" in line:
                print("    " + line.strip(), flush=True)
        if process.wait() != 0:
            raise SystemExit(f"lerobot-train failed (exit {process.returncode}); see {run_dir / 'train.log'}")
    train_seconds = time.perf_counter() - train_start
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"

    step(f"3/3 evaluating {args.eval_episodes} episodes on unseen scenes")
    import torch
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import PointFlowMatchPolicy
    from lerobot_pointflowmatch.data.synthetic import evaluate_closed_loop

    torch.manual_seed(args.seed)
    policy = PointFlowMatchPolicy.from_pretrained(checkpoint).eval()
    if args.num_inference_steps:
        policy.config.num_inference_steps = args.num_inference_steps
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    seeds = range(EVAL_SEED_OFFSET + args.seed, EVAL_SEED_OFFSET + args.seed + args.eval_episodes)
    eval_start = time.perf_counter()
    rate, results = evaluate_closed_loop(policy, pre, post, seeds, args.points)
    eval_seconds = time.perf_counter() - eval_start

    summary = {
        "success_rate": rate,
        "successes": int(sum(results)),
        "eval_episodes": len(results),
        "num_inference_steps": policy.config.num_inference_steps,
        "train_steps": args.steps,
        "train_seconds": round(train_seconds, 1),
        "eval_seconds": round(eval_seconds, 1),
        "total_seconds": round(time.perf_counter() - total_start, 1),
        "dataset": str(data_dir),
        "checkpoint": str(checkpoint),
        "train_log": str(run_dir / "train.log"),
    }
    (run_dir / "eval_info.json").write_text(json.dumps(summary, indent=2))
    print()
    print(
        f"success rate: {rate:.0%} ({sum(results)}/{len(results)} unseen scenes, "
        f"k={summary['num_inference_steps']})"
    )
    print(
        f"training {train_seconds / 60:.1f} min, evaluation {eval_seconds:.0f} s, "
        f"total {summary['total_seconds'] / 60:.1f} min"
    )
    print(f"dataset:    {data_dir}")
    print(f"checkpoint: {checkpoint}")
    print(f"logs:       {run_dir / 'train.log'}, {run_dir / 'eval_info.json'}")


if __name__ == "__main__":
    main()
