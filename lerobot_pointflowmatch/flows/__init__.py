"""Training objectives behind one small interface (:class:`FlowObjective`).

An objective knows how to turn clean action sequences into a regression loss for a
network, and how to draw action sequences from that network given a condition. Adding
an objective is one module that subclasses :class:`FlowObjective` and one entry in
:data:`OBJECTIVES`.
"""

from __future__ import annotations

from lerobot_pointflowmatch.flows.base import FlowObjective, VelocityNet
from lerobot_pointflowmatch.flows.cfm import EuclideanCFM

OBJECTIVES: dict[str, type[FlowObjective]] = {"cfm": EuclideanCFM}

__all__ = ["OBJECTIVES", "EuclideanCFM", "FlowObjective", "VelocityNet"]
