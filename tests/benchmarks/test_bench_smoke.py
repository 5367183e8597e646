"""Smoke tests of benchmarks/bench_latency.py, bench_scaling.py, bench_gpu.py, bench_training.py and
bench_depth_noise.py: each runs its ``--quick`` mode (the last: one scene) in a subprocess (this
interpreter, offline, from a temporary directory) and the printed table and the ``--json`` record
are checked: the expected rows, positive finite times, and no part of a call's time above its
total.

The checkers are plain functions, tested on doctored output too, so that a missing row, a
part above the total or a non-finite time is shown to fail them.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
PARTS = ("pre", "encoder", "unet", "post", "overhead")  # bench_latency's breakdown, summing to the total
LATENCY_CONFIGS = ("pfm_metaworld_k1", "diffusion_dp3")


def run_script(script: str, args: list[str], cwd: Path, timeout: float = 240) -> str:
    """Run ``benchmarks/<script>`` with ``args``; its stdout. Fails the test with the output's
    tail when the script exits non-zero."""
    env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}
    result = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert result.returncode == 0, (
        f"{script} exited {result.returncode}:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    )
    return result.stdout


def table_rows(stdout: str, first_header: str) -> dict[str, list[str]]:
    """The markdown table whose header row starts with ``| first_header |``: {first cell: cells}."""
    lines = stdout.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(f"| {first_header} |")]
    assert starts, f"no table with a '{first_header}' column in:\n{stdout}"
    rows = {}
    for line in lines[starts[0] + 2 :]:  # past the header and the |---| line
        if not line.startswith("|"):
            break
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        rows[cells[0]] = cells
    return rows


def check_table(stdout: str, expected: list[str]) -> None:
    """bench_latency's table has exactly the ``expected`` rows (config names), numbers in them."""
    rows = table_rows(stdout, "config")
    assert list(rows) == expected, f"table rows {list(rows)}, expected {expected}"
    for name, cells in rows.items():
        numbers = [float(c.rstrip("*")) for c in cells[3:]]
        assert all(math.isfinite(n) and n >= 0 for n in numbers), f"{name}: {cells}"


def check_latency_rows(rows: list[dict[str, Any]], expected: list[tuple[str, int]]) -> None:
    """bench_latency's JSON rows: one per expected (config, threads), in order, each with positive
    finite times (overhead: >= 0), no part's median above the total's, the parts' means adding up to
    the total's, and U-Net per step = U-Net / k."""
    assert [(row["config"], row["threads"]) for row in rows] == expected
    for row in rows:
        ms, name = row["ms"], row["config"]
        assert row["calls"] >= 1 and row["warmup"] >= 1 and row["k"] >= 1, name
        assert set(ms) == {"total", "unet_per_step", *PARTS}, name
        for part, stats in ms.items():
            for stat in ("median", "p90", "mean"):
                value = stats[stat]
                low_ok = value >= 0 if part == "overhead" else value > 0
                assert math.isfinite(value) and low_ok, f"{name}: {part} {stat} = {value}"
        for part in PARTS:
            assert ms[part]["median"] <= ms["total"]["median"] * (1 + 1e-9), f"{name}: {part} above the total"
        assert ms["total"]["median"] <= ms["total"]["p90"] * (1 + 1e-9), name
        parts_mean = sum(ms[part]["mean"] for part in PARTS)
        assert math.isclose(parts_mean, ms["total"]["mean"], rel_tol=1e-6), f"{name}: the parts do not add up"
        assert math.isclose(ms["unet_per_step"]["median"] * row["k"], ms["unet"]["median"], rel_tol=1e-9)


def check_environment(record: dict[str, Any]) -> None:
    """The record says what it was measured with."""
    for key in ("command", "torch", "lerobot", "cpu", "threads"):
        assert record.get(key), f"the record has no '{key}'"


# ----------------------------------------------------------------------------- the scripts
def test_bench_latency_quick(tmp_path: Path) -> None:
    out = tmp_path / "latency.json"
    args = ["--quick", "--configs", *LATENCY_CONFIGS, "--threads", "1", "--json", str(out)]
    stdout = run_script("bench_latency.py", args, tmp_path)
    check_table(stdout, list(LATENCY_CONFIGS))
    record = json.loads(out.read_text())
    check_environment(record)
    assert record["threads"] == [1] and "bench_latency.py --quick" in record["command"]
    check_latency_rows(record["rows"], [(name, 1) for name in LATENCY_CONFIGS])
    pfm, diffusion = record["rows"]
    # The presets: the Meta-World chunking at its default k, DP3-like diffusion with 10 DDIM steps.
    assert (pfm["horizon"], pfm["n_obs_steps"], pfm["n_action_steps"], pfm["k"]) == (4, 2, 3, 1)
    assert pfm["input"] == "512 points"
    assert (diffusion["horizon"], diffusion["n_obs_steps"], diffusion["n_action_steps"]) == (4, 2, 3)
    assert diffusion["k"] == 10 and diffusion["policy"] == "diffusion"
    assert all((row["calls"], row["warmup"], row["time_capped"]) == (3, 2, False) for row in record["rows"])


