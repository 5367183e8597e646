"""Sub-runs and the invocations that run them: what is re-used, resumed, set aside, waited for or
refused; and the CI budgets end to end through the real CLIs (slow)."""

from __future__ import annotations

import dataclasses
import json
import shlex
import subprocess
import threading
from pathlib import Path

import pytest
from benchmark_helpers import run_benchmark, settings_of, table_rows

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.cli import console_script
from pfm_benchmark import cli, commands, locks, rundir
from pfm_benchmark import record as records
from pfm_benchmark.budgets import METHODS
from pfm_benchmark.provenance import code_commit, software_versions
from pfm_benchmark.subrun import Demos, Outcome, run_sub_run


def test_a_sub_run_another_process_is_running_is_skipped_and_demos_being_recorded_are_waited_for(
    tmp_path, capsys
):
    """Processes sharing one --output-dir with overlapping --tasks: the second to reach a sub-run
    leaves it to the first, its entry untouched so that its saves keep the first's results; demos
    being recorded are waited for, not moved aside."""
    settings = settings_of("--budget", "ci")
    record = records.RunRecord(tmp_path)
    sub = tmp_path / "close_door" / "pfm_cfm" / "seed0"
    with locks.claimed(sub / rundir.RUNNING_LOCK) as first:  # the first process, running it
        assert first
        assert run_sub_run(settings, tmp_path, "close_door", 0, "pfm_cfm", record) == Outcome()
    assert "another pfm-benchmark process is running it now; skipped here" in capsys.readouterr().out
    assert not (tmp_path / "close_door" / "data").exists() and not (sub / "train.log").exists()
    assert record.touched == set() and record.data["runs"] == {}
    with locks.claimed(sub / rundir.RUNNING_LOCK) as again:  # released when its holder is done
        assert again

    lock, order = tmp_path / "close_door" / rundir.RECORDING_LOCK, []

    def second_recorder() -> None:
        with locks.claimed(lock, wait=True) as held:
            order.append(("second", held))

    with locks.claimed(lock, wait=True):
        waiting = threading.Thread(target=second_recorder)
        waiting.start()
        waiting.join(timeout=0.5)
        assert waiting.is_alive()  # still waiting for the first
        order.append(("first done", True))
    waiting.join(timeout=10)
    assert order == [("first done", True), ("second", True)]


def test_a_sub_run_the_record_holds_complete_is_re_used_without_its_files(tmp_path, capsys):
    settings = settings_of("--budget", "ci", "--ks", "1")
    record = records.RunRecord(tmp_path)
    complete = {"main": {"success": 50.0}, "k": {"1": {"success": 100.0}}}
    record.put("close_door", "pfm_cfm", 0, complete)
    assert run_sub_run(settings, tmp_path, "close_door", 0, METHODS["pfm_cfm"], record) == Outcome()
    assert "every result recorded" in capsys.readouterr().out
    assert not (tmp_path / "close_door").exists()  # nothing recorded, trained or evaluated


def test_a_training_cut_short_is_trained_again_not_evaluated(tmp_path):
    """LeRobot saves a loadable checkpoint every save_freq steps and points ``last`` at it, so a
    training stopped at step 300 of 1000 looks finished unless its step is read."""
    train = tmp_path / "train"  # tmp_path: the sub-run directory

    def save_checkpoint(step: int) -> None:
        saved = train / "checkpoints" / f"{step:06d}"
        (saved / "pretrained_model").mkdir(parents=True)
        (saved / "pretrained_model" / "train_config.json").write_text("{}")
        (saved / "training_state").mkdir()
        (saved / "training_state" / "training_step.json").write_text(json.dumps({"step": step}))
        last = train / "checkpoints" / "last"
        last.unlink(missing_ok=True)
        last.symlink_to(saved.name)

    assert not rundir.trained_to(train, 1000) and rundir.trained_step(train) is None
    save_checkpoint(100)
    save_checkpoint(300)
    assert not rundir.trained_to(train, 1000) and rundir.trained_step(train) == 300
    # Before it is trained again, its checkpoints, logs and evaluations go aside together.
    for name in ("eval", "periodic_000100"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "eval_info.json").write_text("{}")
    for name in ("train.log", "eval.log", "eval.seconds", "notes.txt"):
        (tmp_path / name).write_text("x")
    rundir.set_aside_earlier_training(tmp_path)
    (earlier,) = tmp_path.glob("earlier-*")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([earlier.name, "notes.txt"])
    assert (earlier / "train" / "checkpoints" / "last" / "training_state" / "training_step.json").exists()
    assert (earlier / "eval" / "eval_info.json").exists() and (earlier / "periodic_000100").is_dir()
    save_checkpoint(1000)
    assert rundir.trained_to(train, 1000)


