"""The record of a benchmark's runs (``results.json``): what every finished sub-run measured and
the command that made it, the numbers the report is written from.

Layout (``"format": 2``)::

    {"format": 2,
     "settings": {...},                                  # the last invocation's (Settings.to_json)
     "invocation", "date", "total_minutes", "machine", "note", "missing", "failures",
     "runs": {task: {method: {seed: entry}}},
     "demos": {task: {"command", "seconds", "commit"}},  # pfm-record of the task's demos
     "replaced": [{"task", "method", "seed", "entry", "why"}, ...]}   # results trained again

    entry = {"train_seconds", "train_command", "train_commit", "train_software",
             "train_resumed_at": [step, ...],                   # only a training stopped and resumed
             "main": result, "k": {k: result}, "periodic": {step: result}}
    result = {"success", "n_episodes", "eval_seconds", "command", "software", "latency_ms", ...}

Every path in it is relative to the run directory its sub-run ran in (the folder of
``results.json``: ``<task>/data``, ``<task>/<method>/seed<N>/train``, ...), so a record names no
machine's folders and runs moved elsewhere still match it. ``invocation`` is the last
invocation's command line as a report shows it (a path under the working directory relative to
it; in a record converted from format 1, relative to the run directory). It is written in one order whatever
order the runs finished in: tasks as the suite lists them, methods as
:data:`~pfm_benchmark.budgets.METHODS` does, seeds, k and steps by number.

A record written before (format 1: absolute paths, the commands listed again at the top) is
converted when it is read (:func:`upgrade`), so old records load and a run written by older code
can be continued; it is written back in format 2.

It is saved after every result. Several pfm-benchmark processes may run into one
``--output-dir`` (one per seed, or a methods study beside the main run): each save re-reads the
file under a lock and writes back only the sub-runs this process touched, so none overwrites
another's (and none runs a sub-run another is running: :func:`~pfm_benchmark.locks.claimed`).
"""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from pathlib import Path

from lerobot_pointflowmatch.envs.suites import get_suite
from pfm_benchmark.budgets import METHODS
from pfm_benchmark.locks import claimed
from pfm_benchmark.rundir import RESULTS_FILE

FORMAT = 2
# The top level in this order, then any other key by name.
TOP_LEVEL = (
    "format",
    "settings",
    "invocation",
    "date",
    "total_minutes",
    "machine",
    "note",
    "missing",
    "failures",
    "skipped",
    "runs",
    "demos",
    "replaced",
)
ENTRY = (
    "train_seconds",
    "train_command",
    "train_commit",
    "train_software",
    "train_resumed_at",
    "main",
    "k",
    "periodic",
)
# What format 1 kept at the top that the runs themselves say (or that named one machine's folders).
DERIVED = ("commands", "run_commits", "run_software", "cli_minutes", "results_json", "output_dir")


def load(path: Path) -> dict:
    """The record at ``path`` in format 2 ({"runs": {}} when there is none yet).

    Raises:
        SystemExit: the file is not a pfm-benchmark record.
    """
    if not path.exists():
        return {"format": FORMAT, "runs": {}}
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise SystemExit(f"{path} is not a pfm-benchmark record of runs (not JSON: {error}).") from None
    if not isinstance(record, dict) or not isinstance(record.get("runs"), dict):
        raise SystemExit(f"{path} is not a pfm-benchmark record of runs (no 'runs' mapping).")
    return canonical(upgrade(record))


def write(path: Path, record: dict) -> None:
    """``record`` to ``path`` as it is (format 2, its order), atomically: a reader never sees half
    a file."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(json.dumps(_without_nan(canonical(record)), indent=1, allow_nan=False) + "\n")
    temporary.replace(path)


# ----------------------------------------------------------------------------- format 1 -> 2
ABSOLUTE_PATH = re.compile(r"(?<![\w.~-])/[^\s'\"]+")


def upgrade(record: dict) -> dict:
    """A record of format 1 in format 2: each absolute path relative to the run directory of its
    sub-run, and the top level without what the runs themselves say (:data:`DERIVED`).

    A format-1 record does not say where its run directory was, and one record can hold sub-runs
    of several (a copy continued elsewhere): a path of a task's demos or sub-run keeps what
    follows the task's folder (``/any/where/<task>/pfm_cfm/seed0/train`` -> ``<task>/pfm_cfm/seed0/train``),
    and the top level's paths (the invocation's ``--results``, ``missing``) are made relative to
    the record's ``output_dir``, else to the folder most of its sub-runs ran in."""
    if record.get("format", 1) >= FORMAT:
        return record
    tasks = sorted({*record["runs"], *record.get("demos", {})}, key=len, reverse=True)
    run_dir = record.get("output_dir") if os.path.isabs(record.get("output_dir") or "") else None
    run_dir = run_dir or _most_common_run_dir(record, tasks)
    out = {k: v for k, v in record.items() if k not in DERIVED}
    out["runs"] = {
        task: {
            method: {seed: _paths(entry, [task], run_dir) for seed, entry in seeds.items()}
            for method, seeds in methods.items()
        }
        for task, methods in record["runs"].items()
    }
    out["demos"] = {task: _paths(demos, [task], run_dir) for task, demos in record.get("demos", {}).items()}
    if "replaced" in record:
        out["replaced"] = [_paths(old, [old.get("task", "")], run_dir) for old in record["replaced"]]
    for key in ("invocation", "missing", "failures", "skipped", "note"):
        if key in record:
            out[key] = _paths(record[key], tasks, run_dir, sentences=key != "invocation")
    out["format"] = FORMAT
    return out


