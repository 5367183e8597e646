"""The grid as jobs (``pfm-benchmark --launcher submitit-local|slurm``): which jobs, in which order
and after which others; the waiting, the limit on jobs in flight and the retries (with a fake
executor); the command line; and a smoke grid through submitit's local executor, one of whose
jobs is killed during its training and resumed by the same command run again (slow)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import pytest
from benchmark_helpers import run_benchmark, settings_of

from lerobot_pointflowmatch.cli import console_script
from pfm_benchmark import cli, grid, rundir
from pfm_benchmark import record as records
from pfm_benchmark.grid import GridJob, GridWork, LaunchOptions
from pfm_benchmark.subrun import Outcome

TASKS = ("close_door", "open_box")


# ----------------------------------------------------------------------------- the grid
def test_the_grid_records_each_tasks_demos_once_before_its_sub_runs(tmp_path):
    settings = settings_of(
        "--budget", "ci", "--tasks", *TASKS, "--seeds", "0", "1", "--methods", "pfm_cfm", "random_actions"
    )
    jobs = grid.build_grid(settings, tmp_path, records.RunRecord(tmp_path))
    assert [job.key for job in jobs] == [
        "close_door/data",
        "open_box/data",
        "close_door/pfm_cfm/seed0",
        "close_door/random_actions/seed0",
        "close_door/pfm_cfm/seed1",
        "close_door/random_actions/seed1",
        "open_box/pfm_cfm/seed0",
        "open_box/random_actions/seed0",
        "open_box/pfm_cfm/seed1",
        "open_box/random_actions/seed1",
    ]
    assert [job.depends_on for job in jobs[:2]] == [None, None]
    assert all(job.depends_on == f"{job.task}/data" for job in jobs[2:])
    assert jobs[0].is_demos and not jobs[2].is_demos and jobs[2].name == "pfm-close_door-pfm_cfm-s0"
    assert jobs[2].label == "close_door / pfm_cfm / seed 0"  # as the sub-run's own log lines say


def test_sub_runs_the_record_holds_complete_get_no_job_nor_do_their_demos(tmp_path):
    settings = settings_of("--budget", "ci", "--tasks", *TASKS, "--methods", "pfm_cfm", "--ks")
    record = records.RunRecord(tmp_path)
    record.put("close_door", "pfm_cfm", 0, {"main": {"success": 50.0}})
    assert [job.key for job in grid.build_grid(settings, tmp_path, record)] == [
        "open_box/data",
        "open_box/pfm_cfm/seed0",
    ]
    record.put("open_box", "pfm_cfm", 0, {"main": {"success": 0.0}})
    assert grid.build_grid(settings, tmp_path, record) == []
    # Not complete without its k sweep's results: run again.
    swept = settings_of("--budget", "ci", "--tasks", *TASKS, "--methods", "pfm_cfm", "--ks", "1")
    assert len(grid.build_grid(swept, tmp_path, record)) == 4


def test_demos_a_resumed_run_recorded_get_no_job_and_their_sub_runs_wait_for_nothing(tmp_path):
    settings = settings_of("--budget", "ci", "--tasks", *TASKS, "--methods", "pfm_cfm")
    record = records.RunRecord(tmp_path)
    meta = rundir.demos_dir(tmp_path, "close_door") / "meta"
    (meta / "episodes").mkdir(parents=True)
    (meta / "info.json").write_text("{}")
    assert len(grid.build_grid(settings, tmp_path, record)) == 4  # not finalized, not in the record
    (meta / "episodes" / "file-000.parquet").write_bytes(b"")  # what LeRobot writes on finalizing
    assert len(grid.build_grid(settings, tmp_path, record)) == 4  # finished, not yet in the record
    record.put_demos("close_door", {"command": "pfm-record ...", "seconds": 1.0, "commit": "x"})
    jobs = grid.build_grid(settings, tmp_path, record)
    assert [(job.key, job.depends_on) for job in jobs] == [
        ("open_box/data", None),
        ("close_door/pfm_cfm/seed0", None),
        ("open_box/pfm_cfm/seed0", "open_box/data"),
    ]


def test_trainings_from_records_nothing_so_its_sub_runs_wait_for_nothing(tmp_path):
    settings = settings_of(
        "--budget", "ci", "--methods", "pfm_cfm", "--trainings-from", str(tmp_path / "other")
    )
    (job,) = grid.build_grid(settings, tmp_path, records.RunRecord(tmp_path))
    assert job.key == "close_door/pfm_cfm/seed0" and job.depends_on is None


def test_a_job_is_a_picklable_checkpointable_that_requeues_itself(tmp_path):
    """submitit pickles the job for its process and, on pre-emption or time-out, requeues what
    ``checkpoint()`` returns: the same sub-run, which resumes from its last checkpoint."""
    settings = settings_of("--budget", "ci")
    work = GridWork(settings, "runs", str(tmp_path), GridJob("close_door", 0, "pfm_cfm"), "docs/runs/x.json")
    again = cloudpickle.loads(cloudpickle.dumps(work))
    assert (again.settings, again.run_dir, again.cwd, again.job, again.copy) == (
        settings,
        "runs",
        str(tmp_path),
        GridJob("close_door", 0, "pfm_cfm"),
        "docs/runs/x.json",
    )
    requeued = work.checkpoint()
    assert requeued.function is work and requeued.args == () and requeued.kwargs == {}


# ----------------------------------------------------------------------------- waiting and retrying
class FakeJob:
    """A submitted job that is done after ``polls`` looks, then returns or raises ``result``."""

    def __init__(self, job_id: str, result, polls: int = 2):
        self.job_id, self._result, self.polls, self.cancelled = job_id, result, polls, False

    def done(self) -> bool:
        self.polls -= 1
        return self.polls <= 0

    def result(self) -> Outcome:
        if isinstance(self._result, BaseException):
            raise self._result
        return self._result

    def cancel(self, check: bool = True) -> None:
        self.cancelled = True


class FakeExecutor:
    """Submits each grid job as a :class:`FakeJob` whose result ``results[key]`` gives, one per
    attempt (the last one again after that); notes what ran while each job was submitted."""

    def __init__(self, results: dict[str, list] | None = None):
        self.results = results or {}
        self.jobs: list[tuple[str, FakeJob]] = []  # (key, job), in the order submitted
        self.most_in_flight = 0
        self.done_when_submitted: dict[str, set[str]] = {}

    @property
    def submitted(self) -> list[str]:
        return [key for key, _ in self.jobs]

    def in_flight(self) -> list[FakeJob]:
        """The jobs the launcher has not yet seen done."""
        return [job for _, job in self.jobs if job.polls > 0]

    def submit(self, grid_job: GridJob, work: GridWork) -> FakeJob:
        assert work.job == grid_job
        self.done_when_submitted[grid_job.key] = {key for key, job in self.jobs if job.polls <= 0}
        attempt = self.submitted.count(grid_job.key)
        outcomes = self.results.get(grid_job.key, [Outcome()])
        job = FakeJob(f"{grid_job.key}#{attempt}", outcomes[min(attempt, len(outcomes) - 1)])
        self.jobs.append((grid_job.key, job))
        self.most_in_flight = max(self.most_in_flight, len(self.in_flight()))
        return job


def run_fake(jobs: list[GridJob], executor: FakeExecutor, parallel: int | None, retries: int) -> Outcome:
    settings = settings_of("--budget", "ci")

    def work(job: GridJob) -> GridWork:
        return GridWork(settings, "runs", ".", job)

    return grid.run_jobs(
        jobs, work, executor.submit, parallel, retries, Path("runs"), poll_seconds=0, sleep=lambda _: None
    )


def smoke_grid(tmp_path: Path) -> list[GridJob]:
    settings = settings_of("--budget", "ci", "--tasks", *TASKS, "--seeds", "0", "1", "--methods", "pfm_cfm")
    return grid.build_grid(settings, tmp_path, records.RunRecord(tmp_path))


def test_jobs_wait_for_their_demos_and_never_exceed_the_parallel_limit(tmp_path):
    jobs = smoke_grid(tmp_path)
    executor = FakeExecutor()
    assert run_fake(jobs, executor, parallel=2, retries=0) == Outcome()
    assert executor.submitted == [job.key for job in jobs]  # each once, in the grid's order
    assert executor.most_in_flight == 2
    for job in jobs[2:]:
        assert f"{job.task}/data" in executor.done_when_submitted[job.key]
    unlimited = FakeExecutor()
    run_fake(jobs, unlimited, parallel=None, retries=0)
    assert unlimited.most_in_flight == 4  # both demos, then every sub-run at once


def test_a_failed_or_killed_job_is_submitted_again_and_its_last_attempt_counts(tmp_path):
    jobs = smoke_grid(tmp_path)
    killed = RuntimeError("Job 123 has not produced any output (state: INTERRUPTED)\nthe job's log ...")
    failed_cli = Outcome(failures=["lerobot-train failed (exit 1); see close_door/pfm_cfm/seed1/train.log"])
    executor = FakeExecutor(
        {
            "close_door/pfm_cfm/seed0": [killed, Outcome()],
            "close_door/pfm_cfm/seed1": [failed_cli, failed_cli, Outcome(missing=["x"])],
        }
    )
    outcome = run_fake(jobs, executor, parallel=2, retries=2)
    assert outcome == Outcome(missing=["x"])  # the failed attempts' failures are the log's, not the record's
    assert executor.submitted.count("close_door/pfm_cfm/seed0") == 2
    assert executor.submitted.count("close_door/pfm_cfm/seed1") == 3

    # Out of attempts: the job's failure says why, in one line; the rest of the grid still runs.
    executor = FakeExecutor({"open_box/pfm_cfm/seed1": [killed]})
    outcome = run_fake(jobs, executor, parallel=2, retries=1)
    assert executor.submitted.count("open_box/pfm_cfm/seed1") == 2 and len(executor.submitted) == 7
    assert outcome.failures == [
        "open_box/pfm_cfm/seed1: job open_box/pfm_cfm/seed1#1 failed after 2 attempt(s): "
        "RuntimeError: Job 123 has not produced any output (state: INTERRUPTED)"
    ]


def test_the_sub_runs_of_a_task_whose_demos_failed_are_not_run(tmp_path):
    jobs = smoke_grid(tmp_path)
    no_demos = Outcome(failures=["pfm-record failed (exit 1); see close_door/record.log"])
    executor = FakeExecutor({"close_door/data": [no_demos]})
    outcome = run_fake(jobs, executor, parallel=1, retries=0)
    assert "close_door/pfm_cfm/seed0" not in executor.submitted
    assert executor.submitted == [
        "close_door/data",
        "open_box/data",
        "open_box/pfm_cfm/seed0",
        "open_box/pfm_cfm/seed1",
    ]
    assert outcome.failures[0].startswith(
        "close_door/data: job close_door/data#0 failed after 1 attempt(s): pfm-record"
    )
    assert outcome.failures[1:] == [
        "close_door/pfm_cfm/seed0: not run (close_door/data failed)",
        "close_door/pfm_cfm/seed1: not run (close_door/data failed)",
    ]


def test_an_interrupted_launcher_cancels_its_jobs_in_flight(tmp_path):
    jobs = smoke_grid(tmp_path)
    executor = FakeExecutor()
    settings = settings_of("--budget", "ci")

    def interrupt(_seconds: float) -> None:
        raise KeyboardInterrupt

    def work(job: GridJob) -> GridWork:
        return GridWork(settings, "runs", ".", job)

    with pytest.raises(KeyboardInterrupt):
        grid.run_jobs(jobs, work, executor.submit, 2, 0, Path("runs"), poll_seconds=0, sleep=interrupt)
    assert len(executor.in_flight()) == 2 and all(job.cancelled for job in executor.in_flight())


# ----------------------------------------------------------------------------- the command line
def test_launcher_flags_belong_to_their_launcher_and_stay_out_of_the_record(capsys):
    parser = cli.build_parser()
    assert cli.launch_options(parser, parser.parse_args(["--budget", "ci"])) is None  # today's: in process
    for argv, said in (
        (["--slurm-partition", "cpu"], "--slurm-partition only with --launcher slurm"),
        (["--launcher", "submitit-local", "--slurm-time", "60"], "--slurm-time only with --launcher slurm"),
        (["--retries", "1"], "--retries only with --launcher submitit-local or slurm"),
        (["--launcher", "slurm", "--slurm-option", "account"], "expected KEY=VALUE"),
    ):
        with pytest.raises(SystemExit):
            cli.launch_options(parser, parser.parse_args(["--budget", "ci", *argv]))
        assert said in capsys.readouterr().err
    argv = ["--budget", "ci", "--launcher", "slurm", "--slurm-partition", "cpu", "--slurm-time", "90"]
    argv += ["--slurm-option", "account=pfm", "--slurm-option", "qos=low", "--max-parallel", "8"]
    options = cli.launch_options(parser, parser.parse_args(argv))
    assert options == LaunchOptions(
        launcher="slurm",
        max_parallel=8,
        retries=2,
        slurm_partition="cpu",
        slurm_time=90,
        slurm_options={"account": "pfm", "qos": "low"},
    )
    # How the runs were launched is no part of what they are: the record's command is the same.
    assert cli.invocation([*argv, "--retries=1", "--seeds", "0"]) == "pfm-benchmark --budget ci --seeds 0"


def test_executor_parameters_per_launcher(tmp_path, monkeypatch):
    settings = settings_of("--budget", "cpu")  # 1 thread, 1 data-loader worker
    local = LaunchOptions()
    assert grid.executor_parameters(local, settings) == {"timeout_min": grid.LOCAL_TIMEOUT_MIN}
    assert grid.max_parallel(local, settings) == max(1, os.cpu_count() or 1)
    slurm = LaunchOptions("slurm", slurm_partition="cpu", slurm_time=90, slurm_options={"account": "pfm"})
    assert grid.executor_parameters(slurm, settings) == {
        "timeout_min": 90,
        "cpus_per_task": 2,
        "slurm_partition": "cpu",
        "slurm_additional_parameters": {"account": "pfm"},
    }
    assert grid.max_parallel(slurm, settings) is None  # the cluster's scheduler queues them
    gpu = settings_of("--budget", "paper", "--device", "cuda")
    assert grid.executor_parameters(LaunchOptions("slurm"), gpu)["gpus_per_node"] == 1
    # Local jobs see no GPU unless they ask for one: those this process sees, else GPU 0.
    import submitit

    monkeypatch.delenv("CUDA_VISIBLE_DEVICES", raising=False)
    assert grid.executor_parameters(local, gpu) == {"timeout_min": grid.LOCAL_TIMEOUT_MIN, "gpus_per_node": 1}
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3,1")
    parameters = grid.executor_parameters(local, gpu)
    assert parameters == {
        "timeout_min": grid.LOCAL_TIMEOUT_MIN,
        "local_setup": ["export CUDA_VISIBLE_DEVICES=3,1"],
    }
    executor = submitit.AutoExecutor(folder=str(tmp_path / "%j"), cluster="local")
    executor.update_parameters(**parameters)  # names submitit takes


# ----------------------------------------------------------------------------- end to end
WARNED_JOB = """
import os, signal, subprocess, sys, time
from pfm_benchmark import grid