def test_a_finished_training_keeps_only_the_checkpoints_it_needs(tmp_path):
    out = tmp_path / "train"
    for step in (100, 200, 300):
        (out / "checkpoints" / f"{step:06d}" / "pretrained_model").mkdir(parents=True)
    (out / "checkpoints" / "last").symlink_to("000300")
    removed = rundir.prune_checkpoints(out, keep={100})
    assert [p.name for p in removed] == ["000200"]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["000100", "000300", "last"]


def test_a_recording_cut_short_is_recorded_again_not_trained_on(tmp_path):
    data = tmp_path / "data"
    assert not rundir.recording_finished(data)
    (data / "meta").mkdir(parents=True)
    (data / "meta" / "info.json").write_text("{}")
    (data / "meta" / "episodes" / "chunk-000").mkdir(parents=True)  # created, still empty
    assert not rundir.recording_finished(data)
    (data / "meta" / "episodes" / "chunk-000" / "file-000.parquet").write_bytes(b"")
    assert rundir.recording_finished(data)


def test_evaluations_make_their_clouds_as_the_reused_demos_were_made(tmp_path, capsys):
    """Demos re-used by --resume may predate a change of this code's defaults: every evaluation
    (lerobot-eval, latency, chance level) rebuilds the env they were recorded with."""
    from lerobot_pointflowmatch.data.recording_settings import RECORDING_FILE, write_recording_settings

    settings = settings_of("--budget", "ci")
    demos = Demos(settings, tmp_path, "close_door", records.RunRecord(tmp_path), Outcome())
    budget = commands.budget_recording(settings, "close_door")
    cloud = budget["cloud"]
    assert cloud["num_points"] == 64 and cloud["cameras"] == ["front"] and budget["image_size"] == [64, 64]
    # No recording file (demos from before pfm-record wrote it): what this code's pfm-record records.
    (demos.data_dir / "meta").mkdir(parents=True)
    assert demos.recording() == budget
    assert f"no {RECORDING_FILE}" in capsys.readouterr().out
    # Recorded with the table kept and other cameras: evaluated so, and said.
    old = budget | {"cloud": cloud | {"table_clearance": None, "camera_height": 96, "camera_width": 96}}
    write_recording_settings(demos.data_dir, old, task="close_door")
    recording = demos.recording()
    assert recording == old
    out = capsys.readouterr().out
    assert "cloud.table_clearance=None (this code: 0.005)" in out and "cloud.camera_height=96" in out

    checkpoint, eval_command = tmp_path / "checkpoint", commands.eval_command
    for name, images in (("pfm_cfm", False), ("diffusion_images", True)):
        command = eval_command(settings, METHODS[name], recording, checkpoint, tmp_path / "eval", k=2)
        assert "--env.cloud.table_clearance=null" in command and "--env.cloud.camera_height=96" in command
        assert "--env.episode_length=10" in command and "--policy.num_inference_steps=2" in command
        assert ("--env.image_cameras=[front]" in command) == images
    # Batched: each env of the batch renders its share of lerobot-eval's 10 videos, in whole
    # batches; never more envs than episodes. One at a time: the first 10 episodes.
    method = METHODS["pfm_cfm"]
    batched = dataclasses.replace(settings, eval_batch_size=5, eval_episodes=50)
    command = eval_command(batched, method, recording, checkpoint, tmp_path / "eval", k=None)
    assert {"--eval.batch_size=5", "--eval.use_async_envs=false", "--env.video_episodes=2"} <= set(command)
    periodic = eval_command(batched, method, recording, checkpoint, tmp_path / "p", None, 10, 1)
    assert {"--eval.batch_size=5", "--env.video_episodes=0", "--eval.n_episodes=10"} <= set(periodic)
    few = eval_command(batched, method, recording, checkpoint, tmp_path / "f", None, 3, 1)
    assert {"--eval.batch_size=3", "--env.video_episodes=0"} <= set(few)
    alone = dataclasses.replace(settings, eval_batch_size=1)
    periodic = eval_command(alone, method, recording, checkpoint, tmp_path / "p", None, 10, 1)
    assert {"--eval.batch_size=1", "--env.video_episodes=1"} <= set(periodic)
    assert (
        settings.eval_batch_size == 1
        and settings_of("--suite", "metaworld", "--budget", "metaworld").eval_batch_size == 10
    )
    assert settings_of("--budget", "ci", "--eval-batch-size", "4").eval_batch_size == 4
    kwargs = commands.evaluation_env(recording, images=False)
    assert kwargs["cloud"]["table_clearance"] is None and kwargs["cloud"]["camera_height"] == 96
    assert kwargs["image_cameras"] == () and kwargs["task"] == "close_door"
    assert kwargs["cloud_key"] == compat.ENV_CLOUD_KEY  # where this line's preprocess_observation passes it


