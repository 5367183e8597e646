"""The record of the runs: paths relative to the run directory, one order whatever order the runs
finished in, records of the older format converted when read, processes side by side."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from benchmark_helpers import settings_of

from pfm_benchmark import record as records
from pfm_benchmark.commands import relative_paths, shown

ABSOLUTE = re.compile(r"(?<![\w.~-])/(srv|work|tmp|home)/")


def old_record() -> dict:
    """A record as the harness wrote it before format 2: absolute paths; a copy first made under
    /srv/a/run_a, continued under /srv/b/run_b with another task; the commands listed again."""
    settings = settings_of("--suite", "metaworld", "--budget", "metaworld").to_json()

    def sub_run(run: str, task: str) -> dict:
        sub = f"{run}/{task}/pfm_cfm/seed0"
        return {
            "train_seconds": 60.0,
            "train_command": f"lerobot-train --dataset.root={run}/{task}/data --output_dir={sub}/train",
            "main": {
                "success": 90.0,
                "n_episodes": 50,
                "command": f"lerobot-eval --policy.path={sub}/train/checkpoints/last/pretrained_model "
                f"'--env.cloud.cameras=[corner2]' --output_dir={sub}/eval",
            },
            "periodic": {
                "600": {
                    "success": 80.0,
                    "n_episodes": 10,
                    "command": f"lerobot-eval --output_dir={sub}/p600",
                },
                "300": {
                    "success": 70.0,
                    "n_episodes": 10,
                    "command": f"lerobot-eval --output_dir={sub}/p300",
                },
            },
        }

    runs = {"basketball-v3": {"pfm_cfm": {"0": sub_run("/srv/b/run_b", "basketball-v3")}}}
    runs["drawer-open-v3"] = {"pfm_cfm": {"0": sub_run("/srv/a/run_a", "drawer-open-v3")}}
    runs["drawer-open-v3"]["expert"] = {"1": {"main": {"success": 100.0}}, "0": {"main": {"success": 100.0}}}
    demos = {
        task: {"command": f"pfm-record --task {task} --root {run}/{task}/data", "seconds": 30.0}
        for task, run in (("drawer-open-v3", "/srv/a/run_a"), ("basketball-v3", "/srv/b/run_b"))
    }
    return {
        "runs": runs,
        "demos": demos,
        "replaced": [
            {
                "task": "drawer-open-v3",
                "method": "pfm_cfm",
                "seed": "1",
                "entry": sub_run("/srv/a/run_a", "drawer-open-v3"),
            }
        ],
        "settings": settings,
        "machine": {"cpu": "AMD EPYC", "cores": 2},
        "run_commits": {"abc1234": 2},
        "invocation": "pfm-benchmark --suite metaworld --results /srv/b/run_b/RESULTS_partial.md --seeds 0",
        "commands": ["pfm-record --root /srv/a/run_a/drawer-open-v3/data"],
        "failures": [
            "lerobot-train failed (exit 1); see /srv/b/run_b/basketball-v3/pfm_cfm/seed1/train.log."
        ],
        "missing": ["/srv/b/run_b/basketball-v3/pfm_cfm/seed1/eval"],
        "results_json": "/srv/repo/docs/runs/metaworld.json",
        "output_dir": "/srv/b/run_b",
    }


def test_a_record_of_the_older_format_is_read_with_paths_relative_to_its_run_directories(tmp_path):
    path = tmp_path / "metaworld.json"
    path.write_text(json.dumps(old_record()))
    before = path.read_text()
    record = records.load(path)
    assert path.read_text() == before  # reading converts in memory only
    text = json.dumps(record)
    assert not ABSOLUTE.search(text), ABSOLUTE.search(text)
    assert record["format"] == 2
    for key in records.DERIVED:  # what the runs say, or one machine's folders
        assert key not in record
    # Each sub-run's paths relative to the run directory it ran in (two of them here).
    drawer = record["runs"]["drawer-open-v3"]["pfm_cfm"]["0"]
    assert drawer["train_command"] == (
        "lerobot-train --dataset.root=drawer-open-v3/data --output_dir=drawer-open-v3/pfm_cfm/seed0/train"
    )
    assert "'--env.cloud.cameras=[corner2]'" in drawer["main"]["command"]  # the rest as it was
    basketball = record["runs"]["basketball-v3"]["pfm_cfm"]["0"]
    assert basketball["main"]["command"].startswith(
        "lerobot-eval --policy.path=basketball-v3/pfm_cfm/seed0/train/checkpoints/last/pretrained_model"
    )
    assert record["demos"]["basketball-v3"]["command"].endswith("--root basketball-v3/data")
    assert record["replaced"][0]["entry"]["train_command"].endswith(
        "--output_dir=drawer-open-v3/pfm_cfm/seed0/train"
    )
    # The top level relative to the record's run directory (its output_dir).
    assert record["invocation"] == "pfm-benchmark --suite metaworld --results RESULTS_partial.md --seeds 0"
    assert record["missing"] == ["basketball-v3/pfm_cfm/seed1/eval"]
    assert record["failures"] == ["lerobot-train failed (exit 1); see basketball-v3/pfm_cfm/seed1/train.log."]
    # In the suite's order (drawer-open is a benchmark task, basketball is not), seeds and steps by number.
    assert list(record["runs"]) == ["drawer-open-v3", "basketball-v3"]
    assert list(record["runs"]["drawer-open-v3"]) == ["pfm_cfm", "expert"]
    assert list(record["runs"]["drawer-open-v3"]["expert"]) == ["0", "1"]
    assert list(drawer["periodic"]) == ["300", "600"]
    assert records.upgrade(record) == record  # once converted, left alone

    # Written back in format 2; read again, the same.
    records.write(path, record)
    assert records.load(path) == record and json.loads(path.read_text())["format"] == 2


def test_a_run_directory_is_inferred_where_the_older_record_does_not_name_it():
    old = old_record()
    del old["output_dir"]
    k1 = "lerobot-eval --output_dir=/srv/a/run_a/drawer-open-v3/pfm_cfm/seed0/eval_k1"
    old["runs"]["drawer-open-v3"]["pfm_cfm"]["0"]["k"] = {"1": {"success": 1.0, "command": k1}}
    record = records.upgrade(old)
    # Most sub-runs ran in /srv/a/run_a: the invocation's report is relative to it.
    assert (
        record["invocation"]
        == "pfm-benchmark --suite metaworld --results ../../b/run_b/RESULTS_partial.md --seeds 0"
    )
    assert not ABSOLUTE.search(json.dumps(record))


def test_the_record_is_written_in_one_order_whatever_order_the_runs_finished_in(tmp_path):
    settings = settings_of("--budget", "cpu").to_json()
    entry = {
        "main": {"success": 50.0},
        "k": {"16": {"success": 1.0}, "2": {"success": 2.0}},
        "train_seconds": 3.0,
    }
    one = {"settings": settings, "runs": {}, "demos": {}}
    two = {"settings": settings, "runs": {}, "demos": {}}
    cells = [
        (t, m, s)
        for t in ("open_box", "open_drawer")
        for m in ("random_actions", "pfm_cfm")
        for s in ("10", "2")
    ]
    for task, method, seed in cells:
        one["runs"].setdefault(task, {}).setdefault(method, {})[seed] = dict(entry)
    for task, method, seed in reversed(cells):
        two["runs"].setdefault(task, {}).setdefault(method, {})[seed] = dict(reversed(list(entry.items())))
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    records.write(a, one)
    records.write(b, two)
    assert a.read_text() == b.read_text()
    written = json.loads(a.read_text())
    assert list(written["runs"]) == ["open_drawer", "open_box"]  # the suite's benchmark order
    assert list(written["runs"]["open_box"]) == ["pfm_cfm", "random_actions"]  # METHODS' order
    assert list(written["runs"]["open_box"]["pfm_cfm"]) == ["2", "10"]
    assert list(written["runs"]["open_box"]["pfm_cfm"]["2"]) == ["train_seconds", "main", "k"]
    assert list(written["runs"]["open_box"]["pfm_cfm"]["2"]["k"]) == ["2", "16"]


def test_commands_are_written_with_paths_relative_to_the_run_directory(tmp_path, monkeypatch):
    run_dir = tmp_path / "runs"
    command = [
        "/venv/bin/lerobot-train",
        f"--dataset.root={run_dir}/close_door/data",
        "--dataset.repo_id=local/pfm_close_door",
        f"--output_dir={run_dir}/close_door/pfm_cfm/seed0/train",
        "--policy.action_layout=xyz:3, rot6d, gripper*1",
    ]
    assert shown(command, run_dir) == (
        "lerobot-train --dataset.root=close_door/data --dataset.repo_id=local/pfm_close_door "
        "--output_dir=close_door/pfm_cfm/seed0/train '--policy.action_layout=xyz:3, rot6d, gripper*1'"
    )
    # A run directory given relative to the working directory; --trainings-from's paths outside it.
    monkeypatch.chdir(tmp_path)
    text = "pfm-record --root runs/open_box/data --repo-id local/pfm_open_box"
    assert (
        relative_paths(text, Path("runs")) == "pfm-record --root open_box/data --repo-id local/pfm_open_box"
    )
    assert relative_paths(f"lerobot-eval --policy.path={tmp_path}/source/x", Path("runs")) == (
        "lerobot-eval --policy.path=../source/x"
    )
    sentence = f"pfm-record failed (exit 1); see {run_dir}/open_box/record.log"
    assert (
        relative_paths(sentence, run_dir, command=False)
        == "pfm-record failed (exit 1); see open_box/record.log"
    )


def test_processes_writing_one_record_keep_each_others_runs(tmp_path):
    """Two pfm-benchmark processes in one --output-dir (one per seed): each save writes back the
    sub-runs that process touched and keeps the other's, even the ones it loaded earlier."""
    path = tmp_path / "results.json"
    first = {
        "runs": {"close_door": {"pfm_cfm": {"0": {"main": {"success": 10.0, "latency_ms": float("nan")}}}}}
    }
    first["demos"] = {}
    records.save(path, first, {("close_door", "pfm_cfm", "0")}, set())
    second = records.load(path)  # the second process starts, sees seed 0's first result
    second["runs"]["close_door"]["pfm_cfm"]["1"] = {"main": {"success": 30.0}}
    first["runs"]["close_door"]["pfm_cfm"]["0"]["k"] = {"1": {"success": 20.0}}
    first["demos"]["close_door"] = {"command": "pfm-record --task close_door", "seconds": 5.0}
    records.save(path, first, {("close_door", "pfm_cfm", "0")}, {"close_door"})
    records.save(path, second, {("close_door", "pfm_cfm", "1")}, set())  # its seed 0 is stale
    saved = records.load(path)
    assert saved["runs"]["close_door"]["pfm_cfm"]["0"]["k"] == {"1": {"success": 20.0}}
    assert saved["runs"]["close_door"]["pfm_cfm"]["1"]["main"]["success"] == 30.0
    assert saved["demos"]["close_door"]["seconds"] == 5.0
    assert (
        "NaN" not in path.read_text()
        and saved["runs"]["close_door"]["pfm_cfm"]["0"]["main"]["latency_ms"] is None
    )
    assert records.cli_minutes(saved) == 5.0 / 60  # results without a command: no CLI
    assert records.commands(saved) == ["pfm-record --task close_door"]
    # A copy of the record (--results-json) merged into a run directory's keeps its replaced runs
    # and, where the run directory's has none, its top level (the runs' machine).
    old = {"task": "close_door", "method": "pfm_cfm", "seed": "2", "entry": {}}
    merged = records.merge({"runs": {}}, saved | {"replaced": [old], "machine": {"cpu": "x"}})
    assert (
        merged["replaced"] == [old] and merged["runs"] == saved["runs"] and merged["machine"] == {"cpu": "x"}
    )
    path.write_text("[1, 2]")
    with pytest.raises(SystemExit, match="not a pfm-benchmark record"):
        records.load(path)