def _most_common_run_dir(record: dict, tasks: list[str]) -> str | None:
    """The folder above the task folders that most of a format-1 record's paths name."""
    found = Counter()

    def visit(value) -> None:
        if isinstance(value, dict):
            for item in value.values():
                visit(item)
        elif isinstance(value, list):
            for item in value:
                visit(item)
        elif isinstance(value, str):
            for path in ABSOLUTE_PATH.findall(value):
                for task in tasks:
                    if f"/{task}/" in path:
                        found[path[: path.index(f"/{task}/")]] += 1
                        break

    visit(record["runs"])
    visit(record.get("demos", {}))
    return found.most_common(1)[0][0] if found else None


def _paths(value, tasks: list[str], run_dir: str | None, sentences: bool = False):
    """``value`` (a string, or lists and dicts of them) with each absolute path relative: after
    the folder of one of ``tasks`` when it runs through one, else relative to ``run_dir``."""
    if isinstance(value, dict):
        return {k: _paths(v, tasks, run_dir, sentences) for k, v in value.items()}
    if isinstance(value, list):
        return [_paths(v, tasks, run_dir, sentences) for v in value]
    if not isinstance(value, str):
        return value

    def relative(match: re.Match) -> str:
        path = match.group(0)
        end = ""
        if sentences and path[-1] in ".,;:)":  # a sentence's punctuation is no part of a path
            path, end = path[:-1], path[-1]
        for task in tasks:
            if task and f"/{task}/" in path:
                return path[path.index(f"/{task}/") + 1 :] + end
            if task and path.endswith(f"/{task}"):
                return task + end
        if run_dir:
            return os.path.relpath(path, run_dir) + end
        return Path(path).name + end

    return ABSOLUTE_PATH.sub(relative, value)


# ----------------------------------------------------------------------------- order
def canonical(record: dict) -> dict:
    """``record`` in the one order it is written in (see the module docstring)."""
    suite = (record.get("settings") or {}).get("suite", "panda")
    try:
        listed = list(get_suite(suite).benchmark_tasks)
    except (KeyError, ValueError):
        listed = []

    def task_key(task: str):
        return (listed.index(task) if task in listed else len(listed), task)

    methods_listed = list(METHODS)

    def method_key(method: str):
        return (methods_listed.index(method) if method in methods_listed else len(methods_listed), method)

    out = {"format": record.get("format", FORMAT)}
    runs = record.get("runs", {})
    ordered_runs = {
        task: {
            method: {
                seed: _entry(runs[task][method][seed]) for seed in sorted(runs[task][method], key=_number)
            }
            for method in sorted(runs[task], key=method_key)
        }
        for task in sorted(runs, key=task_key)
    }
    demos = record.get("demos", {})
    for key in [*TOP_LEVEL, *sorted(k for k in record if k not in TOP_LEVEL)]:
        if key == "runs":
            out["runs"] = ordered_runs
        elif key == "demos":
            out["demos"] = {task: demos[task] for task in sorted(demos, key=task_key)}
        elif key in record and key != "format":
            out[key] = record[key]
    return out


def _entry(entry: dict) -> dict:
    out = {}
    for key in [*ENTRY, *sorted(k for k in entry if k not in ENTRY)]:
        if key not in entry:
            continue
        value = entry[key]
        if key in ("k", "periodic") and isinstance(value, dict):
            value = {at: value[at] for at in sorted(value, key=_number)}
        out[key] = value
    return out


def _number(key: str):
    return (0, int(key), "") if str(key).lstrip("-").isdigit() else (1, 0, str(key))


# ----------------------------------------------------------------------------- processes side by side
def merge(base: dict, other: dict) -> dict:
    """``base`` with the sub-runs, demos and top-level fields of ``other`` that ``base`` lacks
    (``base`` wins), and the replaced runs of both."""
    out = {k: v for k, v in other.items() if k not in ("runs", "demos", "replaced")} | base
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


def save(path: Path, record: dict, touched: set[tuple[str, str, str]], touched_demos: set[str]) -> dict:
    """Write ``record`` to ``path``: the sub-runs (task, method, seed) and demos in ``touched`` from
    ``record``, every other one as the file holds it now (another process may have written it),
    else as ``record`` holds it; the top-level fields are ``record``'s. Returns what was written."""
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
        out["format"] = FORMAT
        out = canonical(out)
        write(path, out)
    return out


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


