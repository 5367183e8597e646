"""``pfm-quickstart``: the main job on the embedded defaults, end to end on the CPU.

1. record scripted-expert demos of a simulated Panda task (``pfm-record``),
2. train PointFlowMatch on them with ``lerobot-train`` (the CPU preset: the config defaults;
   the EMA of the weights is lerobot-train's on LeRobot 0.7, see :func:`ema_flags`),
3. evaluate the checkpoint with ``lerobot-eval`` in the simulator, on episode seeds not used
   for the demos,
4. print the success rate and where the dataset, checkpoint, videos and logs are.
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import datetime
from pathlib import Path

from lerobot_pointflowmatch import cli


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="Any --policy.<field>=<value> is passed on to lerobot-train, "
        "e.g. --policy.down_dims=[64,128,256].",
    )
    parser.add_argument("--task", default="open_drawer", help="simulated task (see pfm-record --help)")
    parser.add_argument("--output-dir", type=Path, default=None, help="default: outputs/quickstart/<time>")
    parser.add_argument("--num-episodes", type=int, default=50, help="expert demos to record")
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
        help="torch threads of lerobot-train and lerobot-eval (OMP_NUM_THREADS); more threads than "
        "free cores make every small op wait on its peers",
    )
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--num-inference-steps", type=int, default=None, help="k at evaluation")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def ema_flags(overrides: list[str]) -> list[str]:
    """lerobot-train's flags for the policy's EMA settings, ``--policy.use_ema`` and
    ``--policy.ema_half_life_steps`` among ``overrides`` or their defaults: on LeRobot 0.7 they
    turn on lerobot-train's EMA with the same half-life (:func:`compat.ema_train_flags`), on
    0.4.4 and 0.6 the policy averages its weights itself."""
    from lerobot_pointflowmatch import compat
    from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig

    given = dict(o[len("--policy.") :].split("=", 1) for o in overrides if "=" in o)
    use_ema = given.get("use_ema", str(PointFlowMatchConfig.use_ema)).lower() not in ("false", "0", "no")
    half_life = float(given.get("ema_half_life_steps", PointFlowMatchConfig.ema_half_life_steps))
    return compat.ema_train_flags(use_ema, half_life)


def main(argv: list[str] | None = None) -> None:
    args, overrides = build_parser().parse_known_args(argv)
    unknown = [a for a in overrides if not a.startswith("--policy.")]
    if unknown:
        raise SystemExit(
            f"unknown arguments {unknown}; only --policy.* overrides are passed to lerobot-train"
        )
    run_dir = args.output_dir or Path("outputs/quickstart") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if run_dir.exists():
        raise SystemExit(f"{run_dir} already exists; choose another --output-dir (nothing was touched).")
    from lerobot_pointflowmatch.envs.panda.tasks import check_task

    check_task(args.task)
    run_dir.mkdir(parents=True)
    data_dir, train_dir, eval_dir = run_dir / "data", run_dir / "train", run_dir / "eval"
    total_start = time.perf_counter()
    env = cli.cli_env(args.train_threads)

    cli.step(
        f"1/3 recording {args.num_episodes} expert demos of {args.task} ({args.points} points) to {data_dir}"
    )
    import datasets

    from lerobot_pointflowmatch import compat
    from lerobot_pointflowmatch.data.record import record_dataset
    from lerobot_pointflowmatch.data.recording_settings import eval_env_flags, read_recording_settings

    datasets.disable_progress_bars()  # one "Map" bar per saved episode drowns the output
    repo_id = f"local/pfm_{args.task}"
    summary = record_dataset(
        data_dir, args.task, args.num_episodes, repo_id, args.seed, {"num_points": args.points}
    )
    cli.step(f"    {summary}")

    cli.step(f"2/3 training with lerobot-train for {args.steps} steps (log: {run_dir / 'train.log'})")
    train_start = time.perf_counter()
    cli.run_streaming(
        [
            cli.console_script("lerobot-train"),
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
            *compat.train_cli_flags(),
            *ema_flags(overrides),
            f"--output_dir={train_dir}",
            *overrides,
        ],
        run_dir / "train.log",
        env,
        cli.train_progress,
    )
    train_seconds = time.perf_counter() - train_start
    # pretrained_model_ema/ where lerobot-train kept the EMA (LeRobot 0.7), else pretrained_model/.
    checkpoint = compat.inference_model_dir(train_dir / "checkpoints" / "last")

    cli.step(
        f"3/3 evaluating with lerobot-eval on {args.eval_episodes} new episodes (log: {run_dir / 'eval.log'})"
    )
    eval_start = time.perf_counter()
    k = [f"--policy.num_inference_steps={args.num_inference_steps}"] if args.num_inference_steps else []
    cli.run_streaming(
        [
            cli.console_script("lerobot-eval"),
            f"--policy.path={checkpoint}",
            "--policy.device=cpu",
            *k,
            *eval_env_flags(read_recording_settings(data_dir)["env"], images=False),
            f"--eval.n_episodes={args.eval_episodes}",
            "--eval.batch_size=1",
            f"--seed={cli.EVAL_SEED + args.seed}",
            f"--output_dir={eval_dir}",
        ],
        run_dir / "eval.log",
        env,
        cli.eval_progress,
    )
    eval_seconds = time.perf_counter() - eval_start
    overall = json.loads((eval_dir / "eval_info.json").read_text())["overall"]
    result = {
        "task": args.task,
        "success_rate": overall["pc_success"] / 100,
        "eval_episodes": overall["n_episodes"],
        "demos": summary.episodes_kept,
        "train_steps": args.steps,
        "record_seconds": round(summary.seconds, 1),
        "train_seconds": round(train_seconds, 1),
        "eval_seconds": round(eval_seconds, 1),
        "total_seconds": round(time.perf_counter() - total_start, 1),
        "dataset": str(data_dir),
        "checkpoint": str(checkpoint),
        "videos": str(eval_dir / "videos"),
        "logs": [str(run_dir / "train.log"), str(run_dir / "eval.log"), str(eval_dir / "eval_info.json")],
    }
    (run_dir / "result.json").write_text(json.dumps(result, indent=2))
    print()
    print(f"{args.task}: success {overall['pc_success']:.0f}% over {overall['n_episodes']} new episodes")
    print(
        f"recording {summary.seconds:.0f} s, training {train_seconds / 60:.1f} min, "
        f"evaluation {eval_seconds / 60:.1f} min, total {result['total_seconds'] / 60:.1f} min"
    )
    print(f"dataset:    {data_dir}")
    print(f"checkpoint: {checkpoint}")
    print(f"videos:     {eval_dir / 'videos'}")
    print(f"logs:       {run_dir / 'train.log'}, {run_dir / 'eval.log'}, {run_dir / 'result.json'}")


if __name__ == "__main__":
    main()