def test_a_run_record_saves_each_change_to_the_run_directory_and_its_copy(tmp_path):
    copy = tmp_path / "docs" / "run.json"
    copy.parent.mkdir()
    records.write(
        copy, {"runs": {"close_door": {"expert": {"0": {"main": {"success": 100.0}}}}}, "demos": {}}
    )
    record = records.RunRecord(tmp_path / "run", copy)
    (tmp_path / "run").mkdir()
    assert record.entry("close_door", "expert", 0) == {"main": {"success": 100.0}}
    record.put("close_door", "pfm_cfm", 0, {"main": {"success": 40.0}})
    record.set_aside("close_door", "pfm_cfm", 0, "it came from a training stopped at step 3 of 10")
    for path in (tmp_path / "run" / "results.json", copy):
        saved = records.load(path)
        assert saved["runs"]["close_door"]["expert"]["0"]["main"]["success"] == 100.0  # from the copy
        assert saved["runs"]["close_door"]["pfm_cfm"]["0"] == {}
        assert saved["replaced"] == [
            {
                "task": "close_door",
                "method": "pfm_cfm",
                "seed": "0",
                "entry": {"main": {"success": 40.0}},
                "why": "it came from a training stopped at step 3 of 10",
            }
        ]
    reading = records.RunRecord(tmp_path / "elsewhere", copy, writable=False)
    reading.put("close_door", "pfm_cfm", 1, {"main": {"success": 1.0}})
    assert (
        not (tmp_path / "elsewhere").exists()
        and "1" not in records.load(copy)["runs"]["close_door"]["pfm_cfm"]
    )


