"""The files of a run directory (``--output-dir``) and what they say::

    <run_dir>/benchmark.json                the settings of its last invocation
    <run_dir>/results.json                  the record (:mod:`~pfm_benchmark.record`)
    <run_dir>/<task>/data                   the task's demos (pfm-record), record.log beside
    <run_dir>/<task>/<method>/seed<N>/      a sub-run: train/ (lerobot-train's output), eval/,
                                            eval_k<k>/, periodic_<step>/ (lerobot-eval's), their
                                            logs, or <method>.json (a rollout without a policy)

Beside each CLI's log ``<name>.log`` lie the command it ran, the commit and software that ran
it and its seconds (:func:`run_logged`), so that a re-used run reports how it was made.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from lerobot_pointflowmatch.cli import cli_env, run_streaming, step
from pfm_benchmark.commands import shown
from pfm_benchmark.provenance import code_commit, software_versions

RESULTS_FILE, MANIFEST = "results.json", "benchmark.json"
# In a sub-run's directory while a process runs it; in a task's while one records its demos.
RUNNING_LOCK, RECORDING_LOCK = ".running.lock", ".recording.lock"
# In a sub-run directory: the attempts of a training that was stopped and resumed.
RESUMES_FILE = "train.resumes.json"
LATENCY_FILE = "latency.json"
# What a sub-run directory holds of one training: its logs and its checkpoints' evaluations.
TRAINING_OUTPUTS = ("train", "eval", "periodic_")


@dataclass(frozen=True)
class SubRunPaths:
    """Where one sub-run (task, method, seed) keeps its files: its evaluations under
    ``run_dir``, its demos and training under ``trainings_dir`` (``run_dir`` itself, or the run
    of ``--trainings-from``, never written)."""

    run_dir: Path
    trainings_dir: Path
    task: str
    method: str
    seed: int

    @property
    def sub(self) -> Path:
        return self.run_dir / self.task / self.method / f"seed{self.seed}"

    @property
    def trained(self) -> Path:
        return self.trainings_dir / self.task / self.method / f"seed{self.seed}"

    @property
    def train_dir(self) -> Path:
        return self.trained / "train"

    @property
    def checkpoint(self) -> Path:
        return self.train_dir / "checkpoints" / "last" / "pretrained_model"

    @property
    def data_dir(self) -> Path:
        return demos_dir(self.trainings_dir, self.task)


def demos_dir(run_dir: Path, task: str) -> Path:
    return run_dir / task / "data"


def recording_finished(data_dir: Path) -> bool:
    """Whether a pfm-record dataset was finalized: LeRobot writes ``meta/info.json`` when it
    creates the dataset and the episodes' metadata (``meta/episodes/**.parquet``) only when it
    finalizes, so a recording cut short has the first and not the second."""
    meta = data_dir / "meta"
    return (meta / "info.json").exists() and any((meta / "episodes").rglob("*.parquet"))


# ----------------------------------------------------------------------------- trainings
def last_step_file(train_dir: Path) -> Path:
    """The file in which LeRobot notes the step of ``train_dir``'s checkpoint ``last``."""
    return train_dir / "checkpoints" / "last" / "training_state" / "training_step.json"


def trained_step(train_dir: Path) -> int | None:
    """The step of the loadable checkpoint ``checkpoints/last`` of ``train_dir`` (a
    ``lerobot-train --output_dir``), None without one."""
    last, state = train_dir / "checkpoints" / "last", last_step_file(train_dir)
    if not (last / "pretrained_model" / "train_config.json").exists() or not state.exists():
        return None
    return int(json.loads(state.read_text())["step"])


def trained_to(train_dir: Path, steps: int) -> bool:
    """Whether ``train_dir`` holds a training that reached ``steps``. A loadable ``last`` is not
    enough: LeRobot saves one every ``save_freq`` steps, so a training stopped half-way leaves
    ``last`` at an earlier step."""
    reached = trained_step(train_dir)
    return reached is not None and reached >= steps


def prune_checkpoints(train_dir: Path, keep: set[int]) -> list[Path]:
    """Remove the checkpoints of the finished training in ``train_dir`` that were saved only to
    resume it (steps not in ``keep``; ``last``'s is always kept); returns those removed."""
    checkpoints = train_dir / "checkpoints"
    last = (checkpoints / "last").resolve()
    removed = []
    for path in sorted(checkpoints.iterdir()) if checkpoints.is_dir() else []:
        if path.name.isdigit() and int(path.name) not in keep and path.resolve() != last:
            shutil.rmtree(path)
            removed.append(path)
    return removed


def set_aside_earlier_training(sub: Path) -> None:
    """Before ``sub``'s training is made (again): an earlier one's checkpoints, logs and
    evaluations go into one folder beside them, kept, and no evaluation of the earlier checkpoint
    is taken for the new one's."""
    earlier = sorted(p for p in sub.iterdir() if p.name.startswith(TRAINING_OUTPUTS)) if sub.exists() else []
    if not earlier:
        return
    target = sub / f"earlier-{datetime.now():%Y%m%d-%H%M%S}"
    target.mkdir()
    for path in earlier:
        path.rename(target / path.name)
    step(f"    moved the earlier training's logs and evaluations aside to {target}")


