"""Training objectives behind one small interface (:class:`FlowObjective`).

An objective knows how to turn clean action sequences into a regression loss for a
network, and how to draw action sequences from that network given a condition. Adding
an objective is one module that subclasses :class:`FlowObjective` and one entry in
:data:`OBJECTIVES`.
"""

from __future__ import annotations

from lerobot_pointflowmatch.flows.base import EE_LAYOUT, FlowObjective, OutputLayout, VelocityNet
from lerobot_pointflowmatch.flows.cfm import EuclideanCFM
from lerobot_pointflowmatch.flows.cfm_so3 import SO3CFM
from lerobot_pointflowmatch.flows.ddim import DDIM

OBJECTIVES: dict[str, type[FlowObjective]] = {"cfm": EuclideanCFM, "cfm_so3": SO3CFM, "ddim": DDIM}

__all__ = [
    "DDIM",
    "EE_LAYOUT",
    "OBJECTIVES",
    "EuclideanCFM",
    "FlowObjective",
    "OutputLayout",
    "SO3CFM",
    "VelocityNet",
]
