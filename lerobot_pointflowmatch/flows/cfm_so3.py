"""Conditional flow matching with the orientation on SO(3) (the paper's "SO(3) formulation").

xyz and gripper follow the Euclidean straight-line CFM of :mod:`flows.cfm`. The orientation
flows along geodesics of SO(3):

- start ``R0 ~ IGSO(3)(eps)``, a true isotropic Gaussian on SO(3) centred at the identity
  (see :class:`geometry.so3.IGSO3`);
- path ``R_t = R0 Exp(t w)`` with ``w = Log(R0^T R1)``, the shortest geodesic to the demo
  rotation ``R1``;
- target: the body-frame angular velocity ``R_t^T dR_t/dt = w``, constant along the path;
- inference: Euler steps ``R <- R Exp(v dt)``, starting from a fresh ``R0``.

The network reads the 10-D layout (xyz, rot6d of ``R_t``, gripper) and outputs 7 values
per step: xyz (3), angular velocity (3), gripper (1). ``prediction`` applies to the xyz and
gripper outputs only ("velocity" or the clean "sample", as in :mod:`flows.cfm`); the
rotation output is always the body angular velocity.

The rot6d action dimensions must reach this objective as real rotations: the processor
factory calls :meth:`SO3CFM.adjust_action_stats`, which makes min-max normalization the
identity on them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_pointflowmatch.flows.base import FlowObjective, OutputLayout, VelocityNet
from lerobot_pointflowmatch.flows.cfm import PREDICTIONS
from lerobot_pointflowmatch.flows.schedules import integration_times
from lerobot_pointflowmatch.geometry import so3
from lerobot_pointflowmatch.geometry.rotations import (
    GRIPPER,
    ROT6D,
    XYZ,
    matrix_to_rot6d,
    orthonormalize_rot6d,
    rot6d_to_matrix,
)

if TYPE_CHECKING:
    from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig

# Rot6d columns must be unit length to this tolerance for the actions to count as rotations.
ROTATION_TOLERANCE = 1e-3


class SO3CFM(FlowObjective):
    """Args:
    time_scale: the network sees ``t * time_scale``.
    schedule: "uniform" or "exponential" Euler step sizes at inference.
    schedule_decay: rate of the exponential schedule.
    prediction: "velocity" or "sample", for the xyz and gripper outputs.
    noise_scale: eps of the IGSO(3) start distribution.
    """

    layout = OutputLayout(xyz=slice(0, 3), rotation=slice(3, 6), gripper=slice(6, 7), rotation_name="rotvec")

    def __init__(
        self,
        time_scale: float = 20.0,
        schedule: str = "uniform",
        schedule_decay: float = 4.0,
        prediction: str = "velocity",
        noise_scale: float = 2.0,
    ):
        if prediction not in PREDICTIONS:
            raise ValueError(f"Unknown prediction {prediction!r}; choose one of {PREDICTIONS}.")
        self.time_scale = time_scale
        self.schedule = schedule
        self.schedule_decay = schedule_decay
        self.prediction = prediction
        self.igso3 = so3.IGSO3(noise_scale)
        integration_times(1, schedule, schedule_decay)  # fail now on an unknown schedule

    @classmethod
    def from_config(cls, config: PointFlowMatchConfig) -> SO3CFM:
        return cls(
            time_scale=config.time_scale,
            schedule=config.integration_schedule,
            schedule_decay=config.schedule_decay,
            prediction=config.prediction_type,
            noise_scale=config.so3_noise_scale,
        )

    @staticmethod
    def adjust_action_stats(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """Set the rot6d action dimensions' min/max to -1/1, which makes LeRobot's MIN_MAX
        normalization ``2 (x - min) / (max - min) - 1`` (and its inverse) the identity there."""
        if ACTION not in stats:
            return stats
        out = dict(stats)
        entry = dict(out[ACTION])
        for key, value in (("min", -1.0), ("max", 1.0)):
            if key in entry:
                array = np.array(entry[key], dtype=np.float64, copy=True)
                array[ROT6D] = value
                entry[key] = array
        out[ACTION] = entry
        return out

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _euclidean(x: Tensor) -> Tensor:
        """(B, H, 10) -> (B, H, 4): xyz then gripper."""
        return torch.cat([x[..., XYZ], x[..., GRIPPER]], dim=-1)

    @staticmethod
    def _net_input(euclidean: Tensor, rotation: Tensor) -> Tensor:
        """(B, H, 4) xyz + gripper and (B, H, 3, 3) rotations -> (B, H, 10) end-effector layout."""
        return torch.cat([euclidean[..., :3], matrix_to_rot6d(rotation), euclidean[..., 3:]], dim=-1)

    def velocity(
        self, net: VelocityNet, euclidean: Tensor, rotation: Tensor, t: Tensor, cond: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Velocities at a point of the flow.

        Args:
            euclidean: (B, H, 4) xyz + gripper; rotation: (B, H, 3, 3); t: (B,) in [0, 1).
        Returns:
            (B, H, 4) Euclidean velocity and (B, H, 3) body angular velocity.
        """
        out = net(self._net_input(euclidean, rotation), t * self.time_scale, cond)
        lay = self.layout
        v = torch.cat([out[..., lay.xyz], out[..., lay.gripper]], dim=-1)
        if self.prediction == "sample":
            v = (v - euclidean) / (1 - t).clamp(min=1e-3)[:, None, None]
        return v, out[..., lay.rotation]

    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        batch, horizon, _ = actions.shape
        rot6d = actions[..., ROT6D]
        norms = rot6d.unflatten(-1, (2, 3)).norm(dim=-1)
        if not bool(((norms - 1).abs() < ROTATION_TOLERANCE).all()):
            raise ValueError(
                "cfm_so3 needs the rot6d action dimensions as real rotations (unit columns), got column "
                f"norms in [{norms.min().item():.3g}, {norms.max().item():.3g}]. Were the actions "
                "normalized without SO3CFM.adjust_action_stats (make_pointflowmatch_pre_post_processors "
                "applies it)?"
            )
        e1, r1 = self._euclidean(actions), rot6d_to_matrix(rot6d)
        e0 = torch.randn_like(e1)
        r0 = self.igso3.sample((batch, horizon), device=actions.device, dtype=actions.dtype)
        t = torch.rand(batch, device=actions.device, dtype=actions.dtype)
        e_t = t[:, None, None] * e1 + (1 - t[:, None, None]) * e0
        w = so3.relative_rotvec(r0, r1)  # (B, H, 3)
        r_t = r0 @ so3.exp(t[:, None, None] * w)
        out = net(self._net_input(e_t, r_t), t * self.time_scale, cond)
        e_target = e1 - e0 if self.prediction == "velocity" else e1
        target = torch.cat([e_target[..., :3], w, e_target[..., 3:]], dim=-1)  # the layout's order
        return (out - target) ** 2

    @torch.no_grad()
    def sample(
        self,
        net: VelocityNet,
        cond: Tensor,
        shape: tuple[int, int],
        num_steps: int,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        batch, (horizon, dim) = cond.shape[0], shape
        if dim != 10:
            raise ValueError(f"cfm_so3 samples the 10-D end-effector layout, got shape {shape}.")
        e = torch.randn((batch, horizon, 4), generator=generator, device=cond.device, dtype=cond.dtype)
        r = self.igso3.sample((batch, horizon), generator, device=cond.device, dtype=cond.dtype)
        times = integration_times(num_steps, self.schedule, self.schedule_decay).tolist()
        for t, t_next in zip(times[:-1], times[1:], strict=True):
            t_batch = torch.full((batch,), t, device=cond.device, dtype=cond.dtype)
            v, omega = self.velocity(net, e, r, t_batch, cond)
            dt = t_next - t
            e = e + dt * v
            r = r @ so3.exp(dt * omega)
        out = self._net_input(e, r)
        # Remove the float drift of the product of k rotations (~1e-7 per step).
        out[..., ROT6D] = orthonormalize_rot6d(out[..., ROT6D])
        return out