def move_aside(path: Path) -> None:
    """An unfinished sub-run: keep it, under another name, for inspection."""
    target = path.with_name(f"{path.name}.incomplete-{datetime.now():%Y%m%d-%H%M%S}")
    path.rename(target)
    step(f"    moved the unfinished {path} aside to {target.name}")


def resume_log(trained: Path, from_step: int) -> Path:
    """The log of the attempt resuming ``trained``'s training from ``from_step``."""
    return trained / f"train_resumed_{from_step:06d}.log"


def training_resumes(trained: Path) -> list[dict]:
    """The resumes of the training in ``trained`` (a sub-run directory), oldest first: each
    ``{"from_step", "seconds_before" (the stopped attempt's, to its last checkpoint), "commit"}``."""
    path = trained / RESUMES_FILE
    return json.loads(path.read_text()) if path.exists() else []


def note_resume(trained: Path, train_dir: Path, stopped_at: int) -> Path:
    """Note the stopped attempt in ``trained``'s :data:`RESUMES_FILE` (its step, its seconds up to
    its last checkpoint, this code's commit); the log of the attempt that resumes it."""
    resumes = training_resumes(trained)
    attempt_log = resume_log(trained, resumes[-1]["from_step"]) if resumes else trained / "train.log"
    started = attempt_log.with_name(f"{attempt_log.stem}.command.txt").stat().st_mtime
    saved = last_step_file(train_dir).stat().st_mtime
    resumes.append(
        {
            "from_step": stopped_at,
            "seconds_before": max(0.0, saved - started),  # 0: it saved no checkpoint of its own
            "commit": code_commit() or "unknown",
        }
    )
    (trained / RESUMES_FILE).write_text(json.dumps(resumes, indent=1) + "\n")
    return resume_log(trained, stopped_at)


def resumed_training(trained: Path, resumes: list[dict]) -> tuple[float, str, str]:
    """(seconds, command, commit) of a training finished by resuming: its attempts' seconds
    summed, its first command (the resumes only continue it), the commits of its attempts joined
    by '+' (one where all are the same)."""
    seconds = sum(r["seconds_before"] for r in resumes) + previous_seconds(
        resume_log(trained, resumes[-1]["from_step"])
    )
    commits = [previous_commit(trained / "train.log"), *(r["commit"] for r in resumes)]
    return seconds, previous_command(trained / "train.log") or "", "+".join(dict.fromkeys(commits))


# ----------------------------------------------------------------------------- a CLI's files
def run_logged(command: list[str], log: Path, threads: int, show) -> float:
    """Run a CLI (output to ``log``), note its command, commit and software beside; its seconds."""
    (log.parent / f"{log.stem}.command.txt").write_text(shown(command) + "\n")
    # Runs of one --output-dir may span code changes (--resume) and venvs: the report counts
    # them. Written first, so that a run stopped half-way (a training resumed later) names them too.
    (log.parent / f"{log.stem}.commit").write_text(f"{code_commit() or 'unknown'}\n")
    (log.parent / f"{log.stem}.software").write_text(software_versions() + "\n")
    start = time.perf_counter()
    run_streaming(command, log, cli_env(threads), show)
    seconds = time.perf_counter() - start
    (log.parent / f"{log.stem}.seconds").write_text(f"{seconds:.1f}\n")
    return seconds


def previous_command(log: Path) -> str | None:
    path = log.parent / f"{log.stem}.command.txt"
    return path.read_text().strip() if path.exists() else None


def previous_seconds(log: Path) -> float:
    path = log.parent / f"{log.stem}.seconds"
    return float(path.read_text()) if path.exists() else math.nan


def noted_beside(log: Path, kind: str) -> str | None:
    """What :func:`run_logged` wrote beside ``log`` (``kind``: ``commit``, ``software``); None for a
    CLI run before that was noted."""
    path = log.parent / f"{log.stem}.{kind}"
    return path.read_text().strip() if path.exists() else None


def previous_commit(log: Path) -> str:
    return noted_beside(log, "commit") or "unknown"


# ----------------------------------------------------------------------------- lerobot-eval's videos
def remove_black_videos(eval_dir: Path, rendered: int) -> list[Path]:
    """Remove lerobot-eval's videos of the episodes past the first ``rendered`` (the env rendered
    none of their frames) and their paths in ``eval_info.json``; the removed videos.

    lerobot-eval names them ``eval_episode_<n>.mp4``, n counting its rendered episodes in order."""
    black = [
        video
        for video in sorted(eval_dir.glob("videos/**/eval_episode_*.mp4"))
        if int(video.stem.rsplit("_", 1)[1]) >= rendered
    ]
    if not black:
        return []
    # Matched by their path under eval_dir: lerobot-eval writes them as its --output_dir was given.
    gone = tuple(str(video.relative_to(eval_dir)) for video in black)
    for video in black:
        video.unlink()

    def keep_existing(node):
        # "video_paths" sits in the overall and per-task entries, where each LeRobot line puts them.
        if isinstance(node, dict):
            return {
                key: [path for path in value if not str(path).endswith(gone)]
                if key == "video_paths" and isinstance(value, list)
                else keep_existing(value)
                for key, value in node.items()
            }
        if isinstance(node, list):
            return [keep_existing(value) for value in node]
        return node

    info_path = eval_dir / "eval_info.json"
    if info_path.exists():
        info_path.write_text(json.dumps(keep_existing(json.loads(info_path.read_text())), indent=2))
    return black