def submitits(signum, frame):  # submitit's handler once it has requeued the job: it ends the job
    sys.exit(144)

signal.signal(signal.SIGUSR2, submitits)
grid._own_process_group()
grid._stop_the_cli_on_signals()
cli = subprocess.Popen(["sleep", "120"])
open(sys.argv[1], "w").write(str(cli.pid))
try:
    os.kill(os.getpid(), signal.SIGUSR2)
    time.sleep(60)  # where a CLI runs, whose runner takes a SystemExit for the CLI's failure
except SystemExit:
    print("went on", flush=True)
"""


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_a_jobs_warning_signal_stops_its_cli_and_ends_the_job_as_submitit_says(tmp_path):
    """SLURM's warning (pre-emption, time limit): the job's CLI is stopped, so that its last
    checkpoint is what the requeued job resumes from, and the job ends with submitit's status at
    once, not caught on the way as a CLI's failure."""
    pid_file = tmp_path / "cli.pid"
    env = os.environ | {"OMP_NUM_THREADS": "1"}
    job = subprocess.run(
        [sys.executable, "-c", WARNED_JOB, str(pid_file)], env=env, capture_output=True, text=True
    )
    assert job.returncode == 144, job.stdout + job.stderr
    assert "went on" not in job.stdout
    cli_pid, deadline = int(pid_file.read_text()), time.monotonic() + 10
    while _alive(cli_pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(cli_pid)


def _process_with_argument(argument: str) -> int | None:
    """The pid of a process of this machine with ``argument`` on its command line, if any."""
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            arguments = Path(f"/proc/{name}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if argument.encode() in arguments:
            return int(name)
    return None


@pytest.mark.slow
def test_a_smoke_grid_through_submitit_resumes_a_killed_job_from_its_checkpoint(tmp_path):
    """2 tasks x 2 seeds of the ci budget, each task's demos and each sub-run a job of submitit's
    local executor. One job is killed (its process group: the job and its lerobot-train) after its
    training's first checkpoint: the invocation says it failed and records the other three; the
    same command again re-uses those, records nothing again and resumes the killed training from
    its checkpoint; the record then holds all four runs."""
    steps = 40  # a checkpoint every 4 steps (RESUME_CHECKPOINTS): time to kill it half-way
    runs = tmp_path / "runs"
    argv = ["--budget", "ci", "--tasks", *TASKS, "--seeds", "0", "1", "--methods", "pfm_cfm", "--ks"]
    argv += [
        "--steps",
        str(steps),
        "--eval-episodes",
        "1",
        "--launcher",
        "submitit-local",
        "--max-parallel",
        "2",
    ]
    argv += [
        "--retries",
        "0",
        "--resume",
        "--output-dir",
        str(runs),
        "--results",
        str(tmp_path / "RESULTS.md"),
    ]
    env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}
    train = runs / "close_door" / "pfm_cfm" / "seed1" / "train"
    first = subprocess.Popen(
        [console_script("pfm-benchmark"), *argv],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # the launcher and its jobs' controllers: stopped together if the test fails
    )
    try:
        deadline, trainer = time.monotonic() + 900, None
        while first.poll() is None and time.monotonic() < deadline:
            trainer = trainer or _process_with_argument(f"--output_dir={train}")
            if trainer and (rundir.trained_step(train) or 0) >= 4:
                os.killpg(os.getpgid(trainer), signal.SIGKILL)  # the job's group: the job and its CLI
                break
            time.sleep(0.05)
        assert trainer is not None, "the training of close_door / pfm_cfm / seed 1 was never seen"
        out, _ = first.communicate(timeout=900)
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
    stopped_at = rundir.trained_step(train)
    assert stopped_at is not None and 4 <= stopped_at < steps, (stopped_at, out[-3000:])
    assert first.returncode != 0 and "close_door/pfm_cfm/seed1: job " in out, out[-3000:]
    saved = records.load(runs / "results.json")["runs"]
    finished = {(t, s) for t, methods in saved.items() for s, e in methods["pfm_cfm"].items() if "main" in e}
    assert finished == {("close_door", "0"), ("open_box", "0"), ("open_box", "1")}
    job_logs = sorted((runs / grid.SUBMITIT_DIR).rglob("*_log.out"))
    recorded = [log for log in job_logs if "recording 2 expert demos" in log.read_text()]
    assert len(job_logs) == 6 and len(recorded) == 2  # demos once per task, not once per job

    run_benchmark(tmp_path, argv)  # the same command again
    record = records.load(runs / "results.json")
    entry = record["runs"]["close_door"]["pfm_cfm"]["1"]
    assert entry["train_resumed_at"] == [stopped_at] and entry["main"]["n_episodes"] == 1
    assert rundir.trained_to(train, steps) and not list(train.parent.glob("earlier-*"))  # not from scratch
    assert "--resume=true" in (train.parent / f"train_resumed_{stopped_at:06d}.command.txt").read_text()
    assert all("main" in record["runs"][t]["pfm_cfm"][s] for t in TASKS for s in ("0", "1"))
    assert sorted(record["demos"]) == sorted(TASKS) and not record.get("failures")
    job_logs = sorted((runs / grid.SUBMITIT_DIR).rglob("*_log.out"))
    assert len(job_logs) == 7  # its killed sub-run again; close_door's recorded demos get no job
    assert sum("recording 2 expert demos" in log.read_text() for log in job_logs) == 2
    assert str(tmp_path) not in (runs / "results.json").read_text()  # its paths relative, as ever
