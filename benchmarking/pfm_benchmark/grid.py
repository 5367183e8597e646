"""The grid of an invocation as jobs of a launcher (``pfm-benchmark --launcher submitit-local|slurm``):
each task's demos, then each (task, seed, method) sub-run, submitted through submitit, waited for,
retried, and their results merged into the one record.

A job runs the existing code (:class:`~pfm_benchmark.subrun.Demos`,
:func:`~pfm_benchmark.subrun.run_sub_run`) in a process of its own, which writes each result into
the run directory's record as it comes (as processes side by side do: locks and merged saves,
:mod:`~pfm_benchmark.record`), so the record and the report are those the in-process launcher
(``--launcher local``, :func:`~pfm_benchmark.runner.run_grid`) writes.

- **Demos once per task.** A task's sub-runs depend on its demos job: none is submitted before the
  demos are recorded, and none of them if recording failed. (The recording lock,
  :data:`~pfm_benchmark.rundir.RECORDING_LOCK`, still guards a process of another invocation.)
- **Retries.** A job that raised, was killed, or whose sub-run reports a failed CLI is submitted
  again, up to ``retries`` times. The sub-run code resumes by itself: a training stopped half-way
  continues from ``checkpoints/last`` (LeRobot's ``--resume``), finished evaluations are re-used.
- **Pre-emption and time limits.** A job is :class:`submitit.helpers.Checkpointable`: on SLURM's
  warning signal (``USR2``, 90 s before its time limit or when pre-empted) it stops the CLI it
  runs and submitit requeues the same job, which resumes the same way.
- **Killable.** A job leads a process group of its own, its CLIs inside it, so that killing that
  group (``kill -9 -<pid>``) stops the job and its lerobot-train together, never another job.
"""

from __future__ import annotations

import dataclasses
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from submitit.helpers import Checkpointable

from lerobot_pointflowmatch.cli import step
from pfm_benchmark.budgets import METHODS
from pfm_benchmark.commands import relative_paths
from pfm_benchmark.record import RunRecord
from pfm_benchmark.runner import sub_runs
from pfm_benchmark.settings import Settings
from pfm_benchmark.subrun import Demos, Outcome, SubRun, run_sub_run

# The folder of the run directory where submitit keeps each job's pickles and logs.
SUBMITIT_DIR = "submitit"
# A local job has no time limit of its own worth having (submitit's default is 2 minutes).
LOCAL_TIMEOUT_MIN = 7 * 24 * 60
# How often the launcher looks at its jobs: a local job's state is a poll(); SLURM's is sacct's,
# which submitit caches and the cluster's admins would rather not have hammered.
POLL_SECONDS = {"submitit-local": 0.5, "slurm": 15.0}


# ----------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class GridJob:
    """One job of the grid: a task's demos (``seed`` and ``method`` None) or one sub-run, which
    waits for its task's demos job unless ``needs_demos`` is False (``--trainings-from``, or demos
    a resumed run has recorded)."""

    task: str
    seed: int | None = None
    method: str | None = None
    needs_demos: bool = True

    @property
    def is_demos(self) -> bool:
        return self.method is None

    @property
    def key(self) -> str:
        """Its folder in the run directory: ``<task>/data`` or ``<task>/<method>/seed<N>``."""
        return f"{self.task}/data" if self.is_demos else f"{self.task}/{self.method}/seed{self.seed}"

    @property
    def depends_on(self) -> str | None:
        """The key of the job that must have succeeded before this one starts: a sub-run's demos."""
        return None if self.is_demos or not self.needs_demos else GridJob(self.task).key

    @property
    def label(self) -> str:
        """As the sub-run code names it in its log lines."""
        return f"{self.task} / demos" if self.is_demos else f"{self.task} / {self.method} / seed {self.seed}"

    @property
    def name(self) -> str:
        """The job's name on the cluster (``squeue``)."""
        return f"pfm-{self.task}-demos" if self.is_demos else f"pfm-{self.task}-{self.method}-s{self.seed}"