def test_the_videos_of_episodes_the_env_did_not_render_are_removed(tmp_path):
    settings = settings_of("--budget", "ci")
    batched = dataclasses.replace(settings, eval_batch_size=10, eval_episodes=50)
    assert commands.rendered_episodes(batched, None, commands.LEROBOT_EVAL_VIDEOS) == 10
    assert commands.rendered_episodes(batched, 10, commands.PERIODIC_EVAL_VIDEOS) == 0
    assert commands.rendered_episodes(dataclasses.replace(batched, eval_batch_size=4), None, 10) == 8
    alone = dataclasses.replace(settings, eval_batch_size=1)
    assert commands.rendered_episodes(alone, 10, commands.PERIODIC_EVAL_VIDEOS) == 1

    eval_dir = tmp_path / "periodic_000200"
    videos = eval_dir / "videos" / "drawer-open_0"
    videos.mkdir(parents=True)
    paths = [videos / f"eval_episode_{n}.mp4" for n in range(12)]
    for path in paths:
        path.write_bytes(b"mp4")
    listed = [f"outputs/x/{path.relative_to(tmp_path)}" for path in paths]
    info = {"overall": {"pc_success": 50.0, "video_paths": listed}, "per_task": [{"video_paths": listed}]}
    (eval_dir / "eval_info.json").write_text(json.dumps(info))
    removed = rundir.remove_black_videos(eval_dir, rendered=2)
    assert sorted(removed) == sorted(paths[2:])  # eval_episode_10 and _11 too, not kept as "_1"
    assert [path.exists() for path in paths] == [True, True] + [False] * 10
    info = json.loads((eval_dir / "eval_info.json").read_text())
    assert info["overall"]["video_paths"] == listed[:2] == info["per_task"][0]["video_paths"]
    assert rundir.remove_black_videos(eval_dir, rendered=2) == []
    assert rundir.remove_black_videos(tmp_path / "no_videos", rendered=0) == []


