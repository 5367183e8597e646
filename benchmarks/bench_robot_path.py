"""The real-robot path on the simulated Panda, end to end through LeRobot's own robot CLIs, and
the same checkpoint under lerobot-eval on the same scenes.

1. ``lerobot-record --robot.type=pfm_sim_panda --teleop.type=pfm_sim_expert``: expert demos with
   RGB and depth (uint16 mm, LeRobot's depth video), no cloud; the robot writes its cameras' true
   calibration file and each episode's outcome;
2. ``lerobot-train --policy.cloud.calibration=<that file>``: the cloud made in the policy's
   pre-processor from the four depth images (crop to the task's workspace above the table,
   ``num_points`` points), at the main job's budget and with its weight average (lerobot-train's
   EMA on LeRobot 0.7);
3. ``lerobot-rollout --strategy.type=episodic``: the checkpoint drives the robot for
   ``--episodes`` episodes, success read from the robot's outcome file;
4. ``lerobot-eval --env.type=panda_pointcloud --env.depth_images=true`` on the same checkpoint and
   the same scenes (the rollout's robot seeds are lerobot-eval's episode seeds): the env passes
   the same four depth images, with the same depth noise (``--env.depth_noise``), and the
   policy's pre-processor makes the cloud.

Prints a table (success, 95 % Wilson interval) and writes ``result.json`` in the run folder::

    python benchmarks/bench_robot_path.py --task open_drawer --output-dir outputs/robot_path
    python benchmarks/bench_robot_path.py --task open_drawer --depth-noise medium ...
    python benchmarks/bench_robot_path.py --depth-noise low --edge-jump 0.03 --outlier-neighbors 16 ...

``--edge-jump`` and ``--outlier-neighbors`` turn on the pre-processor's depth-edge filter and
statistical outlier removal (``--policy.cloud.edge_jump`` / ``outlier_neighbors``) for training;
the checkpoint's saved pre-processor applies them in the rollout and in lerobot-eval too.

``--demos-from <earlier run folder>`` trains on the demos and calibration an earlier run recorded
(same task and depth noise). Needs LeRobot 0.7 (its sim-robot episodes and lerobot-rollout).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from math import nan
from pathlib import Path

from bench_chance import wilson_interval  # this folder is on sys.path when a script of it runs

from lerobot_pointflowmatch import PointFlowMatchConfig, cli, compat
from lerobot_pointflowmatch.envs.cloud_settings import TABLE_CLEARANCE
from lerobot_pointflowmatch.envs.depth_noise import LEVELS
from lerobot_pointflowmatch.envs.panda.tasks import check_task, make_task
from lerobot_pointflowmatch.robots.pfm_sim_panda.outcomes import read_outcomes, summarize

TABLE_TOP = 0.75  # metres, the Panda scene's table
FPS = 10
EPISODE_TIME_S = 60  # LeRobot's wall-clock limit per episode, beyond any task's time limit


def crop_box(task: str) -> tuple[list[float], list[float]]:
    """The cloud's crop box (world frame, metres): the task's workspace, its floor just above the
    table top as the env's clouds have it."""
    workspace = make_task(task).info.workspace
    return [*workspace.low[:2], TABLE_TOP + TABLE_CLEARANCE], list(workspace.high)


def robot_flags(args: argparse.Namespace, seed: int, outcomes: Path) -> list[str]:
    return [
        "--robot.type=pfm_sim_panda",
        f"--robot.task={args.task}",
        f"--robot.fps={FPS}",
        f"--robot.seed={seed}",
        f"--robot.depth_noise={args.depth_noise}",
        f"--robot.outcomes_path={outcomes}",
    ]


def dataset_flags(repo_id: str, root: Path, episodes: int, task: str) -> list[str]:
    return [
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.num_episodes={episodes}",
        f"--dataset.single_task={task.replace('_', ' ')}",
        f"--dataset.fps={FPS}",
        f"--dataset.episode_time_s={EPISODE_TIME_S}",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--play_sounds=false",
    ]


