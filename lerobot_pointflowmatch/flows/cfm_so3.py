"""Conditional flow matching with the orientation on SO(3) (the paper's "SO(3) formulation").

xyz and gripper follow the Euclidean straight-line CFM of :mod:`flows.cfm`. The orientation
flows along geodesics of SO(3) (:class:`.paths.SO3GeodesicPath`):

- start ``R0 ~ IGSO(3)(eps)``, a true isotropic Gaussian on SO(3) centred at the identity
  (see :class:`geometry.so3.IGSO3`);
- path ``R_t = R0 Exp(t w)`` with ``w = Log(R0^T R1)``, the shortest geodesic to the demo
  rotation ``R1``;
- target: the body-frame angular velocity ``R_t^T dR_t/dt = w``, constant along the path;
- inference: Euler steps ``R <- R Exp(v dt)``, starting from a fresh ``R0``.

The network reads the 10-D layout (xyz, rot6d of ``R_t``, gripper) and outputs 7 values
per step: xyz (3), angular velocity (3), gripper (1). ``prediction_type`` applies to the xyz and
gripper outputs only ("velocity" or the clean "sample", as in :mod:`flows.cfm`); the
rotation output is always the body angular velocity.

The rot6d action dimensions must reach this objective as real rotations: the objective
declares them in ``raw_action_dims`` and the processor factory leaves them un-normalized.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_pointflowmatch.flows.base import ObjectiveConfig, OutputLayout, VelocityNet
from lerobot_pointflowmatch.flows.cfm import CFMConfig, EuclideanCFM, regression_target, velocity_from_output
from lerobot_pointflowmatch.flows.paths import SO3GeodesicPath
from lerobot_pointflowmatch.flows.solvers import euler
from lerobot_pointflowmatch.geometry.rotations import (
    GRIPPER,
    ROT6D,
    XYZ,
    matrix_to_rot6d,
    orthonormalize_rot6d,
    rot6d_to_matrix,
)

# Rot6d columns must be unit length to this tolerance for the actions to count as rotations.
ROTATION_TOLERANCE = 1e-3


@ObjectiveConfig.register_subclass("cfm_so3")
@dataclass
class SO3CFMConfig(CFMConfig):
    """CFM with the orientation flowing along SO(3) geodesics from an IGSO(3) start; xyz and gripper as cfm.

    The fields of :class:`CFMConfig` (``prediction_type`` for the xyz and gripper parts only), and:

    Attributes:
        noise_scale: eps of the IGSO(3) start rotations. The default 2.0 is close to uniform
            on SO(3) (the reference code starts from uniform rotations); small values centre
            the noise at the identity, a poor start when the demos' orientations are far from
            it (a gripper pointing down is a half-turn away).
    """

    noise_scale: float = 2.0

    def problems(self) -> list[str]:
        problems = super().problems()
        if not self.noise_scale > 0:
            problems.append(f"objective.noise_scale={self.noise_scale} must be > 0 (the IGSO(3) scale eps).")
        return problems

    @property
    def objective_class(self) -> type[SO3CFM]:
        return SO3CFM


class SO3CFM(EuclideanCFM):
    """xyz and gripper on straight paths, the orientation on SO(3) geodesics (module docstring)."""

    layout = OutputLayout(xyz=slice(0, 3), rotation=slice(3, 6), gripper=slice(6, 7), rotation_name="rotvec")
    raw_action_dims = (ROT6D,)

    def __init__(self, config: SO3CFMConfig | None = None):
        super().__init__(config if config is not None else SO3CFMConfig())
        self.rotation_path = SO3GeodesicPath(self.config.noise_scale)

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
        out = net(self._net_input(euclidean, rotation), t * self.config.time_scale, cond)
        lay = self.layout
        v = torch.cat([out[..., lay.xyz], out[..., lay.gripper]], dim=-1)
        return velocity_from_output(self.config.prediction_type, v, euclidean, t), out[..., lay.rotation]

    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        batch, horizon, _ = actions.shape
        rot6d = actions[..., ROT6D]
        norms = rot6d.unflatten(-1, (2, 3)).norm(dim=-1)
        if not bool(((norms - 1).abs() < ROTATION_TOLERANCE).all()):
            raise ValueError(
                "cfm_so3 needs the rot6d action dimensions as real rotations (unit columns), got column "
                f"norms in [{norms.min().item():.3g}, {norms.max().item():.3g}]. Were the actions "
                "normalized without leaving SO3CFM.raw_action_dims alone "
                "(make_pointflowmatch_pre_post_processors does)?"
            )
        e1, r1 = self._euclidean(actions), rot6d_to_matrix(rot6d)
        e0 = torch.randn_like(e1)
        r0 = self.rotation_path.source((batch, horizon), actions)
        t = torch.rand(batch, device=actions.device, dtype=actions.dtype)
        e_t, e_velocity = self.path.interpolate(e0, e1, t)
        r_t, w = self.rotation_path.interpolate(r0, r1, t)
        out = net(self._net_input(e_t, r_t), t * self.config.time_scale, cond)
        e_target = regression_target(self.config.prediction_type, e1, e_velocity)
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
        start = (
            self.path.source((batch, horizon, 4), cond, generator),
            self.rotation_path.source((batch, horizon), cond, generator),
        )

        def velocity(state: tuple[Tensor, Tensor], t: float) -> tuple[Tensor, Tensor]:
            return self.velocity(
                net, *state, torch.full((batch,), t, device=cond.device, dtype=cond.dtype), cond
            )

        def advance(
            state: tuple[Tensor, Tensor], v: tuple[Tensor, Tensor], dt: float
        ) -> tuple[Tensor, Tensor]:
            return self.path.advance(state[0], v[0], dt), self.rotation_path.advance(state[1], v[1], dt)

        e, r = euler(start, velocity, advance, self.times(num_steps))
        out = self._net_input(e, r)
        # Remove the float drift of the product of k rotations (~1e-7 per step).
        out[..., ROT6D] = orthonormalize_rot6d(out[..., ROT6D])
        return out