def test_the_latency_probes_observation_carries_the_cloud_on_this_lerobot_line():
    """measure_latency converts the env's observation with LeRobot's preprocess_observation,
    which on 0.4.4 drops every key but four: the cloud must come through it."""
    import numpy as np
    from lerobot.envs.utils import preprocess_observation

    from lerobot_pointflowmatch.envs.panda.registration import make_panda_env
    from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig

    recording = commands.budget_recording(settings_of("--budget", "ci"), "close_door")
    env = make_panda_env(**commands.evaluation_env(recording, images=False))
    try:
        obs, _ = env.reset(seed=0)
    finally:
        env.close()
    converted = preprocess_observation({k: np.asarray(v)[None] for k, v in obs.items()})
    cloud_keys = {"observation.pointcloud", *PointCloudProcessingConfig().source_keys} & set(converted)
    assert cloud_keys, f"no cloud among {sorted(converted)}"
    assert converted[cloud_keys.pop()].shape == (1, recording["cloud"]["num_points"], 3)


# ----------------------------------------------------------------------------- invocations
def test_refuses_an_existing_run_dir_and_a_changed_budget(tmp_path):
    run_dir = tmp_path / "runs"
    run_dir.mkdir()
    with pytest.raises(SystemExit, match="--resume"):
        cli.main(["--budget", "ci", "--output-dir", str(run_dir)])
    with pytest.raises(SystemExit, match="not a pfm-benchmark run"):
        cli.main(["--budget", "ci", "--resume", "--output-dir", str(run_dir)])
    (run_dir / rundir.MANIFEST).write_text(json.dumps(settings_of("--budget", "ci").to_json()))
    with pytest.raises(SystemExit, match="different budget"):
        cli.main(["--budget", "ci", "--resume", "--steps", "7", "--output-dir", str(run_dir)])
    assert sorted(p.name for p in run_dir.iterdir()) == [rundir.MANIFEST]


def test_report_only_runs_nothing_and_lists_what_is_missing(tmp_path):
    run_dir, results_md = tmp_path / "runs", tmp_path / "RESULTS.md"
    with pytest.raises(SystemExit, match="--report-only needs --resume"):
        cli.main(["--budget", "ci", "--report-only", "--output-dir", str(run_dir)])
    # No run there: refused, and no empty report written (by default over the suite's own).
    with pytest.raises(SystemExit, match=f"there is no run at {run_dir}"):
        cli.main(["--budget", "ci", "--resume", "--report-only", "--output-dir", str(run_dir),
                  "--results", str(results_md)])  # fmt: skip
    assert not results_md.exists() and not run_dir.exists()
    run_dir.mkdir()
    (run_dir / rundir.MANIFEST).write_text(json.dumps(settings_of("--budget", "ci").to_json()))
    args = [
        "--budget",
        "ci",
        "--methods",
        "pfm_cfm",
        "expert",
        "--resume",
        "--report-only",
        "--output-dir",
        str(run_dir),
    ]
    cli.main([*args, "--results", str(results_md), "--note", "Two jobs shared the CPU."])
    markdown = results_md.read_text()
    assert "## Not run yet" in markdown and "> Two jobs shared the CPU." in markdown
    for missing in (
        "close_door/pfm_cfm/seed0/eval",
        "close_door/pfm_cfm/seed0/eval_k2",
        "close_door/expert/seed0/expert.json",
    ):
        assert f"- `{missing}`" in markdown  # in the run directory
    # Runs everything again from scratch:
    assert f"\npfm-benchmark --budget ci --methods pfm_cfm expert --results {results_md}\n" in markdown
    assert [p.name for p in run_dir.iterdir()] == [rundir.MANIFEST]  # nothing recorded, trained, made