def test_bench_scaling_quick(tmp_path: Path) -> None:
    """Every axis value a row; calls where a robot makes them (not the batch axis); the plot."""
    out, png = tmp_path / "scaling.json", tmp_path / "scaling.png"
    stdout = run_script(
        "bench_scaling.py", ["--quick", "--threads", "1", "--json", str(out), "--plot", str(png)], tmp_path
    )
    record = json.loads(out.read_text())
    check_environment(record)
    rows = record["rows"]
    assert [(r["axis"], r["value"]) for r in rows] == [
        ("points", 32), ("points", 64), ("horizon", 4), ("horizon", 8), ("batch", 2), ("batch", 4)
    ]  # fmt: skip
    for row in rows:
        assert math.isfinite(row["train_step_ms"]) and row["train_step_ms"] > 0, row
        assert ("call_ms" in row) == (row["axis"] != "batch"), row
        if "call_ms" in row:
            call = row["call_ms"]
            assert 0 < call["encoder"] <= call["total"] and 0 < call["unet"] <= call["total"], row
    assert len(table_rows(stdout, "axis")) == 3  # the table's first column: one row per axis name
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_gpu_quick_on_cpu(tmp_path: Path) -> None:
    pycache = BENCHMARKS / "__pycache__"
    had_pycache = pycache.exists()
    out = tmp_path / "gpu.json"
    stdout = run_script(
        "bench_gpu.py", ["--device", "cpu", "--quick", "--threads", "1", "--json", str(out)], tmp_path
    )
    assert had_pycache or not pycache.exists(), "importing bench_latency wrote benchmarks/__pycache__"
    for section in ("(a) training", "(b) one-call latency", "(c) point-cloud steps"):
        assert section in stdout, f"no '{section}' section in:\n{stdout}"
    check_table(stdout, ["pfm_paper_k1", "pfm_paper_k2"])
    assert list(table_rows(stdout, "cameras")) == ["1", "2"]

    record = json.loads(out.read_text())
    check_environment(record)
    assert record["device"] == "cpu" and record["quick"] is True
    train = record["training"]
    assert train["batch"] == 2 and train["steps"] >= 1
    assert all(math.isfinite(train[k]) and train[k] > 0 for k in ("steps_per_s", "ms_per_step", "params_m"))
    assert math.isclose(
        train["steps_per_s"] * train["ms_per_step"] / 1e3, 1, rel_tol=0.5
    )  # a mean vs a median
    check_latency_rows(record["latency"], [("pfm_paper_k1", 1), ("pfm_paper_k2", 1)])
    cloud = record["pointcloud"]
    assert [row["cameras"] for row in cloud["rows"]] == [1, 2]
    has_open3d = importlib.util.find_spec("open3d") is not None
    assert (cloud["open3d"] is not None) == has_open3d
    for row in cloud["rows"]:
        assert 0 < row["after_crop_voxel"] <= row["raw_points"], row
        timed = ["ours_ms_frame", "ours_ms_batch"] + (
            ["open3d_ms_frame", "open3d_ms_batch"] if has_open3d else []
        )
        assert all(math.isfinite(row[k]) and row[k] > 0 for k in timed), row


@pytest.mark.slow  # two short lerobot-train runs
def test_bench_training_quick(tmp_path: Path) -> None:
    """Each row a real lerobot-train run whose timed parts make up its step."""
    out = tmp_path / "training.json"
    names = ["pfm_cpu", "diffusion_image"]
    stdout = run_script(
        "bench_training.py", ["--quick", "--rows", *names, "--json", str(out)], tmp_path, timeout=600
    )
    assert list(table_rows(stdout, "row")) == names
    record = json.loads(out.read_text())
    check_environment(record)
    for name in names:
        row = record["rows"][name]
        assert row["batch"] == 32 and row["steps"] == 4, row
        assert all(math.isfinite(v) and v >= 0 for v in row["median_ms"].values()), row
        assert row["median_ms"]["forward"] > 0 and row["median_ms"]["backward"] > 0, row
        assert math.isclose(sum(row["share"].values()), 1.0, rel_tol=1e-9), row
        assert math.isclose(row["samples_per_s"] * row["step_ms"] / 1e3, row["batch"], rel_tol=1e-9)


