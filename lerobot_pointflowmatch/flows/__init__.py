"""Training objectives behind one small interface (:class:`FlowObjective`), each with its own
config (:class:`ObjectiveConfig`), built from probability paths (:mod:`.paths`) and solvers
(:mod:`.solvers`).

Adding an objective is one module with a registered config and the objective it builds, and one
import line below; ``--policy.objective.type=<name>``, :func:`objectives_table` (README's
table) and ``pfm-benchmark``'s methods then know it.
"""

from __future__ import annotations

import dataclasses

from lerobot_pointflowmatch.flows import cfm, cfm_so3, ddim  # noqa: F401  (register the objectives)
from lerobot_pointflowmatch.flows.base import Draw, FlowObjective, ObjectiveConfig, VelocityNet
from lerobot_pointflowmatch.flows.cfm import CFMConfig, EuclideanCFM
from lerobot_pointflowmatch.flows.cfm_so3 import SO3CFM, SO3CFMConfig
from lerobot_pointflowmatch.flows.ddim import DDIM, DDIMConfig


def objective_configs() -> dict[str, type[ObjectiveConfig]]:
    """Every registered objective: name -> its config class."""
    return dict(ObjectiveConfig.get_known_choices())


def objectives_table() -> str:
    """A markdown table of the registered objectives: name, what it is (the first line of its
    config's docstring), its fields and defaults. README's objectives table is this table."""
    rows = [
        "| `--policy.objective.type` | what | fields (`--policy.objective.<field>`, default) |",
        "|---|---|---|",
    ]
    for name, config_class in objective_configs().items():
        summary = (config_class.__doc__ or "").strip().splitlines()[0]
        fields = ", ".join(f"`{f.name}` ({f.default!r})" for f in dataclasses.fields(config_class) if f.init)
        rows.append(f"| `{name}` | {summary} | {fields} |")
    return "\n".join(rows)


__all__ = [
    "CFMConfig",
    "DDIM",
    "DDIMConfig",
    "Draw",
    "EuclideanCFM",
    "FlowObjective",
    "ObjectiveConfig",
    "SO3CFM",
    "SO3CFMConfig",
    "VelocityNet",
    "objective_configs",
    "objectives_table",
]
