"""The Panda tasks' scripted experts as a LeRobot teleoperator: ``lerobot-record
--robot.type=pfm_sim_panda --teleop.type=pfm_sim_expert ...`` records demos with LeRobot's own
recorder, as a person with a leader arm would.

A person sees the scene; the expert reads it from the simulator (the task's true object state:
privileged information a policy never gets). It reaches the simulation of the robot it drives
through :mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.live`, which holds the simulated robots
of this process by ``--robot.id``: looked up at every action, since LeRobot connects the
teleoperator before the robot and hands neither to the other.

Each action is the expert's (10,) end-effector target for the current tick, named like the
robot's actions (:data:`~lerobot_pointflowmatch.geometry.layout.EE_NAMES`). The expert of an
episode is made at its first action after the robot's reset (``reset_count`` changed): the same
expert ``pfm-record`` and the env's ``expert_action()`` run.
"""

from __future__ import annotations

from lerobot.teleoperators.teleoperator import Teleoperator

from lerobot_pointflowmatch.geometry.layout import EE_NAMES
from lerobot_pointflowmatch.robots.pfm_sim_panda import live
from lerobot_pointflowmatch.teleoperators.pfm_sim_expert.config_pfm_sim_expert import (
    TELEOP_TYPE,
    PfmSimExpertConfig,
)


class PfmSimExpert(Teleoperator):
    """Teleoperates a ``pfm_sim_panda`` robot with its task's scripted expert."""

    config_class = PfmSimExpertConfig
    name = TELEOP_TYPE

    def __init__(self, config: PfmSimExpertConfig):
        super().__init__(config)
        self.config = config
        self._connected = False
        self._expert = None
        self._expert_reset: tuple[int, int] | None = None  # (robot, reset_count) the expert was made for

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(EE_NAMES, float)

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        """Nothing to open: the robot is found at the first action (it may connect later)."""
        self._connected = True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def get_action(self) -> dict[str, float]:
        """The expert's target for the robot's current tick, {name: float}."""
        if not self._connected:
            raise RuntimeError(f"{TELEOP_TYPE} is not connected. Run `.connect()` first.")
        robot = live.find(self.config.robot_id)
        sim = robot.sim
        episode = (id(robot), robot.reset_count)
        if self._expert is None or self._expert_reset != episode:
            self._expert = sim.task.make_expert(sim.model, sim.data, sim.handles)
            self._expert_reset = episode
        target = self._expert.act(sim.handles.tcp_pose(sim.data)[0])
        return dict(zip(EE_NAMES, target.astype(float).tolist(), strict=True))

    def send_feedback(self, feedback: dict) -> None:
        pass

    def disconnect(self) -> None:
        self._expert = None
        self._connected = False