def test_a_record_alone_writes_the_report_and_resumes_a_run_that_lost_its_files(tmp_path):
    """--results-json: with every sub-run recorded complete, nothing is recorded, trained or evaluated
    again, whether the run directory is gone or new; a different budget, or a new run onto an
    existing record, is refused."""
    argv = ["--budget", "ci", "--methods", "pfm_cfm", "random_actions", "--ks", "1"]
    settings = settings_of(*argv)
    evaluation = {"success": 50.0, "n_episodes": 2, "latency_ms": 3.0, "eval_seconds": 4.0}
    cfm = {
        "train_seconds": 60.0,
        "train_command": "lerobot-train --policy.type=pointflowmatch --seed=0",
        "train_commit": "abc1234",
        "main": evaluation | {"command": "lerobot-eval --policy.path=x"},
        "k": {"1": evaluation | {"success": 100.0, "command": "lerobot-eval --policy.num_inference_steps=1"}},
    }
    record = {
        "format": 2,
        "settings": settings.to_json(),
        "machine": {"cpu": "The runs' CPU", "cores": 2},
        "date": "2026-01-01 00:00",
        "runs": {"close_door": {"pfm_cfm": {"0": cfm}, "random_actions": {"0": {"main": evaluation}}}},
        "demos": {"close_door": {"command": "pfm-record --task close_door", "seconds": 30.0}},
    }
    path, results_md = tmp_path / "RESULTS.runs.json", tmp_path / "RESULTS.md"
    path.write_text(json.dumps(record))
    with pytest.raises(SystemExit, match="already holds a record"):
        cli.main([*argv, "--results-json", str(path)])
    with pytest.raises(SystemExit, match=r"different budget \(steps"):
        cli.main([*argv, "--steps", "9", "--resume", "--results-json", str(path)])

    note = "PARTIAL: seed 1's evaluation is missing"
    report_only = [
        *argv,
        "--resume",
        "--report-only",
        "--results-json",
        str(path),
        "--results",
        str(results_md),
    ]
    cli.main([*report_only, "--note", note])
    markdown = results_md.read_text()
    assert f"> {note}" in markdown
    again = next(
        line for line in markdown.splitlines() if "--report-only" in line and line.startswith("pfm-")
    )
    assert shlex.split(again)[-2:] == ["--note", note]  # kept by no record: the command carries it
    assert "--output-dir" not in again  # the record alone writes it
    cli.main(report_only)
    markdown = results_md.read_text()
    assert table_rows(markdown, "PointFlowMatch (points, CFM / clean chunk)")[0][1] == "50.0"
    assert table_rows(markdown, "CFM / clean chunk success (%), ours")[0][1:] == ["100.0"]
    assert "## Not run yet" not in markdown and "| trainings made at | abc1234 (1) |" in markdown
    assert "| CPU | The runs' CPU (2 cores) |" in markdown and "last run on 2026-01-01 00:00" in markdown
    assert "lerobot-eval --" not in markdown  # the commands are the record's
    assert json.loads(path.read_text()) == record  # --report-only wrote nothing but the report

    run_dir = tmp_path / "new_run"
    cli.main(
        [
            *argv,
            "--resume",
            "--results-json",
            str(path),
            "--output-dir",
            str(run_dir),
            "--results",
            str(results_md),
        ]
    )
    assert not (run_dir / "close_door" / "data").exists()  # no demos: nothing needed them
    assert records.load(run_dir / "results.json")["runs"] == record["runs"]
    assert records.load(path)["runs"] == record["runs"]
    assert table_rows(results_md.read_text(), "Random actions")[0][1] == "50.0"


