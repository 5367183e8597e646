"""What the harness's tests share: settings from a command line, a made-up record, the rows of a
markdown table, and the pfm-benchmark CLI run as a user runs it."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from lerobot_pointflowmatch.cli import console_script
from pfm_benchmark import cli
from pfm_benchmark.budgets import METHODS
from pfm_benchmark.settings import Settings, resolve

TASKS = ["close_door", "open_box"]
REPOSITORY = Path(__file__).resolve().parents[2]


def settings_of(*argv: str) -> Settings:
    """The settings ``pfm-benchmark argv`` runs with."""
    return resolve(cli.build_parser().parse_args(list(argv)))


def fake_results() -> dict:
    """A record of two tasks, two seeds, every method; every PointFlowMatch method with a k sweep
    1, 2, 4; with the invocation's fields (settings, machine, ...)."""
    runs = {}
    for t, task in enumerate(TASKS):
        for method in METHODS.values():
            for seed in (0, 1):
                success = 10.0 * (t + 1) + 20.0 * seed
                evaluation = {"success": success, "n_episodes": 10, "latency_ms": 5.0, "eval_seconds": 9.0}
                entry = {"train_seconds": 60.0, "main": evaluation | {"num_inference_steps": 10}}
                if method.k_sweep:
                    entry["k"] = {
                        str(k): evaluation | {"success": 10.0 * k, "latency_ms": 2.0 * k + seed}
                        for k in (1, 2, 4)
                    }
                runs.setdefault(task, {}).setdefault(method.name, {})[str(seed)] = entry
    settings = settings_of("--budget", "cpu").to_json() | {"tasks": TASKS, "seeds": [0, 1], "ks": [1, 2, 4]}
    machine = {
        "cpu": "Test CPU",
        "cores": 2,
        "gpu": None,
        "device": "cpu",
        "python": "3.11",
        "torch": "2.10",
        "lerobot": "0.4.4",
        "platform": "Linux",
        "commit": "abc1234",
    }
    return {
        "format": 2,
        "settings": settings,
        "machine": machine,
        "runs": runs,
        "invocation": "pfm-benchmark --budget cpu",
        "date": "2026-01-01 00:00",
        "total_minutes": 12.0,
        "failures": [],
        "skipped": [],
    }


def table_rows(markdown: str, first_cell: str) -> list[list[str]]:
    """The cells of the table rows of ``markdown`` whose first cell starts with ``first_cell``."""
    return [
        [c.strip() for c in line.strip("|").split("|")]
        for line in markdown.splitlines()
        if line.startswith(f"| {first_cell}")
    ]


def run_benchmark(cwd: Path, argv: list[str]) -> tuple[list[str], dict]:
    """Run the pfm-benchmark CLI (offline, one thread); (its command, its environment)."""
    env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"}
    command = [console_script("pfm-benchmark"), *argv]
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    assert result.returncode == 0, f"pfm-benchmark failed:\n{result.stdout[-6000:]}\n{result.stderr[-6000:]}"
    return command, env
