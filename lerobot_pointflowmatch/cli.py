"""Helpers the console scripts share (``pfm-quickstart``, ``pfm-benchmark``) and the tests use:
finding a console script of this environment, the environment LeRobot's CLIs run in, running a
CLI with its whole output in a log while printing the lines worth showing."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from datetime import datetime
from pathlib import Path

EVAL_SEED = 100_000  # lerobot-eval resets episode i with EVAL_SEED + i; the demos use 0, 1, ...


def console_script(name: str) -> str:
    """A console script of this interpreter's environment (it may not be on PATH)."""
    beside = Path(sys.executable).with_name(name)
    found = str(beside) if beside.exists() else shutil.which(name)
    if not found:
        raise SystemExit(f"{name} not found: is lerobot installed in this environment?")
    return found


def step(message: str) -> None:
    print(f"[{datetime.now():%H:%M:%S}] {message}", flush=True)


def cli_env(threads: int) -> dict[str, str]:
    """The environment of the LeRobot CLIs we run: offline, unbuffered, ``threads`` torch threads."""
    # Faster chunk queries, same samples (data/column_queries.py); PFM_FAST_DATASET=0 turns it off.
    # Mesa's llvmpipe rasterizing in the calling thread: the same depths, 1.3 to 1.6x faster
    # renders on a busy CPU (benchmarks/bench_render_threads.py); a user's setting wins.
    return (
        {"PFM_FAST_DATASET": "1", "LP_NUM_THREADS": "0"}
        | dict(os.environ)
        | {
            "HF_HUB_OFFLINE": "1",
            "WANDB_MODE": "disabled",
            "PYTHONUNBUFFERED": "1",
            "OMP_NUM_THREADS": str(threads),
        }
    )


def run_streaming(command: list[str], log_path: Path, env: dict, show) -> None:
    """Run ``command``, write all its output to ``log_path``, print the lines ``show`` picks."""
    with open(log_path, "w") as log:
        log.write(" ".join(command) + "\n")
        process = subprocess.Popen(
            command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for line in process.stdout:
            log.write(line)
            log.flush()
            shown = show(line)
            if shown:
                print("    " + shown, flush=True)
        if process.wait() != 0:
            raise SystemExit(f"{Path(command[0]).name} failed (exit {process.returncode}); see {log_path}")


def train_progress(line: str) -> str | None:
    if " step:" in line:  # lerobot-train's periodic log line, after a tqdm fragment
        return line[line.index(" step:") + 1 :].strip()
    return line.strip() if "Error" in line else None


def eval_progress(line: str) -> str | None:
    return line.strip() if "Error" in line else None