def test_trainings_from_evaluates_an_earlier_runs_checkpoints_and_writes_nothing_there(tmp_path):
    """--trainings-from: more evaluation episodes without training again; same training budget only."""
    source, run_dir, results_md = tmp_path / "source", tmp_path / "eval50", tmp_path / "RESULTS.md"
    common = ["--budget", "ci", "--methods", "pfm_cfm", "--report-only", "--resume"]
    run_dir.mkdir()
    (run_dir / rundir.MANIFEST).write_text(json.dumps(settings_of("--budget", "ci").to_json()))
    with pytest.raises(SystemExit, match="not a pfm-benchmark run"):
        cli.main([*common, "--output-dir", str(run_dir), "--trainings-from", str(source)])
    source.mkdir()
    trained = settings_of("--budget", "ci", "--steps", "7").to_json()
    (source / rundir.MANIFEST).write_text(json.dumps(trained))
    with pytest.raises(SystemExit, match=r"another budget \(steps: 7 there, 3 here\)"):
        cli.main([*common, "--output-dir", str(run_dir), "--trainings-from", str(source)])

    # Same training budget, other evaluation: the source's missing demos, then its missing
    # training, are reported, never made.
    (source / rundir.MANIFEST).write_text(json.dumps(trained | {"steps": 3}))
    run_dir = tmp_path / "eval5"
    args = ["--budget", "ci", "--methods", "pfm_cfm", "--eval-episodes", "5", "--ks"]
    run = [*args, "--output-dir", str(run_dir), "--results", str(results_md), "--trainings-from", str(source)]
    cli.main(run)
    assert "- `../source/close_door/data (no demos in --trainings-from)`" in results_md.read_text()
    data = source / "close_door" / "data"
    (data / "meta" / "episodes").mkdir(parents=True)  # a finished recording
    (data / "meta" / "info.json").write_text("{}")
    (data / "meta" / "episodes" / "file-000.parquet").write_bytes(b"")
    before = sorted(p.relative_to(source) for p in source.rglob("*"))
    cli.main([*run, "--resume"])  # would it train?
    markdown = results_md.read_text()
    assert "- `../source/close_door/pfm_cfm/seed0/train (not trained in --trainings-from)`" in markdown
    assert f"the demos and checkpoints of `{source}`" in markdown and "| k sweep | none |" in markdown
    assert sorted(p.relative_to(source) for p in source.rglob("*")) == before  # nothing written there
    with pytest.raises(SystemExit, match="trainings_from"):  # the run dir is bound to its source
        cli.main([*args, "--resume", "--report-only", "--output-dir", str(run_dir)])


