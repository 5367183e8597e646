"""``pfm-benchmark``: regenerate ``docs/RESULTS.md`` (and its plots) from the real CLIs.

For each task it records the scripted-expert demos once (``pfm-record``, point clouds plus
the RGB image of one camera), so every method trains on the same demos. For each method
and training seed it trains with ``lerobot-train`` on one budget (steps, batch, seed) and
evaluates with ``lerobot-eval`` on episode seeds the demos never used; PointFlowMatch's
CFM and DDIM objectives are evaluated again at every k of ``--ks``. Each checkpoint's
inference latency is timed in this process (see :func:`measure_latency`). The table
(methods x tasks, mean and spread over training seeds, the paper's numbers beside), the k
table, the machine, the budget and every command go to ``--results``; the plots beside it.
The runs are in :mod:`lerobot_pointflowmatch.benchmarking` (``runner.py``), the methods and
budgets in ``budgets.py``, the report in ``report.py``.

    pfm-benchmark                                  # docs/RESULTS.md: budget cpu_long, ~40 process-hours
    pfm-benchmark --budget ci                      # a smoke run (minutes)
    pfm-benchmark --suite metaworld                # docs/RESULTS_metaworld.md: DP3's 12 tasks, a night
    pfm-benchmark --suite metaworld --budget ci    # its smoke run
    pfm-benchmark --budget cpu                     # docs/RESULTS_cpu.md (a budget's own report): hours
    pfm-benchmark --resume --output-dir outputs/benchmark/<time>   # continue an interrupted run

Finished sub-runs (a checkpoint, an ``eval_info.json``, a latency file) are re-used when a
run is continued with ``--resume``; a training stopped half-way resumes from its last
checkpoint, other unfinished sub-runs are moved aside, never deleted. The record
of the runs (``results.json``, :mod:`lerobot_pointflowmatch.benchmarking.results_file`; a second copy
with ``--results-json``) is enough: every sub-run it holds complete is re-used without its files.
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import datetime
from pathlib import Path

from lerobot_pointflowmatch.benchmarking import results_file
from lerobot_pointflowmatch.benchmarking.budgets import (
    BUDGETS,
    DEFAULT_BUDGET,
    DEFAULT_RESULTS,
    METHODS,
    default_results,
)
from lerobot_pointflowmatch.benchmarking.report import write_report
from lerobot_pointflowmatch.benchmarking.runner import (
    FINGERPRINT,
    Benchmark,
    budget_changes,
    check_trainings_from,
    invocation,
    machine_info,
    resolve_settings,
)
from lerobot_pointflowmatch.cli import step


# ----------------------------------------------------------------------------- arguments
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Budgets (each field overridable by its flag):\n"
        + "\n".join(
            f"  {name} ({b.suite}): {b.description}; {len(b.tasks)} task(s), seeds {list(b.seeds)}, "
            f"{b.num_episodes} demos, {b.steps} steps x batch {b.batch_size}, {b.eval_episodes} eval "
            f"episodes, {b.points} points"
            for name, b in BUDGETS.items()
        ),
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
        help="preset of the suite (default: "
        + ", ".join(f"{suite} {name}" for suite, name in DEFAULT_BUDGET.items())
        + "); in metaworld, ci means metaworld_ci",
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
        help="the PointFlowMatch methods whose trainings get periodic evaluations (default: the budget's; "
        "metaworld_methods: pfm_cfm only, every PointFlowMatch method elsewhere)",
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
        help="episodes each lerobot-eval runs side by side in one process (default: the budget's, "
        "Meta-World 10, the Panda 1)",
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
        + "; for another budget docs/RESULTS_<budget>.md, e.g. docs/RESULTS_metaworld_methods.md)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue an existing --output-dir, re-using finished runs"
    )
    parser.add_argument(
        "--results-json",
        type=Path,
        default=None,
        metavar="JSON",
        help="keep a copy of the runs' record (results.json: every result and its command) there too, "
        "updated after every result, e.g. beside the report under version control; with --resume every "
        "sub-run it holds complete is re-used even where --output-dir lost its files (or is new)",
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
        help="records (--results-json files) of other budgets of the suite whose trained methods the "
        "report's 'Other budgets' section sets beside this run's, on the same tasks (e.g. a longer "
        "training or a larger network: what was tried where the budget falls short)",
    )
    parser.add_argument(
        "--note", default=None, help="a paragraph for the report's head (how the run was done, caveats)"
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="with --resume: write the report from the finished runs of --output-dir, run nothing",
    )
    return parser


def load_other_records(args: argparse.Namespace, settings: dict) -> list[dict]:
    """``--compare-with``: each record as {"path", "record", "differs"} (how its budget differs from
    this run's), checked before anything runs: it exists, is a record of the same suite, and is not
    this run's own."""
    others = []
    for path in args.compare_with:
        if not path.exists():
            raise SystemExit(f"--compare-with {path}: no such record of runs.")
        if args.results_json is not None and path.resolve() == args.results_json.resolve():
            raise SystemExit(f"--compare-with {path} is this run's own --results-json.")
        record = results_file.load(path)
        other = record.get("settings", {})
        if not other.get("budget"):
            raise SystemExit(f"--compare-with {path}: the record has no settings (no finished invocation).")
        if other.get("suite", "panda") != settings["suite"]:
            raise SystemExit(
                f"--compare-with {path} is a record of the {other.get('suite', 'panda')} suite, this run is "
                f"{settings['suite']}'s."
            )
        others.append(
            {"path": str(path), "record": record, "differs": budget_changes(other, settings, FINGERPRINT)}
        )
    return others


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        settings = resolve_settings(args)
    except ValueError as error:  # a budget or task the suite does not have, named
        parser.error(str(error))
    args.results = args.results or Path(default_results(args.suite, settings["budget"]))
    run_dir = args.output_dir or Path("outputs/benchmark") / datetime.now().strftime("%Y%m%d-%H%M%S")
    if args.report_only and not (args.resume and (args.output_dir or args.results_json)):
        raise SystemExit(
            "--report-only needs --resume and the --output-dir or --results-json of an existing run."
        )
    if settings["trainings_from"]:
        check_trainings_from(settings)
    other_records = load_other_records(args, settings)
    manifest = run_dir / "benchmark.json"
    if args.results_json is not None and args.results_json.exists():
        if not args.resume:
            raise SystemExit(
                f"{args.results_json} already holds a record of runs; pass --resume to continue it (its "
                "finished runs are re-used) or choose another --results-json (nothing was touched)."
            )
        changes = budget_changes(
            results_file.load(args.results_json).get("settings", {}), settings, FINGERPRINT
        )
        if changes:
            raise SystemExit(
                f"--results-json {args.results_json} holds runs of a different budget ({changes}); finished "
                "runs would not be comparable. Use another --results-json."
            )
    if run_dir.exists():
        if not args.resume:
            raise SystemExit(
                f"{run_dir} already exists; pass --resume to continue it (finished runs are re-used) or "
                "choose another --output-dir (nothing was touched)."
            )
        if not manifest.exists():
            raise SystemExit(
                f"{run_dir} is not a pfm-benchmark run (no benchmark.json); nothing was touched."
            )
        changes = budget_changes(manifest, settings, FINGERPRINT)
        if changes:
            raise SystemExit(
                f"--resume with a different budget ({changes}); finished runs would not be "
                "comparable. Use another --output-dir."
            )
    if not args.report_only:  # --report-only writes nothing but the report
        run_dir.mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps(settings, indent=1))
    methods = [METHODS[name] for name in settings["methods"]]  # every objective's is registered
    start = time.perf_counter()
    bench = Benchmark(settings, run_dir, report_only=args.report_only, results_copy=args.results_json)
    step(
        f"pfm-benchmark, budget {settings['budget']}: tasks {settings['tasks']}, methods "
        f"{[m.name for m in methods]}, seeds {settings['seeds']}, {settings['steps']} steps, in {run_dir}"
    )
    import datasets

    datasets.disable_progress_bars()
    for task in settings["tasks"]:
        for seed in settings["seeds"]:
            for method in methods:
                bench.run_method(task, method, seed)
    bench.results.update(
        settings=settings,
        machine=machine_info(settings["device"]),
        run_commits=dict(results_file.training_commits(bench.results)),
        run_software={k: dict(c) for k, c in results_file.software_counts(bench.results).items()},
        invocation=invocation(argv),
        date=f"{datetime.now():%Y-%m-%d %H:%M}",
        total_minutes=(time.perf_counter() - start) / 60,
        # Every CLI of the run, the re-used ones included (a resumed run's own time is less).
        cli_minutes=results_file.cli_minutes(bench.results),
        commands=results_file.commands(bench.results),
        failures=bench.failures,
        results_json=str(args.results_json) if args.results_json else None,
        # Where the runs are: the report's "Not run yet" paths, and its report-only command, name it.
        output_dir=str(args.output_dir) if args.output_dir else None,
        missing=bench.missing,
        note=args.note,
    )
    bench.save()
    success_png, k_png = write_report(bench.results, args.results, other_records)
    kept = (
        f"from the runs of {args.output_dir or args.results_json}, nothing else written"
        if args.report_only
        else f"runs and results.json in {run_dir}"
    )
    step(f"wrote {args.results}, {success_png} and {k_png} ({kept})")
    if bench.failures:
        raise SystemExit(f"{len(bench.failures)} run(s) failed: " + "; ".join(bench.failures))


if __name__ == "__main__":
    main()
