"""The record of a benchmark's runs (``results.json``): what every finished sub-run measured and
the command that made it, the numbers the report is written from.

Layout::

    {"runs": {task: {method: {seed: entry}}},           # entry: see below
     "demos": {task: {"command", "seconds", "commit"}},  # pfm-record of the task's demos
     "replaced": [...],                                  # results of checkpoints trained again
     "settings", "machine", "invocation", ...}           # the last invocation's (the report's head)

    entry = {"train_seconds", "train_command", "train_commit", "train_software",
             "train_resumed_at": [step, ...],                   # only a training stopped and resumed
             "main": result, "k": {k: result}, "periodic": {step: result}}
    result = {"success", "n_episodes", "eval_seconds", "command", "software", "latency_ms", ...}

It is saved after every result. Several pfm-benchmark processes may run into one
``--output-dir`` (one per seed, or a methods study beside the main run): each save re-reads the
file under a lock and writes back only the sub-runs this process touched, so none overwrites
another's (and none runs a sub-run another is running: :func:`~.locks.claimed`).
``--results-json PATH`` keeps a second copy (e.g. beside the report, under version control);
``--resume`` re-uses every sub-run the record holds complete even where the run directory's files
(checkpoints, ``eval_info.json``) are gone.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

from lerobot_pointflowmatch.benchmarking.locks import claimed

RESULTS_FILE = "results.json"


def load(path: Path) -> dict:
    """The record at ``path`` ({"runs": {}} when there is none yet).

    Raises:
        SystemExit: the file is not a pfm-benchmark record.
    """
    if not path.exists():
        return {"runs": {}}
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise SystemExit(f"{path} is not a pfm-benchmark record of runs (not JSON: {error}).") from None
    if not isinstance(record, dict) or not isinstance(record.get("runs"), dict):
        raise SystemExit(f"{path} is not a pfm-benchmark record of runs (no 'runs' mapping).")
    return record


def merge(base: dict, other: dict) -> dict:
    """``base`` with the sub-runs and demos of ``other`` that ``base`` lacks (``base`` wins), and
    the replaced runs of both."""
    out = dict(base)
    runs = {t: {m: dict(seeds) for m, seeds in methods.items()} for t, methods in base["runs"].items()}
    for task, methods in other.get("runs", {}).items():
        for method, seeds in methods.items():
            for seed, entry in seeds.items():
                runs.setdefault(task, {}).setdefault(method, {}).setdefault(seed, entry)
    out["runs"] = runs
    out["demos"] = other.get("demos", {}) | base.get("demos", {})
    if base.get("replaced") or other.get("replaced"):
        out["replaced"] = _union(base.get("replaced", []), other.get("replaced", []))
    return out


def save(path: Path, record: dict, touched: set[tuple[str, str, str]], touched_demos: set[str]) -> None:
    """Write ``record`` to ``path``: the sub-runs (task, method, seed) and demos in ``touched`` from
    ``record``, every other one as the file holds it now (another process may have written it),
    else as ``record`` holds it; the top-level fields are ``record``'s. Atomic: a reader never
    sees half a file."""
    with claimed(path.with_name(f".{path.name}.lock"), wait=True):
        on_disk = load(path)
        mine = {"runs": {}, "demos": {task: record["demos"][task] for task in touched_demos}}
        for task, method, seed in touched:
            mine["runs"].setdefault(task, {}).setdefault(method, {})[seed] = record["runs"][task][method][
                seed
            ]
        out = merge(merge(mine, on_disk), record)
        out |= {k: v for k, v in record.items() if k not in ("runs", "demos", "replaced")}
        out["replaced"] = _union(on_disk.get("replaced", []), record.get("replaced", []))
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        temporary.write_text(json.dumps(_without_nan(out), indent=1, allow_nan=False))
        temporary.replace(path)


def _without_nan(value):
    """``value`` with every NaN as None: the file stays standard JSON (jq, JavaScript read it)."""
    if isinstance(value, float) and value != value:
        return None
    if isinstance(value, dict):
        return {k: _without_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_without_nan(v) for v in value]
    return value


def _union(a: list, b: list) -> list:
    return a + [item for item in b if item not in a]


def commands(record: dict) -> list[str]:
    """Every command behind the record's results, per task: its demos, then per seed and method
    the training, the final evaluation, the k sweep and the periodic evaluations."""
    out = []
    listed = record.get("settings", {}).get("tasks", [])
    order = {task: i for i, task in enumerate(listed)}
    for task, methods in sorted(record["runs"].items(), key=lambda item: order.get(item[0], len(order))):
        if record.get("demos", {}).get(task, {}).get("command"):
            out.append(record["demos"][task]["command"])
        by_seed = sorted({seed for seeds in methods.values() for seed in seeds}, key=int)
        for seed in by_seed:
            for seeds in methods.values():
                entry = seeds.get(seed, {})
                if entry.get("train_command"):
                    out.append(entry["train_command"])
                out += [r["command"] for r in evaluations(entry) if r.get("command")]
    return out


def evaluations(entry: dict) -> list[dict]:
    """A sub-run's results: the final one, the k sweep's, the periodic ones."""
    out = [entry["main"]] if "main" in entry else []
    out += [r for _, r in sorted(entry.get("k", {}).items(), key=lambda x: int(x[0]))]
    out += [r for _, r in sorted(entry.get("periodic", {}).items(), key=lambda x: int(x[0]))]
    return out


def training_commits(record: dict) -> Counter:
    """How many of the record's trainings each commit made (``unknown``: made before commits
    were recorded)."""
    return Counter(
        entry.get("train_commit") or "unknown"
        for methods in record["runs"].values()
        for seeds in methods.values()
        for entry in seeds.values()
        if "train_seconds" in entry
    )


def software_counts(record: dict) -> dict[str, Counter]:
    """How many of the record's trainings and evaluations (rollouts included) ran with each
    software stack (``runner.software_versions``; ``unrecorded``: run before it was noted)."""
    counts = {"trainings": Counter(), "evaluations": Counter()}
    for methods in record["runs"].values():
        for seeds in methods.values():
            for entry in seeds.values():
                if "train_seconds" in entry:
                    counts["trainings"][entry.get("train_software") or "unrecorded"] += 1
                for result in evaluations(entry):
                    counts["evaluations"][result.get("software") or "unrecorded"] += 1
    return counts


def cli_minutes(record: dict) -> float:
    """The minutes its CLIs took (demos, trainings, lerobot-eval runs; re-used ones included)."""
    seconds = [d.get("seconds") for d in record.get("demos", {}).values()]
    for methods in record["runs"].values():
        for seeds in methods.values():
            for entry in seeds.values():
                seconds.append(entry.get("train_seconds"))
                seconds += [r.get("eval_seconds") for r in evaluations(entry) if r.get("command")]
    return sum(s for s in seconds if isinstance(s, (int, float)) and s == s) / 60