def test_each_training_records_the_commit_and_the_software_that_made_it():
    """A resumed run can span code changes and venvs: the record counts which commit and which
    software stack made which trainings and evaluations (unknown / unrecorded: before they were noted)."""
    from pfm_benchmark.provenance import code_commit, software_versions

    runs = {"close_door": {"pfm_cfm": {}, "random_actions": {}}}
    runs["close_door"]["pfm_cfm"]["0"] = {
        "train_seconds": 1.0,
        "train_commit": "abc1234",
        "train_software": "mujoco 4.2.0",
        "main": {"success": 1.0, "software": "mujoco 4.2.0"},
        "k": {"1": {"success": 2.0}},
    }
    runs["close_door"]["pfm_cfm"]["1"] = {"train_seconds": 1.0, "main": {"success": 1.0}}
    runs["close_door"]["random_actions"]["0"] = {"main": {"success": 0.0}}  # no training
    record = {"runs": runs}
    assert records.training_commits(record) == {"abc1234": 1, "unknown": 1}
    counts = records.software_counts(record)
    assert counts["trainings"] == {"mujoco 4.2.0": 1, "unrecorded": 1}
    assert counts["evaluations"] == {"mujoco 4.2.0": 1, "unrecorded": 3}
    assert (code_commit() or "").split("+")[0].isalnum()  # this checkout's, when in git
    versions = software_versions()
    assert versions.startswith("python 3.") and ", torch " in versions and ", mujoco " in versions
