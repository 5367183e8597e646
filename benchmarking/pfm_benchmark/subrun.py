"""One sub-run: a method trained on one task with one training seed and evaluated (or rolled out
without a policy), its results landing in the run's record as they come.

:func:`run_sub_run` is a function of (settings, run directory, task, seed, method) alone: any
process can run any sub-run of a run directory (one per seed side by side, or a job launcher's
workers), each re-using what the record and the run directory hold, recording the task's demos
first when no process has (one at a time: :data:`~pfm_benchmark.rundir.RECORDING_LOCK`), and
leaving a sub-run another process is running to it (:data:`~pfm_benchmark.rundir.RUNNING_LOCK`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_pointflowmatch.cli import eval_progress, step, train_progress
from pfm_benchmark import rundir
from pfm_benchmark.budgets import METHODS, Method
from pfm_benchmark.commands import (
    LEROBOT_EVAL_VIDEOS,
    PERIODIC_EVAL_VIDEOS,
    budget_recording,
    eval_command,
    record_command,
    relative_paths,
    rendered_episodes,
    resume_command,
    shown,
    train_command,
)
from pfm_benchmark.locks import claimed
from pfm_benchmark.measure import measure_latency, rollout_success
from pfm_benchmark.provenance import software_versions
from pfm_benchmark.record import RunRecord
from pfm_benchmark.rundir import SubRunPaths
from pfm_benchmark.settings import Settings


@dataclass
class Outcome:
    """What a sub-run tells its invocation besides its record entry (the report lists both):
    what it could not run (``--trainings-from`` without those demos or that training) and what
    failed, paths relative to the run directory."""

    missing: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    def extend(self, other: Outcome) -> None:
        self.missing += other.missing
        self.failures += other.failures


def run_sub_run(
    settings: Settings,
    run_dir: Path,
    task: str,
    seed: int,
    method: Method | str,
    record: RunRecord | None = None,
) -> Outcome:
    """Train ``method`` on ``task`` with training seed ``seed`` and evaluate it (or roll it out),
    re-using what the record and ``run_dir`` hold; each result is saved to the record
    (``record``, else ``run_dir``'s ``results.json``) as it comes."""
    method = METHODS[method] if isinstance(method, str) else method
    return SubRun(settings, run_dir, task, seed, method, record or RunRecord(run_dir)).run()


class SubRun:
    def __init__(
        self, settings: Settings, run_dir: Path, task: str, seed: int, method: Method, record: RunRecord
    ):
        self.settings, self.run_dir, self.record = settings, run_dir, record
        self.task, self.seed, self.method = task, seed, method
        self.paths = SubRunPaths(run_dir, settings.trainings_dir or run_dir, task, method.name, seed)
        self.where = f"{task} / {method.name} / seed {seed}"
        self.outcome = Outcome()
        self.entry = record.entry(task, method.name, seed)

    def run(self) -> Outcome:
        if self.recorded():
            step(f"{self.where}: every result recorded ({rundir.RESULTS_FILE}); re-used")
            return self.outcome
        with claimed(self.paths.sub / rundir.RUNNING_LOCK) as mine:
            if not mine:  # its entry untouched here: this process's saves leave the other's results be
                step(f"{self.where}: another pfm-benchmark process is running it now; skipped here")
                return self.outcome
            self.record.refresh()  # another process may have run it meanwhile
            self.entry = self.record.entry(self.task, self.method.name, self.seed)
            if self.recorded():
                step(f"{self.where}: every result recorded ({rundir.RESULTS_FILE}); re-used")
                return self.outcome
            demos = Demos(self.settings, self.run_dir, self.task, self.record, self.outcome).ready()
            if demos is None:
                return self.outcome
            data_dir, recording = demos
            if self.method.rollout:
                self.roll_out(data_dir, recording)
            elif self.train(data_dir):
                self.evaluate_all(recording)
        return self.outcome

    def recorded(self) -> bool:
        """Whether the record holds every result of this sub-run (then it is not run again,
        whatever files the run directory still has)."""
        for slot in self.settings.expected_results(self.method):
            where = self.entry
            for key in slot:
                where = where.get(key) if isinstance(where, dict) else None
            if not where:
                return False
        return True

    def save(self) -> None:
        self.record.put(self.task, self.method.name, self.seed, self.entry)

    def relative(self, text: str) -> str:
        return relative_paths(text, self.run_dir)

    # ------------------------------------------------------------------------- training
    def train(self, data_dir: Path) -> bool:
        """Train, resume a stopped training, or re-use a finished one; False: none to evaluate."""
        settings, paths, steps = self.settings, self.paths, self.settings.steps
        elsewhere = settings.trainings_dir is not None  # never train or move anything there
        command = train_command(settings, self.method, self.task, self.seed, data_dir, paths.train_dir)
        log = paths.trained / "train.log"
        stopped_at = rundir.trained_step(paths.train_dir)
        finished = rundir.trained_to(paths.train_dir, steps)
        # A training of this very command stopped half-way continues from its last checkpoint.
        resumable = not finished and stopped_at is not None and rundir.previous_command(log) == shown(command)
        if not finished and not elsewhere:
            if self.entry:  # results of a checkpoint that is gone or cut short: kept, not mixed in
                stopped = stopped_at is not None
                why = (
                    f"they came from a training stopped at step {stopped_at} of {steps}" if stopped else None
                )
                self.record.set_aside(self.task, self.method.name, self.seed, why)
                self.entry = {}
                step(f"{self.where}: the results of a checkpoint gone or cut short are kept under 'replaced'")
            if not resumable:
                rundir.set_aside_earlier_training(paths.trained)
        if finished:
            doing = "re-using the checkpoint"
        elif elsewhere:
            self.outcome.missing.append(
                f"{self.relative(str(paths.train_dir))} (not trained in --trainings-from)"
            )
            step(f"{self.where}: not trained in --trainings-from {settings.trainings_from}; skipped")
            return False
        elif resumable:
            doing = f"resuming the training stopped at step {stopped_at}"
            log = rundir.note_resume(paths.trained, paths.train_dir, stopped_at)
            command = resume_command(paths.train_dir, data_dir)
        else:
            doing = "training"
        step(f"{self.where}: {doing} ({steps} steps, batch {settings.batch_size}; log {log})")
        made = self.cli(command, log, train_progress, lambda: rundir.trained_to(paths.train_dir, steps))
        if made is None:
            return False
        resumes = rundir.training_resumes(paths.trained)
        if resumes:  # the whole training's: its first command, its attempts' commits and seconds
            seconds, first, commit = rundir.resumed_training(paths.trained, resumes)
            made = seconds, self.relative(first), commit
            self.entry["train_resumed_at"] = [r["from_step"] for r in resumes]
        self.entry["train_seconds"], self.entry["train_command"], self.entry["train_commit"] = made
        if software := rundir.noted_beside(log, "software"):  # the attempt that finished it
            self.entry["train_software"] = software
        if not finished:  # trained here, now (else cli returned None): never a re-used training's
            keep = {*settings.periodic_steps(self.method), steps}
            for path in rundir.prune_checkpoints(paths.train_dir, keep):
                step(f"    removed {path} (saved only to resume the training)")
        self.save()
        return True

    # ------------------------------------------------------------------------- evaluations
    def evaluate_all(self, recording: dict) -> None:
        """The final checkpoint at its own k and at each k of the sweep; then DP3's statistic:
        the checkpoints kept along the training, each on its own few episodes."""
        for k in [None, *(self.settings.ks if self.method.k_sweep else ())]:
            result = self.evaluate(recording, self.paths.checkpoint, k)
            if result is not None:
                if k is None:
                    self.entry["main"] = result
                else:
                    self.entry.setdefault("k", {})[str(k)] = result
                self.save()
        for at in self.settings.periodic_steps(self.method):
            saved = self.paths.train_dir / "checkpoints" / f"{at:06d}" / "pretrained_model"
            result = self.evaluate(
                recording, saved, None, name=f"periodic_{at:06d}", episodes=self.settings.periodic_episodes
            )
            if result is not None:
                self.entry.setdefault("periodic", {})[str(at)] = result
                self.save()

    def evaluate(
        self,
        recording: dict,
        checkpoint: Path,
        k: int | None,
        name: str | None = None,
        episodes: int | None = None,
    ) -> dict | None:
        """lerobot-eval of ``checkpoint`` at ``k`` (None: its own) into ``sub / name``, re-used when
        done; with the budget's episodes the policy call is timed too. None: failed."""
        settings, sub = self.settings, self.paths.sub
        name = name or ("eval" if k is None else f"eval_k{k}")
        eval_dir = sub / name
        info_path = eval_dir / "eval_info.json"
        if eval_dir.exists() and not info_path.exists():
            rundir.move_aside(eval_dir)
        periodic = name.startswith("periodic")
        label = ("default k" if k is None else f"k = {k}") + (f", {name}" if periodic else "")
        doing = "re-using" if info_path.exists() else "evaluating"
        log = sub / f"{name}.log"
        step(f"{self.where}: {doing} ({label}, {episodes or settings.eval_episodes} episodes; log {log})")
        videos = PERIODIC_EVAL_VIDEOS if periodic else LEROBOT_EVAL_VIDEOS
        command = eval_command(settings, self.method, recording, checkpoint, eval_dir, k, episodes, videos)
        made = self.cli(command, log, eval_progress, info_path.exists)
        if made is None:
            return None
        rundir.remove_black_videos(eval_dir, rendered_episodes(settings, episodes, videos))
        seconds, command_text, _ = made
        overall = json.loads(info_path.read_text())["overall"]
        result = {
            "success": overall["pc_success"],
            "n_episodes": overall["n_episodes"],
            "avg_sum_reward": overall.get("avg_sum_reward"),
            "eval_seconds": seconds,
            "command": command_text,
        }
        if software := rundir.noted_beside(log, "software"):
            result["software"] = software
        if episodes is None:
            latency_path = eval_dir / rundir.LATENCY_FILE
            if not latency_path.exists():
                latency = measure_latency(checkpoint, settings, recording, self.method.images, k)
                latency_path.write_text(json.dumps(latency, indent=1))
            result |= json.loads(latency_path.read_text())
        step(
            f"    {self.where} ({label}): success {result['success']:.0f}% of {result['n_episodes']}"
            + (f", {result['latency_ms']:.1f} ms per policy call" if "latency_ms" in result else "")
        )
        return result

    def roll_out(self, data_dir: Path, recording: dict) -> None:
        """The chance level or the expert on the evaluation episodes (no training, no lerobot-eval)."""
        self.paths.sub.mkdir(parents=True, exist_ok=True)
        path = self.paths.sub / f"{self.method.name}.json"
        if not path.exists():
            step(f"{self.where}: {self.settings.eval_episodes} episodes, {self.method.label}")
            result = rollout_success(self.settings, recording, data_dir, self.seed, self.method.rollout)
            result["software"] = software_versions()
            path.write_text(json.dumps(result, indent=1))
        main = self.entry["main"] = json.loads(path.read_text())
        step(f"    {self.where}: success {main['success']:.0f}% of {main['n_episodes']}")
        self.save()

    def cli(
        self, command: list[str], log: Path, show, done: Callable[[], bool]
    ) -> tuple[float, str, str] | None:
        return run_cli(command, log, show, done, self.settings, self.run_dir, self.outcome)


def run_cli(
    command: list[str],
    log: Path,
    show,
    done: Callable[[], bool],
    settings: Settings,
    run_dir: Path,
    outcome: Outcome,
) -> tuple[float, str, str] | None:
    """Run a CLI unless ``done()`` (then re-use what is there): its (seconds, command with paths
    relative to ``run_dir``, commit); None when it failed (noted in ``outcome``)."""
    if done():
        previous = rundir.previous_command(log) or shown(command)
        return rundir.previous_seconds(log), relative_paths(previous, run_dir), rundir.previous_commit(log)
    log.parent.mkdir(parents=True, exist_ok=True)
    try:
        seconds = rundir.run_logged(command, log, settings.threads, show)
    except SystemExit as error:
        outcome.failures.append(relative_paths(str(error), run_dir, command=False))
        step(f"    FAILED: {error}")
        return None
    return seconds, shown(command, run_dir), rundir.previous_commit(log)


# ----------------------------------------------------------------------------- a task's demos
class Demos:
    """A task's demos, which every sub-run of the task trains on: recorded into the run directory
    by the first process that needs them (the others wait), or ``--trainings-from``'s (read only)."""

    def __init__(self, settings: Settings, run_dir: Path, task: str, record: RunRecord, outcome: Outcome):
        self.settings, self.run_dir, self.task, self.record, self.outcome = (
            settings,
            run_dir,
            task,
            record,
            outcome,
        )
        self.data_dir = rundir.demos_dir(settings.trainings_dir or run_dir, task)

    def recorded(self) -> bool:
        """Whether the demos are finished in this run directory and noted in its record: then
        :meth:`ready` only says so (a grid needs no job for it)."""
        return (
            self.settings.trainings_dir is None
            and rundir.recording_finished(self.data_dir)
            and self.task in self.record.data["demos"]
        )

    def ready(self) -> tuple[Path, dict] | None:
        """(the demos' folder, how their clouds were made); None: not there, or pfm-record failed."""
        if self.settings.trainings_dir is not None:  # never record there
            if not rundir.recording_finished(self.data_dir):
                self.outcome.missing.append(
                    f"{relative_paths(str(self.data_dir), self.run_dir)} (no demos in --trainings-from)"
                )
                step(f"{self.task}: no demos in --trainings-from {self.settings.trainings_from}; skipped")
                return None
            step(f"{self.task}: re-using the demos at {self.data_dir} (--trainings-from)")
        else:
            # Wait for another process recording these demos, then re-use them: never move its
            # unfinished recording aside.
            with claimed(self.data_dir.parent / rundir.RECORDING_LOCK, wait=True):
                if not self.record_here():
                    return None
        return self.data_dir, self.recording()

    def record_here(self) -> bool:
        """Record the demos into this run unless they are there; False when pfm-record failed."""
        data_dir = self.data_dir
        if data_dir.exists() and not rundir.recording_finished(data_dir):
            rundir.move_aside(data_dir)
        if rundir.recording_finished(data_dir):
            step(f"{self.task}: re-using the demos at {data_dir}")
        else:
            demos, camera = self.settings.num_episodes, self.settings.image_camera
            step(f"{self.task}: recording {demos} expert demos (+ the {camera} image)")
        made = run_cli(
            record_command(self.settings, self.task, data_dir),
            data_dir.parent / "record.log",
            record_progress,
            lambda: rundir.recording_finished(data_dir),
            self.settings,
            self.run_dir,
            self.outcome,
        )
        if made is None:
            return False
        seconds, command, commit = made
        demos = {"command": command, "seconds": seconds, "commit": commit}
        if self.record.data["demos"].get(self.task) != demos:
            self.record.put_demos(self.task, demos)
        return True

    def recording(self) -> dict:
        """How the demos' clouds were made: every evaluation of the task makes its clouds alike.

        Demos re-used with ``--resume`` may come from older code whose defaults (table
        clearance, camera size, ...) differ from this code's: they are evaluated as recorded,
        and the difference is said.
        """
        from lerobot_pointflowmatch.data.recording_settings import RECORDING_FILE, read_recording_settings

        budget = budget_recording(self.settings, self.task)
        record = read_recording_settings(self.data_dir)
        if record is None:  # recorded before pfm-record wrote the file
            step(f"    {self.data_dir} has no {RECORDING_FILE}: evaluating as this code's pfm-record records")
            return budget
        recorded = record["env"]
        flat_budget, flat_recorded = _flat(budget), _flat(recorded)
        differ = sorted(
            k for k in {*flat_budget, *flat_recorded} if flat_budget.get(k) != flat_recorded.get(k)
        )
        if differ:
            step(
                f"    NOTE: {self.task}'s demos were recorded with "
                + ", ".join(
                    f"{k}={flat_recorded.get(k)!r} (this code: {flat_budget.get(k)!r})" for k in differ
                )
                + "; evaluating with the clouds they were recorded with"
            )
        return recorded


def record_progress(line: str) -> str | None:
    return line.strip() if "kept " in line or "Error" in line else None


def _flat(settings: dict) -> dict:
    """Env settings with the cloud's fields beside the others, as ``cloud.<field>``."""
    out = {k: v for k, v in settings.items() if k != "cloud"}
    return out | {f"cloud.{k}": v for k, v in settings.get("cloud", {}).items()}