# ----------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_ci_budget_end_to_end_through_the_real_clis(tmp_path):
    results_md, runs = tmp_path / "docs" / "RESULTS.md", tmp_path / "runs"
    record = tmp_path / "docs" / "RESULTS.runs.json"
    argv = ["--budget", "ci", "--methods", "pfm_cfm", "diffusion_images", "random_actions", "--ks", "1", "2"]
    out = ["--results", str(results_md), "--results-json", str(record)]
    command, env = run_benchmark(tmp_path, [*argv, *out, "--output-dir", str(runs)])
    markdown = results_md.read_text()
    assert "CI-budget smoke run" in markdown
    (cfm,) = table_rows(markdown, "PointFlowMatch (points, CFM / clean chunk)")
    (diffusion,) = table_rows(markdown, "Diffusion Policy")
    for row in (cfm, diffusion):
        assert 0.0 <= float(row[1]) <= 100.0  # close_door, one seed: no spread
    assert len(table_rows(markdown, "CFM / clean chunk success (%), ours")[0]) == 3  # k = 1, 2
    for png in ("results_success.png", "results_k.png"):
        assert (results_md.parent / png).stat().st_size > 1000
    info = json.loads((runs / "close_door" / "data" / "meta" / "info.json").read_text())
    assert {"observation.pointcloud", "observation.images.front", "observation.state"} <= set(
        info["features"]
    )
    saved_record = records.load(runs / "results.json")
    # Every command is in the record, each path relative to the run directory.
    listed = [line.split()[0] for line in records.commands(saved_record)]
    assert listed.count("pfm-record") == 1 and listed.count("lerobot-train") == 2
    assert listed.count("lerobot-eval") == 4  # cfm: default, 1, 2; diffusion: default
    assert (
        str(tmp_path) not in (runs / "results.json").read_text() and str(tmp_path) not in record.read_text()
    )
    saved = saved_record["runs"]["close_door"]
    assert saved["pfm_cfm"]["0"]["train_command"].endswith("--output_dir=close_door/pfm_cfm/seed0/train")
    commit = (runs / "close_door" / "pfm_cfm" / "seed0" / "train.commit").read_text().strip()
    assert commit == (code_commit() or "unknown") and f"{commit} (2)" in markdown
    versions = software_versions()
    assert saved["pfm_cfm"]["0"]["train_software"] == versions == saved["pfm_cfm"]["0"]["k"]["2"]["software"]
    assert saved["random_actions"]["0"]["main"]["software"] == versions
    assert f"| trainings made with | {versions} (2) |" in markdown
    assert saved["diffusion_images"]["0"]["main"]["n_episodes"] == 2
    chance = saved["random_actions"]["0"]["main"]  # no training, no lerobot-eval: its own rollouts
    assert chance["n_episodes"] == 2 and chance["success"] in (0.0, 50.0, 100.0)
    assert all(saved[m]["0"]["main"]["latency_ms"] > 0 for m in ("pfm_cfm", "diffusion_images"))

    # Continued with --resume: every finished run is re-used, nothing is trained again.
    again = subprocess.run([*command, "--resume"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "training (" not in again.stdout and "every result recorded" in again.stdout
    assert records.load(record)["runs"] == records.load(runs / "results.json")["runs"]

    # The run directory is lost, the record kept: a new one re-uses every sub-run recorded complete
    # and trains again the one that is not (its earlier results are kept aside, not mixed in).
    kept = records.load(record)
    del kept["runs"]["close_door"]["pfm_cfm"]["0"]["k"]["2"]
    records.write(record, kept)
    lost = tmp_path / "runs_lost"
    resumed = subprocess.run(
        [*command[:-2], "--output-dir", str(lost), "--resume"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert resumed.stdout.count("training (") == 1 and "pfm_cfm / seed 0: training" in resumed.stdout
    assert "diffusion_images / seed 0: every result recorded" in resumed.stdout
    after = records.load(record)
    assert after["replaced"][0]["entry"] == kept["runs"]["close_door"]["pfm_cfm"]["0"]
    assert set(after["runs"]["close_door"]["pfm_cfm"]["0"]["k"]) == {"1", "2"}
    assert after["runs"]["close_door"]["diffusion_images"] == kept["runs"]["close_door"]["diffusion_images"]
    assert "## Replaced runs" in results_md.read_text()


@pytest.mark.slow
def test_a_stopped_training_resumes_from_its_last_checkpoint_to_the_uninterrupted_weights(tmp_path):
    """pfm-benchmark stopped (killed) during a training: --resume continues it from its last
    checkpoint with LeRobot's --resume instead of training again; on LeRobot 0.7, whose resume
    restores the data order too, the weights are those of the same training never stopped."""
    import os
    import signal
    import time

    import torch
    from safetensors.torch import load_file

    steps = 20  # a checkpoint every 2 steps (RESUME_CHECKPOINTS)
    runs = tmp_path / "runs"
    argv = [
        "--budget",
        "ci",
        "--methods",
        "pfm_cfm",
        "--ks",
        "--steps",
        str(steps),
        "--output-dir",
        str(runs),
    ]
    argv += ["--results", str(tmp_path / "RESULTS.md")]
    env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}
    sub = runs / "close_door" / "pfm_cfm" / "seed0"
    train = sub / "train"
    first = subprocess.Popen(
        [console_script("pfm-benchmark"), *argv],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # so that the kill stops lerobot-train too
    )
    deadline = time.monotonic() + 600
    while (rundir.trained_step(train) or 0) < 2 and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    stopped_at = rundir.trained_step(train)
    assert stopped_at is not None and 2 <= stopped_at < steps, stopped_at

    run_benchmark(tmp_path, [*argv, "--resume"])
    assert rundir.trained_to(train, steps) and not list(sub.glob("earlier-*"))  # not trained again
    entry = records.load(runs / "results.json")["runs"]["close_door"]["pfm_cfm"]["0"]
    assert entry["train_resumed_at"] == [stopped_at] and entry["main"]["n_episodes"] == 2
    first_command = (sub / "train.command.txt").read_text().strip()
    assert entry["train_command"] == commands.relative_paths(first_command, runs)
    assert "--resume=true" in (sub / f"train_resumed_{stopped_at:06d}.command.txt").read_text()
    assert entry["train_seconds"] > 0 and entry["train_commit"] == (code_commit() or "unknown")
    assert sorted(p.name for p in (train / "checkpoints").iterdir()) == [f"{steps:06d}", "last"]

    # The same command never stopped: the record's, run in the run directory (its paths are relative).
    again = tmp_path / "uninterrupted"
    original = shlex.split(entry["train_command"])
    original = [console_script(original[0]), *(a for a in original[1:] if not a.startswith("--output_dir="))]
    subprocess.run([*original, f"--output_dir={again}"], cwd=runs, env=env, check=True, capture_output=True)
    weights = [
        load_file(run / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
        for run in (train, again)
    ]
    assert weights[0].keys() == weights[1].keys()
    if compat.LINE == "0.7":
        for name in weights[0]:
            assert torch.equal(weights[0][name], weights[1][name]), name


@pytest.mark.slow
def test_metaworld_ci_budget_end_to_end_through_the_real_clis(tmp_path):
    pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")
    results_md, runs = tmp_path / "docs" / "RESULTS_metaworld.md", tmp_path / "runs"
    methods = ["pfm_cfm", "diffusion_images", "random_actions", "expert"]
    argv = ["--suite", "metaworld", "--budget", "ci", "--methods", *methods, "--ks", "1"]
    run_benchmark(tmp_path, [*argv, "--results", str(results_md), "--output-dir", str(runs)])
    markdown = results_md.read_text()
    assert markdown.startswith("# Results: Meta-World") and "CI-budget smoke run" in markdown
    for label in (
        "PointFlowMatch (points, CFM / clean chunk), final checkpoint",
        "Diffusion Policy (images",
        "Scripted",
    ):
        (row,) = table_rows(markdown, label)
        assert 0.0 <= float(row[1]) <= 100.0  # drawer-open-v3, one seed
    (dp3_stat,) = table_rows(markdown, "PointFlowMatch (points, CFM / clean chunk), DP3's statistic")
    assert 0.0 <= float(dp3_stat[1]) <= 100.0
    (published,) = table_rows(markdown, "DP3 (published")
    assert published[1:] == ["100 ± 0", "100.0"]
    data = runs / "drawer-open-v3" / "data"
    info = json.loads((data / "meta" / "info.json").read_text())
    assert info["features"]["action"]["names"] == ["dx", "dy", "dz", "gripper"]
    assert {"observation.pointcloud", "observation.images.corner2"} <= set(info["features"])
    assert json.loads((data / "meta" / "pfm_recording.json").read_text())["env"]["suite"] == "metaworld"
    saved_record = records.load(runs / "results.json")
    saved = saved_record["runs"]["drawer-open-v3"]
    cfm = saved["pfm_cfm"]["0"]
    assert set(cfm["k"]) == {"1"} and len(cfm["periodic"]) == 2  # the ci budget's periodic evaluations
    assert all(r["n_episodes"] == 1 for r in cfm["periodic"].values())
    cfm_dir = runs / "drawer-open-v3" / "pfm_cfm" / "seed0"
    main_eval = (cfm_dir / "eval.command.txt").read_text()
    assert "--env.video_episodes=5 " in main_eval and "--eval.batch_size=2 " in main_eval
    for command in cfm_dir.glob("periodic_*.command.txt"):
        assert "--env.video_episodes=1 " in command.read_text()
    for info_path in cfm_dir.glob("*/eval_info.json"):  # every video kept is listed, none black
        listed = json.loads(info_path.read_text())["overall"]["video_paths"]
        assert listed and all(Path(path).exists() for path in listed), info_path
    assert cfm["main"]["latency_ms"] > 0 and saved["diffusion_images"]["0"]["main"]["n_episodes"] == 2
    for rollout in ("random_actions", "expert"):  # no training, no lerobot-eval: their own rollouts
        assert saved[rollout]["0"]["main"]["n_episodes"] == 2
    listed = [line.split()[0] for line in records.commands(saved_record)]
    # cfm: default, k = 1 and its 2 periodic checkpoints; diffusion: default.
    assert listed.count("lerobot-train") == 2 and listed.count("lerobot-eval") == 5
