"""The runs of one invocation: the grid of sub-runs (task x seed x method,
:func:`~pfm_benchmark.subrun.run_sub_run` each) into one run directory, and what of it the
record does not hold yet (:func:`missing_results`, for ``--report-only``)."""

from __future__ import annotations

from pathlib import Path

from pfm_benchmark.budgets import METHODS
from pfm_benchmark.record import RunRecord
from pfm_benchmark.settings import Settings
from pfm_benchmark.subrun import Outcome, run_sub_run


def sub_runs(settings: Settings) -> list[tuple[str, int, str]]:
    """The invocation's (task, seed, method) sub-runs, in the order they run: per task (its demos
    once), per training seed, per method."""
    return [
        (task, seed, method)
        for task in settings.tasks
        for seed in settings.seeds
        for method in settings.methods
    ]


def run_grid(settings: Settings, run_dir: Path, record: RunRecord) -> Outcome:
    """Every sub-run of the invocation, one after the other in this process."""
    outcome = Outcome()
    for task, seed, method in sub_runs(settings):
        outcome.extend(run_sub_run(settings, run_dir, task, seed, method, record))
    return outcome


def missing_results(settings: Settings, record: dict) -> list[str]:
    """The evaluations of the invocation's sub-runs that the record lacks, as the run directory
    would hold them (``<task>/<method>/seed<N>/eval_k2``, ``.../random_actions.json``)."""
    missing = []
    for task, seed, name in sub_runs(settings):
        method = METHODS[name]
        entry = record["runs"].get(task, {}).get(name, {}).get(str(seed), {})
        sub = f"{task}/{name}/seed{seed}"
        for slot in settings.expected_results(method):
            value = entry
            for key in slot:
                value = value.get(key) if isinstance(value, dict) else None
            if value:
                continue
            if method.rollout:
                missing.append(f"{sub}/{name}.json")
            elif slot == ("main",):
                missing.append(f"{sub}/eval")
            elif slot[0] == "k":
                missing.append(f"{sub}/eval_k{slot[1]}")
            else:
                missing.append(f"{sub}/periodic_{int(slot[1]):06d}")
    return missing
