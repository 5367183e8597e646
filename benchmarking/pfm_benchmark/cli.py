"""``pfm-benchmark``: compare PointFlowMatch's objectives and baselines through the real CLIs and
write a report (``docs/RESULTS*.md``, its plots beside it).

For each task it records the scripted-expert demos once (``pfm-record``: point clouds plus the
RGB image of one camera), so every method trains on the same demos. For each method and training
seed it trains with ``lerobot-train`` on the budget (steps, batch, seed) and evaluates with
``lerobot-eval`` on episode seeds the demos never used, every PointFlowMatch method again at each
k of ``--ks``; each checkpoint's policy call is timed in this process.

    pfm-benchmark                                  # the budgets and their estimated cost; runs nothing
    pfm-benchmark --budget ci                      # a smoke run (minutes)
    pfm-benchmark --budget cpu_long                # docs/RESULTS.md, about 40 process-hours
    pfm-benchmark --suite metaworld --budget metaworld         # docs/RESULTS_metaworld.md
    pfm-benchmark --budget cpu_long --resume --output-dir outputs/benchmark/<time>   # continue a run
    pfm-benchmark --budget cpu_long --resume --report-only --results-json docs/runs/panda_cpu_long.json
    pfm-benchmark --suite metaworld --budget metaworld --launcher slurm --slurm-partition cpu   # SLURM jobs

Finished sub-runs are re-used with ``--resume``: those the record (``results.json``, a second copy
with ``--results-json``) holds complete without their files, else a checkpoint, an
``eval_info.json`` or a latency file of the run directory; a training stopped half-way resumes
from its last checkpoint, other unfinished sub-runs are moved aside, never deleted.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from datetime import datetime
from pathlib import Path

from lerobot_pointflowmatch.cli import step
from pfm_benchmark import record as records
from pfm_benchmark.budgets import DEFAULT_BUDGET, DEFAULT_RESULTS, METHODS, budget_listing, default_results
from pfm_benchmark.provenance import machine_info
from pfm_benchmark.report import write_report
from pfm_benchmark.rundir import MANIFEST, RESULTS_FILE
from pfm_benchmark.runner import missing_results, run_grid
from pfm_benchmark.settings import FINGERPRINT, TRAINING_FINGERPRINT, Settings, budget_changes, resolve
from pfm_benchmark.subrun import Outcome


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Without --budget it lists the budgets with their size and estimated cost, and runs "
        "nothing. Each budget's field is overridable by its flag.",
    )
    parser.add_argument(
        "--suite",
        choices=sorted(DEFAULT_BUDGET),
        default="panda",
        help="the tasks' simulator (default panda)",
    )
    parser.add_argument(
        "--budget",
        default=None,
        help="preset of the suite; in metaworld, ci means metaworld_ci (none: list the budgets, run nothing)",
    )
    parser.add_argument("--tasks", nargs="+", default=None, help="a subset of the suite's tasks")
    parser.add_argument("--methods", nargs="+", default=None, choices=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="training seeds")
    parser.add_argument("--num-episodes", type=int, default=None, help="demos per task")
    parser.add_argument("--steps", type=int, default=None, help="training steps (every method)")
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--eval-episodes", type=int, default=None)
    parser.add_argument(
        "--ks", nargs="*", type=int, default=None, help="inference steps for CFM and DDIM (none: no k sweep)"
    )
    parser.add_argument("--points", type=int, default=None, help="points per cloud")
    parser.add_argument(
        "--periodic-evals",
        type=int,
        default=None,
        help="checkpoints along each PointFlowMatch training evaluated for DP3's statistic (0: none)",
    )
    parser.add_argument(
        "--periodic-episodes", type=int, default=None, help="episodes of each periodic evaluation"
    )
    parser.add_argument(
        "--periodic-methods",
        nargs="+",
        default=None,
        metavar="METHOD",
        help="the PointFlowMatch methods whose trainings get periodic evaluations (default: the budget's)",
    )
    parser.add_argument(
        "--episode-length",
        type=int,
        default=None,
        help="evaluation time limit (Panda: control ticks; Meta-World: env steps, default 200)",
    )
    parser.add_argument("--num-workers", type=int, default=None, help="lerobot-train data-loader workers")
    parser.add_argument(
        "--eval-batch-size",
        type=int,
        default=None,
        help="episodes each lerobot-eval runs side by side in one process (default: the budget's)",
    )
    parser.add_argument("--threads", type=int, default=1, help="OMP_NUM_THREADS of every CLI")
    parser.add_argument("--device", default="cpu", help="--policy.device of training and evaluation")
    parser.add_argument(
        "--output-dir", type=Path, default=None, help="runs; default outputs/benchmark/<time>"
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=None,
        help="the report to write (default: for the suite's default budget "
        + ", ".join(f"{suite} {path}" for suite, path in DEFAULT_RESULTS.items())
        + "; for another budget docs/RESULTS_<budget>.md)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue an existing --output-dir, re-using finished runs"
    )
    parser.add_argument(
        "--results-json",
        type=Path,
        default=None,
        metavar="JSON",
        help="keep a copy of the runs' record (every result and its command) there too, updated after "
        "every result, e.g. docs/runs/<name>.json; with --resume every sub-run it holds complete is "
        "re-used even where --output-dir lost its files (or is new)",
    )
    parser.add_argument(
        "--trainings-from",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="evaluate the demos and checkpoints of that earlier run (same training budget) instead of "
        "recording and training, e.g. with more --eval-episodes; nothing in it is written",
    )
    parser.add_argument(
        "--compare-with",
        type=Path,
        nargs="+",
        default=[],
        metavar="JSON",
        help="records of other budgets of the suite whose trained methods the report's 'Other budgets' "
        "section sets beside this run's, on the same tasks",
    )
    parser.add_argument(
        "--note", default=None, help="a paragraph for the report's head (how the run was done, caveats)"
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="with --resume: write the report from the record of --output-dir or --results-json, run nothing",
    )
    launching = parser.add_argument_group(
        "launcher", "how the grid's sub-runs run; the record and the report are the same whichever runs them"
    )
    launching.add_argument(
        "--launcher",
        choices=LAUNCHERS,
        default="local",
        help="local (default): one after the other in this process; submitit-local: each task's demos "
        "and each sub-run a job of its own (a process on this machine, through submitit); slurm: each "
        "a SLURM job (submitit), this process waiting for them",
    )
    launching.add_argument(
        "--max-parallel",
        type=int,
        default=None,
        metavar="N",
        help="jobs in flight at once (default: submitit-local the cores / --threads, slurm no limit)",
    )
    launching.add_argument(
        "--retries",
        type=int,
        default=None,
        metavar="N",
        help="times a failed or killed job is submitted again, resuming what it did (default 2)",
    )
    launching.add_argument(
        "--slurm-partition", default=None, metavar="NAME", help="the SLURM partition of every job"
    )
    launching.add_argument(
        "--slurm-time",
        type=int,
        default=None,
        metavar="MINUTES",
        help="each SLURM job's time limit (default 240); a job that reaches it is requeued and resumes",
    )
    launching.add_argument(
        "--slurm-cpus",
        type=int,
        default=None,
        metavar="N",
        help="CPUs per SLURM job (default: --threads plus the budget's data-loader workers)",
    )
    launching.add_argument(
        "--slurm-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one more sbatch option of every job, e.g. account=myproject or qos=normal (repeatable)",
    )
    return parser


# --launcher: the in-process one (runner.run_grid), else submitit's (grid.py, imported only then).
LAUNCHERS = ("local", "submitit-local", "slurm")
# Flags that say how the grid is launched, not what it runs: the record's invocation leaves them out.
LAUNCH_FLAGS = (
    "--launcher",
    "--max-parallel",
    "--retries",
    "--slurm-partition",
    "--slurm-time",
    "--slurm-cpus",
    "--slurm-option",
)


def launch_options(parser: argparse.ArgumentParser, args: argparse.Namespace):
    """The launcher's options (a :class:`~pfm_benchmark.grid.LaunchOptions`), None for the
    in-process launcher; a flag of a launcher other than the one chosen is a usage error."""
    slurm = {
        "--slurm-partition": args.slurm_partition,
        "--slurm-time": args.slurm_time,
        "--slurm-cpus": args.slurm_cpus,
        "--slurm-option": args.slurm_option or None,
    }
    jobs = {"--max-parallel": args.max_parallel, "--retries": args.retries}
    if args.launcher != "slurm" and any(v is not None for v in slurm.values()):
        given = [name for name, value in slurm.items() if value is not None]
        parser.error(f"{', '.join(given)} only with --launcher slurm")
    if args.launcher == "local":
        if any(v is not None for v in jobs.values()):
            given = [name for name, value in jobs.items() if value is not None]
            parser.error(f"{', '.join(given)} only with --launcher submitit-local or slurm")
        return None
    from pfm_benchmark.grid import LaunchOptions

    options = {}
    for item in args.slurm_option:
        key, equals, value = item.partition("=")
        if not equals or not key:
            parser.error(f"--slurm-option {item!r}: expected KEY=VALUE (an sbatch option without its --)")
        options[key.removeprefix("--")] = value
    if args.retries is not None and args.retries < 0:
        parser.error(f"--retries must be >= 0, got {args.retries}")
    return LaunchOptions(
        launcher=args.launcher,
        max_parallel=args.max_parallel,
        retries=2 if args.retries is None else args.retries,
        slurm_partition=args.slurm_partition,
        slurm_time=240 if args.slurm_time is None else args.slurm_time,
        slurm_options=options,
        slurm_cpus=args.slurm_cpus,
    )


# ----------------------------------------------------------------------------- checks
def check_trainings_from(settings: Settings) -> None:
    """``--trainings-from``: an earlier pfm-benchmark run with the same training budget."""
    source = settings.trainings_dir
    manifest = source / MANIFEST
    if not manifest.exists():
        raise SystemExit(f"--trainings-from {source} is not a pfm-benchmark run (no {MANIFEST}).")
    changes = budget_changes(
        Settings.from_json(json.loads(manifest.read_text())), settings, TRAINING_FINGERPRINT
    )
    if changes:
        raise SystemExit(f"--trainings-from {source} was trained with another budget ({changes}).")


def check_run(args: argparse.Namespace, settings: Settings, run_dir: Path) -> None:
    """Refuse, before anything is written, what would mix runs that are not comparable."""
    if args.report_only and not (args.resume and (args.output_dir or args.results_json)):
        raise SystemExit(
            "--report-only needs --resume and the --output-dir or --results-json of an existing run."
        )
    if args.report_only and not (
        (run_dir / MANIFEST).exists()
        or (run_dir / RESULTS_FILE).exists()
        or (args.results_json is not None and args.results_json.exists())
    ):
        # Else it would write an empty report, by default over the suite's own in docs/.
        where = args.results_json if args.results_json is not None else run_dir
        raise SystemExit(f"--report-only: there is no run at {where} (nothing was written).")
    if settings.trainings_from:
        check_trainings_from(settings)
    if args.results_json is not None and args.results_json.exists():
        if not args.resume:
            raise SystemExit(
                f"{args.results_json} already holds a record of runs; pass --resume to continue it (its "
                "finished runs are re-used) or choose another --results-json (nothing was touched)."
            )
        recorded = records.load(args.results_json).get("settings")
        changes = recorded and budget_changes(Settings.from_json(recorded), settings, FINGERPRINT)
        if changes:
            raise SystemExit(
                f"--results-json {args.results_json} holds runs of a different budget ({changes}); finished "
                "runs would not be comparable. Use another --results-json."
            )
    if run_dir.exists():
        manifest = run_dir / MANIFEST
        if not args.resume:
            raise SystemExit(
                f"{run_dir} already exists; pass --resume to continue it (finished runs are re-used) or "
                "choose another --output-dir (nothing was touched)."
            )
        if not manifest.exists():
            raise SystemExit(f"{run_dir} is not a pfm-benchmark run (no {MANIFEST}); nothing was touched.")
        changes = budget_changes(Settings.from_json(json.loads(manifest.read_text())), settings, FINGERPRINT)
        if changes:
            raise SystemExit(
                f"--resume with a different budget ({changes}); finished runs would not be "
                "comparable. Use another --output-dir."
            )


def load_other_records(args: argparse.Namespace, settings: Settings) -> list[dict]:
    """``--compare-with``: each record as {"path", "record", "differs"} (how its budget differs from
    this run's), checked before anything runs: it exists, is a record of the same suite, and is not
    this run's own."""
    others = []
    for path in args.compare_with:
        if not path.exists():
            raise SystemExit(f"--compare-with {path}: no such record of runs.")
        if args.results_json is not None and path.resolve() == args.results_json.resolve():
            raise SystemExit(f"--compare-with {path} is this run's own --results-json.")
        other = records.load(path)
        if not other.get("settings", {}).get("budget"):
            raise SystemExit(f"--compare-with {path}: the record has no settings (no finished invocation).")
        other_settings = Settings.from_json(other["settings"])
        if other_settings.suite != settings.suite:
            raise SystemExit(
                f"--compare-with {path} is a record of the {other_settings.suite} suite, this run is "
                f"{settings.suite}'s."
            )
        differs = budget_changes(other_settings, settings, FINGERPRINT)
        others.append({"path": shown_path(path), "record": other, "differs": differs})
    return others


# ----------------------------------------------------------------------------- the command line
def shown_path(path: Path | str) -> str:
    """A path as a report shows it: relative to the working directory when it lies under it."""
    text = str(path)
    if os.path.isabs(text):
        relative = os.path.relpath(text, os.getcwd())
        if not relative.startswith(".."):
            return relative
    return text


def invocation(argv: list[str] | None) -> str:
    """The command that runs this report's runs again from scratch: this one without the flags
    that only say where an earlier run is, how to write its report or how to launch its jobs
    (:data:`LAUNCH_FLAGS`), its paths as :func:`shown_path` shows them."""
    args, shown_args = list(sys.argv[1:] if argv is None else argv), []
    while args:
        arg = args.pop(0)
        name = arg.split("=", 1)[0]
        if name in ("--resume", "--report-only"):
            continue
        if name in ("--output-dir", "--note", "--results-json", *LAUNCH_FLAGS):
            if "=" not in arg and args:
                args.pop(0)
            continue
        if "=" in arg and name.startswith("--"):
            arg = f"{name}={shown_path(arg.split('=', 1)[1])}"
        shown_args.append(shown_path(arg))
    return shlex.join(["pfm-benchmark", *shown_args])


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.budget is None:
        print("pfm-benchmark runs nothing without --budget. The budgets (pfm-benchmark --budget NAME; the")
        print("cost in process-hours of a 2-core CPU shared by two processes):\n")
        print("\n".join(budget_listing()))
        return
    try:
        settings = resolve(args)
    except ValueError as error:  # a budget or task the suite does not have, named
        parser.error(str(error))
    launcher = launch_options(parser, args)
    args.results = args.results or Path(default_results(settings.suite, settings.budget))
    run_dir = args.output_dir or Path("outputs/benchmark") / datetime.now().strftime("%Y%m%d-%H%M%S")
    check_run(args, settings, run_dir)
    other_records = load_other_records(args, settings)
    record = records.RunRecord(run_dir, copy=args.results_json, writable=not args.report_only)
    if not args.report_only:  # --report-only writes nothing but the report
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / MANIFEST).write_text(json.dumps(settings.to_json(), indent=1) + "\n")
        record.update(settings=settings.to_json())  # a record's settings: --resume checks against them
    start = time.perf_counter()
    step(
        f"pfm-benchmark, budget {settings.budget}: tasks {list(settings.tasks)}, methods "
        f"{list(settings.methods)}, seeds {list(settings.seeds)}, {settings.steps} steps, in {run_dir}"
    )
    if args.report_only:
        outcome = Outcome(missing=missing_results(settings, record.data))
    else:
        import datasets

        datasets.disable_progress_bars()
        if launcher is None:
            outcome = run_grid(settings, run_dir, record)
        else:
            from pfm_benchmark.grid import launch

            outcome = launch(settings, run_dir, record, launcher, copy=args.results_json)
    facts = {
        "settings": settings.to_json(),
        "invocation": invocation(argv),
        "failures": outcome.failures,
        "missing": outcome.missing,
        "note": args.note,
    }
    if not args.report_only or "machine" not in record.data:  # else the runs' machine, not the report's
        facts |= {
            "machine": machine_info(settings.device),
            "date": f"{datetime.now():%Y-%m-%d %H:%M}",
            "total_minutes": None if args.report_only else (time.perf_counter() - start) / 60,
        }
    record.update(**facts)
    report_record = shown_path(args.results_json) if args.results_json else None
    success_png, k_png = write_report(record.data, args.results, other_records, report_record)
    kept = (
        f"from the record of {args.results_json or run_dir}, nothing else written"
        if args.report_only
        else f"runs and their record in {run_dir}"
    )
    step(f"wrote {args.results}, {success_png} and {k_png} ({kept})")
    if outcome.failures:
        raise SystemExit(f"{len(outcome.failures)} run(s) failed: " + "; ".join(outcome.failures))


if __name__ == "__main__":
    main()