def build_grid(settings: Settings, run_dir: Path, record: RunRecord) -> list[GridJob]:
    """The jobs of an invocation, in the order they are submitted: every task's demos first (so
    that no task's recording waits behind another's trainings), then the sub-runs in
    :func:`~pfm_benchmark.runner.sub_runs`' order, each depending on its task's demos.

    A sub-run the record holds complete gets no job (it would only say so), and a task with no
    sub-run left gets no demos job: as in the in-process launcher, nothing records demos that no
    sub-run needs. Nor do demos already recorded (a resumed run): their sub-runs wait for nothing.
    With ``--trainings-from`` there is nothing to record: the sub-runs read that run's demos, and
    depend on nothing."""
    left = [
        GridJob(task, seed, method)
        for task, seed, method in sub_runs(settings)
        if not SubRun(settings, run_dir, task, seed, METHODS[method], record).recorded()
    ]
    if settings.trainings_dir is not None:
        return [dataclasses.replace(job, needs_demos=False) for job in left]
    tasks = list(dict.fromkeys(job.task for job in left))
    to_record = [task for task in tasks if not Demos(settings, run_dir, task, record, Outcome()).recorded()]
    return [
        *(GridJob(task) for task in to_record),
        *(job if job.task in to_record else dataclasses.replace(job, needs_demos=False) for job in left),
    ]


# ----------------------------------------------------------------------------- what a job runs
class GridWork(Checkpointable):
    """What one job runs, in its own process: a task's demos or one sub-run, into ``run_dir``
    (relative to ``cwd``, the launcher's working directory, as the in-process launcher sees it, so
    that the CLIs' commands, and thus the resume checks that compare them, are the same).

    Returns the :class:`~pfm_benchmark.subrun.Outcome` (what failed, what is missing); every
    result is in the record by then. Being ``Checkpointable``, submitit requeues it as it is when
    SLURM pre-empts it or its time runs out: running it again resumes what it did."""

    def __init__(self, settings: Settings, run_dir: str, cwd: str, job: GridJob, copy: str | None = None):
        self.settings, self.run_dir, self.cwd, self.job, self.copy = settings, run_dir, cwd, job, copy

    def __call__(self) -> Outcome:
        os.chdir(self.cwd)
        _own_process_group()
        _stop_the_cli_on_signals()
        import datasets

        datasets.disable_progress_bars()
        run_dir, job = Path(self.run_dir), self.job
        record = RunRecord(run_dir, copy=Path(self.copy) if self.copy else None)
        if job.is_demos:
            outcome = Outcome()
            Demos(self.settings, run_dir, job.task, record, outcome).ready()
            return outcome
        return run_sub_run(self.settings, run_dir, job.task, job.seed, job.method, record)


_LEADS_GROUP = False


def _own_process_group() -> None:
    """Make this job's process the leader of a process group of its own (its CLIs inherit it), so
    that the group is the job: killed as one, and what :func:`_stop_children` stops. A session
    leader (some batch systems start one) cannot change group: then the job's group is left be."""
    global _LEADS_GROUP
    try:
        if os.getpgrp() != os.getpid():
            os.setpgid(0, 0)
        _LEADS_GROUP = True
    except OSError:
        _LEADS_GROUP = False


def _stop_children() -> None:
    """SIGTERM to the CLIs this job runs (its process group), not to itself: its own SIGTERM is
    handled (submitit logs it), the children's is the default, so they end. Nothing where the job
    does not lead its group: that group is the batch system's."""
    if not _LEADS_GROUP:
        return
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, lambda *_: None)
    try:
        os.killpg(os.getpgrp(), signal.SIGTERM)
    except OSError:
        pass


def _stop_the_cli_on_signals() -> None:
    """Install this job's handlers over submitit's (installed before a job's function is called).

    - SLURM's warning signal (``USR2``; submitit's pre-emption and time-out handler): stop the CLI
      first (lerobot-train's last checkpoint is what the requeued job resumes from), then let
      submitit checkpoint and requeue; where that ends the job (``sys.exit``), leave at once with
      its status, since the sub-run code takes a ``SystemExit`` raised while a CLI runs for that
      CLI's failure and would go on to the next step.
    - SIGINT (a local job cancelled): stop the CLI too, which the interrupt alone would orphan.
    """
    from submitit import JobEnvironment

    warning = JobEnvironment._usr_sig()
    submitits = signal.getsignal(warning)

    def on_warning(signum: int, frame: Any) -> None:
        _stop_children()
        try:
            if callable(submitits):
                submitits(signum, frame)
        except SystemExit as leaving:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(leaving.code if isinstance(leaving.code, int) else 1)

    def on_interrupt(signum: int, frame: Any) -> None:
        _stop_children()
        raise KeyboardInterrupt

    signal.signal(warning, on_warning)
    signal.signal(signal.SIGINT, on_interrupt)


