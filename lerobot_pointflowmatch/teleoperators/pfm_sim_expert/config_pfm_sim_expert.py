"""Config of the scripted-expert teleoperator (``--teleop.type=pfm_sim_expert``), registered with
LeRobot when the plugin is imported."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig

TELEOP_TYPE = "pfm_sim_expert"


@TeleoperatorConfig.register_subclass(TELEOP_TYPE)
@dataclass
class PfmSimExpertConfig(TeleoperatorConfig):
    """The scripted expert of the task the simulated robot runs.

    Attributes:
        robot_id: the ``--robot.id`` of the ``pfm_sim_panda`` robot to drive, in the same process.
            None: the only one there.
    """

    robot_id: str | None = None