class RunRecord:
    """The record of one run directory as one process reads and writes it: ``results.json`` in
    the run directory and, given ``copy`` (``--results-json``), a second file merged in at the
    start, so a run directory that lost its files (or a new one) re-uses every sub-run recorded
    there complete. Each change is saved at once to both, with the sub-runs this process touched
    (:func:`save`); ``writable`` False (``--report-only``) writes nothing."""

    def __init__(self, run_dir: Path, copy: Path | None = None, writable: bool = True):
        self.paths = [run_dir / RESULTS_FILE, *([copy] if copy is not None else [])]
        self.data = load(self.paths[0])
        if copy is not None:
            self.data = merge(self.data, load(copy))
        self.data.setdefault("demos", {})
        self.writable = writable
        self.touched: set[tuple[str, str, str]] = set()
        self.touched_demos: set[str] = set()

    def refresh(self) -> None:
        """Read what the run directory's record holds now (other processes' results)."""
        if self.paths[0].exists():
            self.data = merge(load(self.paths[0]), self.data)

    def entry(self, task: str, method: str, seed: int) -> dict:
        """A copy of the sub-run's recorded entry ({} when it has none)."""
        entry = self.data["runs"].get(task, {}).get(method, {}).get(str(seed), {})
        return json.loads(json.dumps(entry))

    def put(self, task: str, method: str, seed: int, entry: dict) -> None:
        """The sub-run's entry is now ``entry``: saved."""
        self.data["runs"].setdefault(task, {}).setdefault(method, {})[str(seed)] = entry
        self.touched.add((task, method, str(seed)))
        self.save()

    def put_demos(self, task: str, demos: dict) -> None:
        self.data["demos"][task] = demos
        self.touched_demos.add(task)
        self.save()

    def set_aside(self, task: str, method: str, seed: int, why: str | None) -> None:
        """The sub-run's results move under ``replaced`` (its checkpoint is gone or was cut short, so
        it is trained again), saved at once: a run stopped during the new training must not
        replace them again."""
        old = {"task": task, "method": method, "seed": str(seed), "entry": self.entry(task, method, seed)}
        if why:
            old["why"] = why
        self.data.setdefault("replaced", []).append(old)
        self.put(task, method, seed, {})

    def update(self, **fields) -> None:
        """Set top-level fields (the invocation's: settings, machine, ...), saved."""
        self.data.update(fields)
        self.save()

    def save(self) -> None:
        if not self.writable:
            return
        for path in self.paths:
            written = save(path, self.data, self.touched, self.touched_demos)
        self.data = written  # what the files hold now: other processes' results included


# ----------------------------------------------------------------------------- reading it
def evaluations(entry: dict) -> list[dict]:
    """A sub-run's results: the final one, the k sweep's, the periodic ones."""
    out = [entry["main"]] if "main" in entry else []
    out += [r for _, r in sorted(entry.get("k", {}).items(), key=lambda x: int(x[0]))]
    out += [r for _, r in sorted(entry.get("periodic", {}).items(), key=lambda x: int(x[0]))]
    return out


def entries(record: dict):
    """Every (task, method, seed, entry) of the record."""
    for task, methods in record["runs"].items():
        for method, seeds in methods.items():
            for seed, entry in seeds.items():
                yield task, method, seed, entry


def commands(record: dict) -> list[str]:
    """Every command behind the record's results, per task: its demos, then per seed and method
    the training, the final evaluation, the k sweep and the periodic evaluations."""
    out = []
    for task, methods in record["runs"].items():
        if record.get("demos", {}).get(task, {}).get("command"):
            out.append(record["demos"][task]["command"])
        for seed in sorted({seed for seeds in methods.values() for seed in seeds}, key=int):
            for seeds in methods.values():
                entry = seeds.get(seed, {})
                if entry.get("train_command"):
                    out.append(entry["train_command"])
                out += [r["command"] for r in evaluations(entry) if r.get("command")]
    return out


def training_commits(record: dict) -> Counter:
    """How many of the record's trainings each commit made (``unknown``: made before commits
    were recorded)."""
    return Counter(
        entry.get("train_commit") or "unknown" for *_, entry in entries(record) if "train_seconds" in entry
    )


def software_counts(record: dict) -> dict[str, Counter]:
    """How many of the record's trainings and evaluations (rollouts included) ran with each
    software stack (``provenance.software_versions``; ``unrecorded``: run before it was noted)."""
    counts = {"trainings": Counter(), "evaluations": Counter()}
    for *_, entry in entries(record):
        if "train_seconds" in entry:
            counts["trainings"][entry.get("train_software") or "unrecorded"] += 1
        for result in evaluations(entry):
            counts["evaluations"][result.get("software") or "unrecorded"] += 1
    return counts


def cli_minutes(record: dict) -> float:
    """The minutes its CLIs took (demos, trainings, lerobot-eval runs; re-used ones included)."""
    seconds = [d.get("seconds") for d in record.get("demos", {}).values()]
    for *_, entry in entries(record):
        seconds.append(entry.get("train_seconds"))
        seconds += [r.get("eval_seconds") for r in evaluations(entry) if r.get("command")]
    return sum(s for s in seconds if isinstance(s, (int, float)) and s == s) / 60