# ----------------------------------------------------------------------------- submitting and waiting
class Job(Protocol):
    """What the launcher needs of a submitted job (submitit's ``Job``)."""

    job_id: str

    def done(self) -> bool: ...

    def result(self) -> Outcome: ...

    def cancel(self, check: bool = True) -> None: ...


Submit = Callable[[GridJob, "GridWork"], Job]


@dataclass(frozen=True)
class LaunchOptions:
    """How the grid is launched (``pfm-benchmark --launcher ...``).

    Attributes:
        launcher: ``submitit-local`` (processes on this machine) or ``slurm``.
        max_parallel: jobs in flight at once; None: as many as this machine's cores take one
            process of ``threads`` threads each (local), every ready job (SLURM queues them).
        retries: how many times a failed job is submitted again.
        slurm_partition, slurm_time (minutes per job), slurm_options (more ``sbatch`` options,
            ``{"account": "x"}``), slurm_cpus (None: the threads and the data loader's workers).
    """

    launcher: str = "submitit-local"
    max_parallel: int | None = None
    retries: int = 2
    slurm_partition: str | None = None
    slurm_time: int = 240
    slurm_options: dict[str, str] = field(default_factory=dict)
    slurm_cpus: int | None = None


def max_parallel(options: LaunchOptions, settings: Settings) -> int | None:
    """The jobs in flight at once (None: no limit)."""
    if options.max_parallel is not None:
        return max(1, options.max_parallel)
    if options.launcher == "slurm":
        return None
    return max(1, (os.cpu_count() or 1) // max(1, settings.threads))


def executor_parameters(options: LaunchOptions, settings: Settings) -> dict[str, Any]:
    """submitit's ``update_parameters`` for every job of the grid (its name is set per job).

    A local job sees no GPU unless it asks for one (submitit sets its ``CUDA_VISIBLE_DEVICES``):
    with ``--device cuda`` each job sees the GPUs this process sees (its ``CUDA_VISIBLE_DEVICES``,
    exported again before the job starts), else GPU 0."""
    cuda = settings.device.startswith("cuda")
    if options.launcher != "slurm":
        parameters: dict[str, Any] = {"timeout_min": LOCAL_TIMEOUT_MIN}
        visible = os.environ.get("CUDA_VISIBLE_DEVICES")
        if cuda and visible is not None:
            parameters["local_setup"] = [f"export CUDA_VISIBLE_DEVICES={shlex.quote(visible)}"]
        elif cuda:
            parameters["gpus_per_node"] = 1
        return parameters
    # A training's data-loader workers are processes of their own, beside its torch threads.
    cpus = options.slurm_cpus or settings.threads + settings.num_workers
    parameters = {"timeout_min": options.slurm_time, "cpus_per_task": cpus}
    if cuda:
        parameters["gpus_per_node"] = 1
    if options.slurm_partition:
        parameters["slurm_partition"] = options.slurm_partition
    if options.slurm_options:
        parameters["slurm_additional_parameters"] = dict(options.slurm_options)
    return parameters


def submitit_submit(options: LaunchOptions, settings: Settings, folder: Path) -> Submit:
    """A function submitting one grid job through submitit's executor for ``options.launcher``,
    its pickles and logs in ``folder/<job id>_*``."""
    import submitit

    cluster = "slurm" if options.launcher == "slurm" else "local"
    executor = submitit.AutoExecutor(folder=str(folder / "%j"), cluster=cluster)
    executor.update_parameters(**executor_parameters(options, settings))

    def submit(job: GridJob, work: GridWork) -> Job:
        executor.update_parameters(name=job.name)
        return executor.submit(work)

    return submit


@dataclass
class _Running:
    grid_job: GridJob
    job: Job
    attempt: int  # 0 for the first submission


def run_jobs(
    grid: Sequence[GridJob],
    work: Callable[[GridJob], GridWork],
    submit: Submit,
    parallel: int | None,
    retries: int,
    run_dir: Path,
    poll_seconds: float = 0.5,
    log_of: Callable[[Job], str] | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> Outcome:
    """Submit ``grid``'s jobs in order, at most ``parallel`` in flight, each once the job it depends
    on succeeded; wait for all; submit a failed one again up to ``retries`` times. A job failed
    when it raised or was killed (its ``result()`` raises) or returned an outcome with failures.

    Returns what the jobs tell the invocation: the outcome of each job's last attempt (a retry
    that succeeded drops its predecessors' failures, which the log keeps), a failure for each job
    whose attempts all failed, and for each job that did not run because its dependency failed.
    On KeyboardInterrupt the jobs in flight are cancelled."""
    outcome = Outcome()
    pending, running = list(grid), []
    succeeded, failed = set(), set()
    keys = {grid_job.key for grid_job in grid}

    def start(grid_job: GridJob, attempt: int) -> None:
        job = submit(grid_job, work(grid_job))
        where = f"; log {log_of(job)}" if log_of else ""
        again = f", attempt {attempt + 1} of {retries + 1}" if attempt else ""
        step(f"{grid_job.label}: submitted as job {job.job_id}{again}{where}")
        running.append(_Running(grid_job, job, attempt))

    try:
        while pending or running:
            for grid_job in list(pending):
                dependency = grid_job.depends_on if grid_job.depends_on in keys else None
                if dependency in failed:
                    pending.remove(grid_job)
                    failed.add(grid_job.key)
                    outcome.failures.append(f"{grid_job.key}: not run ({dependency} failed)")
                elif dependency is None or dependency in succeeded:
                    if parallel is not None and len(running) >= parallel:
                        continue  # a job after it may still be one to drop (its dependency failed)
                    pending.remove(grid_job)
                    start(grid_job, 0)
            for entry in [r for r in running if r.job.done()]:
                running.remove(entry)
                grid_job, attempt = entry.grid_job, entry.attempt
                try:
                    result = entry.job.result()
                    problem = "; ".join(result.failures) if result.failures else None
                except Exception as error:  # raised in the job, or the job was killed: no result
                    result, problem = None, _first_line(error)
                if problem is None:
                    succeeded.add(grid_job.key)
                    outcome.extend(result)
                    step(f"{grid_job.label}: job {entry.job.job_id} done")
                elif attempt < retries:
                    step(f"{grid_job.label}: job {entry.job.job_id} failed ({problem}); submitting it again")
                    start(grid_job, attempt + 1)
                else:
                    failed.add(grid_job.key)
                    where = f"; log {log_of(entry.job)}" if log_of else ""
                    outcome.missing += result.missing if result else []
                    outcome.failures.append(
                        relative_paths(
                            f"{grid_job.key}: job {entry.job.job_id} failed after {attempt + 1} attempt(s): "
                            f"{problem}{where}",
                            run_dir,
                            command=False,
                        )
                    )
                    step(f"{grid_job.label}: job {entry.job.job_id} failed ({problem}); no attempt left")
            if pending or running:
                sleep(poll_seconds)
    except KeyboardInterrupt:
        for entry in running:
            entry.job.cancel(check=False)
        raise
    return outcome


def _first_line(error: BaseException) -> str:
    """An error as one line: its type and first line (submitit's carry the job's whole log)."""
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0]}" if text else type(error).__name__


