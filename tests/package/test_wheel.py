"""The plugin's wheel holds the plugin: no module of the benchmark harness (benchmarking/, a
distribution of its own), no pfm-benchmark console script."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_plugins_wheel_holds_no_harness_module(tmp_path):
    setuptools = pytest.importorskip("setuptools", reason="building the wheel offline needs setuptools")
    if int(setuptools.__version__.split(".")[0]) < 68:  # the build-system's requirement
        pytest.skip(f"setuptools {setuptools.__version__} is older than the build's >= 68")
    # A copy of the tree (the harness included), so that the build writes nothing into the repository.
    source = tmp_path / "source"
    skipped = shutil.ignore_patterns(
        ".git", ".venv", ".venvs", "outputs", "build", "*.egg-info", "__pycache__", "docs", "data"
    )
    shutil.copytree(ROOT, source, ignore=skipped)
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(source),
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path / "wheel"),
        ],
        capture_output=True,
        text=True,
    )
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    (wheel,) = (tmp_path / "wheel").glob("lerobot_policy_pointflowmatch-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert any(name.startswith("lerobot_pointflowmatch/policy/") for name in names)
    harness = [
        name
        for name in names
        if name.startswith(("pfm_benchmark/", "benchmarking/"))
        or "/benchmarking/" in name
        or name.endswith("scripts/benchmark.py")
    ]
    assert not harness, f"harness modules in the plugin's wheel: {harness}"
    (entry_points,) = [name for name in names if name.endswith(".dist-info/entry_points.txt")]
    scripts = zipfile.ZipFile(wheel).read(entry_points).decode()
    assert "pfm-record" in scripts and "pfm-benchmark" not in scripts
