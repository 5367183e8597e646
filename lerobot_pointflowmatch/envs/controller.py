"""Applying 10-D end-effector actions to a running Panda simulation.

Per control tick: decode the action (:func:`~lerobot_pointflowmatch.envs.ee.decode_action`),
solve IK warm-started from the measured joint angles, limit each joint's step from its
measured angle to Franka's rated speed for one tick, write the joint targets and the
finger target to ``data.ctrl``, then step the physics ``n_substeps`` times. The default
10 Hz control with the 2 ms physics step gives 50 substeps per tick; the position servos
(critically damped at home, see :class:`~lerobot_pointflowmatch.envs.panda.PandaGains`)
settle a few-cm step within about 0.2 s, so a goal is tracked within a few ticks.

Why the speed limit: without it a target that jumps every tick (an untrained or dithering
policy) makes the servos whip the arm around at speeds no real Panda reaches, and the
flailing hand knocks doors shut and drawers open by chance. The scripted experts stay
under it (at most 0.24 rad per 0.1 s tick), so their demos are unchanged.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_pointflowmatch.envs.ee import agent_pos, decode_action
from lerobot_pointflowmatch.envs.ik import DampedLeastSquaresIK, IKResult
from lerobot_pointflowmatch.envs.panda import JOINT_VELOCITY_LIMITS, PandaHandles


class PandaController:
    """Drives one robot in ``(model, data)`` with 10-D actions.

    Args:
        model / data: the simulation.
        handles: the robot's indices.
        control_hz: action rate; ``n_substeps = round(1 / (control_hz * timestep))``.
        ik: an IK solver (default :class:`DampedLeastSquaresIK` with its defaults).
        joint_velocity_limits: (7,) rad/s; each tick's joint target stays within
            ``limit / control_hz`` of the measured angles. ``None``: no limit.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        handles: PandaHandles,
        control_hz: float = 10.0,
        ik: DampedLeastSquaresIK | None = None,
        joint_velocity_limits: np.ndarray | None = JOINT_VELOCITY_LIMITS,
    ):
        self.model = model
        self.data = data
        self.handles = handles
        self.ik = ik or DampedLeastSquaresIK(model, handles)
        self.n_substeps = max(1, round(1.0 / (control_hz * model.opt.timestep)))
        tick_seconds = self.n_substeps * model.opt.timestep
        self.max_joint_step = (
            None if joint_velocity_limits is None else np.asarray(joint_velocity_limits) * tick_seconds
        )  # (7,) rad per tick

    def agent_pos(self) -> np.ndarray:
        """(10,) float32 end-effector state (see :mod:`~lerobot_pointflowmatch.envs.ee`)."""
        return agent_pos(self.data, self.handles)

    def set_action(self, action: np.ndarray) -> IKResult:
        """Write servo targets for a 10-D action; does not step. Raises ValueError on NaN."""
        target = decode_action(action)
        q = self.ik.solve(target.pos, target.rot, sim_data=self.data)
        if self.max_joint_step is not None:
            q_now = self.data.qpos[self.handles.arm_qpos]
            q = q_now + np.clip(q - q_now, -self.max_joint_step, self.max_joint_step)
        self.data.ctrl[self.handles.arm_act] = q
        self.data.ctrl[self.handles.gripper_act] = target.finger_opening
        assert self.ik.last_result is not None
        return self.ik.last_result

    def step(self, action: np.ndarray) -> IKResult:
        """:meth:`set_action`, then ``n_substeps`` physics steps, then ``mj_forward``.

        The final ``mj_forward`` makes the derived quantities (site, geom and camera poses)
        describe the new ``qpos``: after ``mj_step`` they lag one physics step behind, and
        observations (``agent_pos``, rendering) read them.
        """
        result = self.set_action(action)
        mujoco.mj_step(self.model, self.data, self.n_substeps)
        mujoco.mj_forward(self.model, self.data)
        return result