@pytest.mark.slow  # renders the robot's four cameras at two noise levels
def test_bench_depth_noise_one_scene(tmp_path: Path) -> None:
    """Every (processing, level) row; the exact depth measured against itself has no stray point
    and, cropped only, covers all of the exact crop."""
    from lerobot_pointflowmatch import compat

    if compat.LINE != "0.7":
        pytest.skip("the simulated robot needs LeRobot 0.7")
    out = tmp_path / "clouds.json"
    flags = ["--scenes", "1", "--ticks", "0", "--levels", "low", "--json", str(out)]
    run_script("bench_depth_noise.py", flags, tmp_path)
    rows = json.loads(out.read_text())["rows"]
    assert [(r["processing"].split(" (")[0], r["level"]) for r in rows[:2]] == [
        ("crop", "none"),
        ("crop", "low"),
    ]
    assert len(rows) == 2 * len({r["processing"] for r in rows}) >= 12 and {r["level"] for r in rows} == {
        "none",
        "low",
    }
    for row in rows:
        assert all(0 <= row[k] <= 1 for k in ("stray_kept", "stray_random", "stray_sampled", "exact_covered"))
        assert row["points_kept"] > 256, row
        if row["level"] == "none":
            assert row["stray_kept"] == row["stray_sampled"] == 0.0, row
    assert rows[0]["exact_covered"] == 1.0 and rows[0]["median_mm"] == 0.0


# ----------------------------------------------------------------------------- the checkers fail
# A table as bench_latency prints it (trimmed columns would do as well: the checker reads the cells).
TABLE = "\n".join(
    [
        "intro",
        "",
        "| config | policy | input | k | threads | calls | params (M) | total median ms | total p90 ms "
        "| pre ms | encoder ms | U-Net ms (all k) | U-Net ms/step | post ms | overhead ms |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        "| pfm_metaworld_k1 | pointflowmatch | 512 points | 1 | 1 | 3 | 1.42 | 6.9 | 7.0 | 0.2 | 1.9 | 4.2 "
        "| 4.2 | 0.2 | 0.4 |",
        "| diffusion_dp3 | diffusion | image 96px | 10 | 1 | 3 | 12.65 | 65.8 | 78.1 | 0.15 | 27.4 | 36.5 "
        "| 3.65 | 0.13 | 1.6 |",
        "",
    ]
)


def good_row(name: str = "pfm_metaworld_k1") -> dict[str, Any]:
    parts = {"pre": 0.2, "encoder": 1.9, "unet": 4.2, "post": 0.2, "overhead": 0.4}
    ms = {part: {"median": v, "p90": v * 1.1, "mean": v} for part, v in parts.items()}
    total = sum(parts.values())
    ms["total"] = {"median": total, "p90": total * 1.1, "mean": total}
    ms["unet_per_step"] = dict(ms["unet"])
    return {"config": name, "threads": 1, "calls": 3, "warmup": 2, "k": 1, "ms": ms}


def test_checkers_accept_good_output() -> None:
    check_table(TABLE, list(LATENCY_CONFIGS))
    check_latency_rows([good_row()], [("pfm_metaworld_k1", 1)])


def test_checkers_refuse_a_missing_row() -> None:
    without = "\n".join(line for line in TABLE.splitlines() if "diffusion_dp3" not in line)
    with pytest.raises(AssertionError, match="table rows"):
        check_table(without, list(LATENCY_CONFIGS))
    with pytest.raises(AssertionError):
        check_latency_rows([good_row()], [("pfm_metaworld_k1", 1), ("diffusion_dp3", 1)])
    with pytest.raises(AssertionError, match="no table"):
        check_table("no table here", list(LATENCY_CONFIGS))


@pytest.mark.parametrize(
    ("part", "stat", "value", "message"),
    [
        ("encoder", "median", 100.0, "above the total"),
        ("unet", "mean", 100.0, "do not add up"),
        ("pre", "median", float("nan"), "pre median"),
        ("post", "p90", 0.0, "post p90"),
        ("total", "mean", float("inf"), "total mean"),
    ],
)
def test_checkers_refuse_bad_numbers(part: str, stat: str, value: float, message: str) -> None:
    row = copy.deepcopy(good_row())
    row["ms"][part][stat] = value
    with pytest.raises(AssertionError, match=message):
        check_latency_rows([row], [("pfm_metaworld_k1", 1)])