def launch(
    settings: Settings,
    run_dir: Path,
    record: RunRecord,
    options: LaunchOptions,
    copy: Path | None = None,
    submit: Submit | None = None,
) -> Outcome:
    """Run the invocation's grid as jobs (:func:`build_grid`, :func:`run_jobs`) and bring the
    jobs' results into ``record`` (the invocation's), whose record and report are then written
    as after the in-process launcher. ``copy``: the ``--results-json`` every job writes too;
    ``submit``: instead of submitit's (tests)."""
    grid = build_grid(settings, run_dir, record)
    folder = run_dir / SUBMITIT_DIR
    parallel = max_parallel(options, settings)
    step(
        f"{len(grid)} job(s) through {options.launcher} ({'no limit' if parallel is None else parallel} at "
        f"once, {options.retries} retries each), their logs in {folder}"
    )
    if not grid:
        return Outcome()
    cwd = os.getcwd()

    def work(job: GridJob) -> GridWork:
        return GridWork(settings, str(run_dir), cwd, job, str(copy) if copy else None)

    def log_of(job: Job) -> str:
        paths = getattr(job, "paths", None)
        return str(paths.stdout) if paths is not None else str(folder)

    outcome = run_jobs(
        grid,
        work,
        submit or submitit_submit(options, settings, folder),
        parallel,
        options.retries,
        run_dir,
        POLL_SECONDS.get(options.launcher, 0.5),
        log_of,
    )
    record.refresh()  # the jobs' results, which they saved into the run directory's record
    return outcome