def cloud_filter_flags(args: argparse.Namespace) -> list[str]:
    """The pre-processor's optional filters of stray depth returns, as lerobot-train flags."""
    flags = [] if args.edge_jump is None else [f"--policy.cloud.edge_jump={args.edge_jump}"]
    if args.outlier_neighbors:
        flags.append(f"--policy.cloud.outlier_neighbors={args.outlier_neighbors}")
    return flags


def depth_label(level: str) -> str:
    return "exact depth" if level == "none" else f"depth noise {level}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="open_drawer")
    parser.add_argument("--demos", type=int, default=50)
    parser.add_argument("--steps", type=int, default=1000, help="training steps (the main job's)")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--points", type=int, default=256)
    parser.add_argument("--episodes", type=int, default=50, help="rollout and evaluation episodes")
    parser.add_argument("--depth-noise", default="none", choices=list(LEVELS))
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument(
        "--edge-jump", type=float, default=None, help="--policy.cloud.edge_jump (default: off)"
    )
    parser.add_argument(
        "--outlier-neighbors", type=int, default=0, help="--policy.cloud.outlier_neighbors (default 0: off)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=2,
        help="OMP_NUM_THREADS of every CLI (1 beside another CPU-bound job: two threads sharing a core "
        "with it wait on each other)",
    )
    parser.add_argument("--skip-eval", action="store_true", help="no lerobot-eval beside the rollout")
    parser.add_argument(
        "--demos-from",
        type=Path,
        help="reuse the demos and calibration an earlier run of this script recorded",
    )
    parser.add_argument("--output-dir", type=Path, required=True)
    args = parser.parse_args(argv)
    check_task(args.task)
    if compat.LINE != "0.7":
        sys.exit(
            f"LeRobot {compat.LINE}: the robot path needs LeRobot 0.7 (sim-robot episodes, lerobot-rollout)."
        )
    run = args.output_dir
    if run.exists() and any(run.iterdir()):
        sys.exit(f"{run} is not empty; pass a new --output-dir (nothing is overwritten).")
    run.mkdir(parents=True, exist_ok=True)
    env = cli.cli_env(args.threads)
    timings: dict[str, float] = {}

    def timed(name: str, command: list[str], show=cli.eval_progress) -> None:
        cli.step(f"{name}: {Path(command[0]).name} (log: {run / (name + '.log')})")
        start = time.perf_counter()
        cli.run_streaming(command, run / f"{name}.log", env, show)
        timings[name] = round(time.perf_counter() - start, 1)

    demos = args.demos_from or run
    calibration, demo_outcomes = demos / "calibration.json", demos / "record_outcomes.jsonl"
    if args.demos_from is None:
        timed(
            "record",
            [cli.console_script("lerobot-record"), *robot_flags(args, 0, demo_outcomes),
             f"--robot.camera_calibration_path={calibration}", "--teleop.type=pfm_sim_expert",
             *dataset_flags("local/pfm_sim_demos", run / "data", args.demos, args.task)],
        )  # fmt: skip
    expert = summarize(demo_outcomes)

    low, high = crop_box(args.task)
    timed(
        "train",
        [cli.console_script("lerobot-train"), "--policy.type=pointflowmatch",
         "--dataset.repo_id=local/pfm_sim_demos", f"--dataset.root={demos / 'data'}",
         f"--policy.cloud.calibration={calibration}",
         "--policy.cloud.min_depth=0.011",  # LeRobot's depth video gives no-return pixels back at 10 mm
         f"--policy.cloud.crop_low=[{','.join(map(str, low))}]",
         f"--policy.cloud.crop_high=[{','.join(map(str, high))}]",
         f"--policy.cloud.num_points={args.points}", *cloud_filter_flags(args),
         "--policy.device=cpu", "--policy.push_to_hub=false",
         f"--steps={args.steps}", f"--batch_size={args.batch_size}", f"--save_freq={args.steps}",
         f"--log_freq={max(1, args.steps // 20)}", "--num_workers=2", f"--seed={args.seed}",
         *compat.ema_train_flags(True, PointFlowMatchConfig.ema_half_life_steps),  # as the main job
         *compat.train_cli_flags(), f"--output_dir={run / 'train'}"],
        cli.train_progress,
    )  # fmt: skip
    checkpoint = compat.inference_model_dir(run / "train" / "checkpoints" / "last")

    rollout_outcomes = run / "rollout_outcomes.jsonl"
    timed(
        "rollout",
        [cli.console_script("lerobot-rollout"), *robot_flags(args, cli.EVAL_SEED, rollout_outcomes),
         f"--policy.path={checkpoint}", "--device=cpu", f"--fps={FPS}", "--strategy.type=episodic",
         "--strategy.reset_to_initial_position=false", "--return_to_initial_position=false",
         *dataset_flags("local/rollout_pfm_sim", run / "rollout", args.episodes, args.task)],
    )  # fmt: skip
    rollout = summarize(rollout_outcomes)
    rows = [("expert (lerobot-record)", expert), ("policy, lerobot-rollout", rollout)]

    if not args.skip_eval:
        timed(
            "eval",
            [cli.console_script("lerobot-eval"), f"--policy.path={checkpoint}", "--policy.device=cpu",
             "--env.type=panda_pointcloud", f"--env.task={args.task}", "--env.depth_images=true",
             f"--env.depth_noise={args.depth_noise}",  # the depth the robot gave the rollout
             # LeRobot types the env's depth as tensors and refuses a policy reading depth images
             # unless a rename map is given (it then skips that check): an identity map.
             '--rename_map={"observation.images.overview": "observation.images.overview"}',
             f"--env.cloud.num_points={args.points}", f"--eval.n_episodes={args.episodes}",
             "--eval.batch_size=1", f"--seed={cli.EVAL_SEED}", f"--output_dir={run / 'eval'}"],
        )  # fmt: skip
        overall = json.loads((run / "eval" / "eval_info.json").read_text())["overall"]
        n = int(overall["n_episodes"])
        k = round(overall["pc_success"] * n / 100)
        rows.append(
            (
                f"policy, lerobot-eval ({depth_label(args.depth_noise)})",
                {"episodes": n, "successes": k, "success_rate": k / n},
            )
        )

    seeds = [o.seed for o in read_outcomes(rollout_outcomes)]
    result = {
        "task": args.task,
        "depth_noise": args.depth_noise,
        "demos": expert["episodes"],
        "demos_from": str(args.demos_from) if args.demos_from else None,
        "train_steps": args.steps,
        "batch_size": args.batch_size,
        "num_points": args.points,
        "edge_jump": args.edge_jump,
        "outlier_neighbors": args.outlier_neighbors,
        "threads": args.threads,
        "train_seed": args.seed,
        "rollout_seeds": [min(seeds), max(seeds)] if seeds else None,
        "rows": [{"what": what, **numbers} for what, numbers in rows],
        "seconds": timings,
        "lerobot": compat.LINE,
    }
    (run / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    filters = " ".join(cloud_filter_flags(args)) or "no filters"
    print(
        f"\n{args.task}, depth noise {args.depth_noise}, {expert['episodes']} demos, {args.steps} steps, "
        f"{filters}\n"
    )
    print("| run | episodes | success | 95 % interval |")
    print("|---|---:|---:|---|")
    for what, numbers in rows:
        lo, hi = (
            wilson_interval(numbers["successes"], numbers["episodes"]) if numbers["episodes"] else (nan, nan)
        )
        print(
            f"| {what} | {numbers['episodes']} | {100 * numbers['success_rate']:.0f} % | "
            f"{100 * lo:.0f}-{100 * hi:.0f} % |"
        )


if __name__ == "__main__":
    main()
