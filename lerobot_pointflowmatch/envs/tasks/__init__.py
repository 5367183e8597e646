"""The task registry: name -> ``module:Class``, imported on first use (so reading the names
does not load MuJoCo)."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lerobot_pointflowmatch.envs.tasks.base import Task

# The point cloud keeps only points this far above the table top. The table is a fixed plane
# that says nothing about the task, and it is most of what the cameras see: at 256 points it
# took 83 % of the unplug_charger cloud, leaving 2 points on the charger. Kept here, not in
# base.py, so the env config and pfm-record can read it without loading MuJoCo.
TABLE_CLEARANCE = 0.005  # metres

TASKS: dict[str, str] = {
    "open_drawer": "lerobot_pointflowmatch.envs.tasks.open_drawer:OpenDrawer",
    "unplug_charger": "lerobot_pointflowmatch.envs.tasks.unplug_charger:UnplugCharger",
    "close_door": "lerobot_pointflowmatch.envs.tasks.close_door:CloseDoor",
    "open_box": "lerobot_pointflowmatch.envs.tasks.open_box:OpenBox",
}


def check_task(name: str) -> str:
    """``name`` if it is a known task, else a ValueError that lists the known ones."""
    if name not in TASKS:
        raise ValueError(f"Unknown task {name!r}; choose one of {sorted(TASKS)}.")
    return name


def make_task(name: str) -> Task:
    """A new instance of the task called ``name``."""
    module, cls = TASKS[check_task(name)].split(":")
    return getattr(importlib.import_module(module), cls)()
