"""What a run's numbers depend on besides the settings: the code's commit, the software stack
and the machine."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

# The simulators' physics and the learning stack.
SOFTWARE_PACKAGES = ("torch", "lerobot", "mujoco", "metaworld")
# The code whose commit a run names: the repository of the plugin and of this harness.
REPOSITORY = Path(__file__).resolve().parents[2]


def code_commit() -> str | None:
    """The repository's git commit, ``+changes`` when its tracked files differ from it; None
    outside git.

    Asked anew for every run, not cached: one benchmark process can outlive a commit.
    """
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=REPOSITORY,
            check=True,
        ).stdout.strip()
        changed = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                "lerobot_pointflowmatch",
                "benchmarking",
            ],
            capture_output=True,
            text=True,
            cwd=REPOSITORY,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+changes" if changed else "")


def software_versions() -> str:
    """This venv's versions of :data:`SOFTWARE_PACKAGES` (the CLIs run in it), e.g.
    ``"python 3.12.1, torch 2.14.1, lerobot 0.7.1, mujoco 4.2.0, metaworld 3.0.0"``; a package not
    installed is left out."""
    from importlib.metadata import PackageNotFoundError, version

    found = [f"python {platform.python_version()}"]
    for name in SOFTWARE_PACKAGES:
        try:
            found.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            pass
    return ", ".join(found)


def machine_info(device: str) -> dict:
    import lerobot
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "gpu": gpu,
        "device": device,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lerobot": getattr(lerobot, "__version__", "?"),
        "software": software_versions(),
        "platform": platform.platform(),
        "commit": code_commit(),
    }
