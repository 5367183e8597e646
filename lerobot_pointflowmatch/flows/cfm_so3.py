"""Conditional flow matching with the orientation on SO(3) (the paper's "SO(3) formulation").

Every block of the action layout that is not a rotation (xyz, gripper, joints) follows the
Euclidean straight-line CFM of :mod:`flows.cfm`. Each ``rot6d`` block (two for a bimanual
rig) flows along geodesics of SO(3) (:class:`.paths.SO3GeodesicPath`):

- start ``R0 ~ IGSO(3)(eps)``, a true isotropic Gaussian on SO(3) centred at the identity
  (see :class:`geometry.so3.IGSO3`);
- path ``R_t = R0 Exp(t w)`` with ``w = Log(R0^T R1)``, the shortest geodesic to the demo
  rotation ``R1``;
- inference: Euler steps ``R <- R Exp(omega dt)`` along a body angular velocity ``omega``,
  starting from a fresh ``R0``.

``prediction_type`` applies to every block, rotations included, so the two parametrizations
are those of :mod:`flows.cfm` carried over to SO(3):

- ``velocity`` (the paper's): the network outputs an angular velocity (3) in place of each
  rot6d (6), 7 values per step for the 10-D end effector, regressed on the path's body-frame
  angular velocity ``R_t^T dR_t/dt = w`` (constant along the path);
- ``sample``: the network outputs its estimate of the clean chunk in the action layout, the
  rotation as rot6d, regressed on the demo's rot6d; the angular velocity it stands for is
  ``Log(R_t^T R1_hat) / (1 - t)`` (``R1_hat`` its rot6d by Gram-Schmidt), which for the true
  ``R1`` is ``w`` again (``R_t^T R1 = Exp((1 - t) w)``). k = 1 returns the clean estimate.

The network reads the action layout (rot6d of each ``R_t`` in its block) either way.
A layout without a rot6d block is refused.

The rot6d action dimensions must reach this objective as real rotations: the config declares
them in ``raw_action_dims`` and the processor factory leaves them un-normalized.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_pointflowmatch.flows.base import Draw, ObjectiveConfig, VelocityNet
from lerobot_pointflowmatch.flows.cfm import (
    CFMConfig,
    EuclideanCFM,
    regression_target,
    time_left,
    times_like,
    velocity_from_output,
)
from lerobot_pointflowmatch.flows.paths import SO3GeodesicPath
from lerobot_pointflowmatch.flows.solvers import euler
from lerobot_pointflowmatch.geometry import so3
from lerobot_pointflowmatch.geometry.layout import EE_LAYOUT, ROT6D, ROTVEC, ActionLayout
from lerobot_pointflowmatch.geometry.rotations import (
    matrix_to_rot6d,
    orthonormalize_rot6d,
    rot6d_to_matrix,
)

# Rot6d columns must be unit length to this tolerance for the actions to count as rotations.
ROTATION_TOLERANCE = 1e-3


@ObjectiveConfig.register_subclass("cfm_so3")
@dataclass
class SO3CFMConfig(CFMConfig):
    """CFM with each rot6d block flowing along SO(3) geodesics from an IGSO(3) start; the rest as cfm.

    The fields of :class:`CFMConfig` (``prediction_type`` for every block, rotations included:
    see the module docstring), and:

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

    def layout_problems(self, layout: ActionLayout) -> list[str]:
        if layout.of_kind(ROT6D):
            return []
        return [
            f"objective cfm_so3 flows the rot6d blocks of the action on SO(3), and the action layout "
            f"'{layout}' has none: declare them (--policy.action_layout, e.g. 'xyz:3, rot6d, gripper') "
            "or pick an objective for any layout (cfm, ddim)."
        ]

    def raw_action_dims(self, layout: ActionLayout) -> tuple[slice, ...]:
        return layout.dims_of(ROT6D)


class SO3CFM(EuclideanCFM, config=SO3CFMConfig):
    """Euclidean blocks on straight paths, each rot6d block on SO(3) geodesics (module docstring)."""

    def __init__(self, config: SO3CFMConfig | None = None, layout: ActionLayout = EE_LAYOUT):
        super().__init__(config, layout)
        self.rotation_path = SO3GeodesicPath(self.config.noise_scale)
        self.predicts_velocity = self.config.prediction_type == "velocity"
        # The output's rotation blocks: angular velocities, or the clean rot6d (the action layout).
        output_rotation = ROTVEC if self.predicts_velocity else ROT6D
        if self.predicts_velocity:
            self.output_layout = ActionLayout.from_blocks(
                [
                    (_rotvec_name(b.name), ROTVEC, 3, b.weight)
                    if b.kind == ROT6D
                    else (b.name, b.kind, b.width, b.weight)
                    for b in layout.blocks
                ]
            )
        self._rot6d_dims = layout.dims_of(ROT6D)
        self._euclidean_index = _index_except(layout, ROT6D)
        self._output_rotation_dims = self.output_layout.dims_of(output_rotation)
        self._output_euclidean_index = _index_except(self.output_layout, output_rotation)

    # ------------------------------------------------------------------ helpers
    def euclidean_part(self, x: Tensor) -> Tensor:
        """(B, H, D) actions -> (B, H, E) their non-rotation dims, in order (xyz then gripper
        for the end effector)."""
        return x.index_select(-1, self._euclidean_index.to(x.device))

    def rotation_part(self, x: Tensor) -> Tensor:
        """(B, H, D) actions -> (B, H, n, 3, 3) the rotation of each of the n rot6d blocks."""
        return torch.stack([rot6d_to_matrix(x[..., dims]) for dims in self._rot6d_dims], dim=-3)

    def _assemble(
        self, layout: ActionLayout, euclidean: Tensor, rotations: list[Tensor], kind: str
    ) -> Tensor:
        """Interleave Euclidean values (B, H, E) and one (B, H, w) tensor per ``kind`` block
        back into ``layout``'s order."""
        pieces, e, r = [], 0, 0
        for block in layout.blocks:
            if block.kind == kind:
                pieces.append(rotations[r])
                r += 1
            else:
                pieces.append(euclidean[..., e : e + block.width])
                e += block.width
        return torch.cat(pieces, dim=-1)

    def _net_input(self, euclidean: Tensor, rotation: Tensor) -> Tensor:
        """(B, H, E) and (B, H, n, 3, 3) -> (B, H, D) in the action layout."""
        rot6d = [matrix_to_rot6d(rotation[..., i, :, :]) for i in range(rotation.shape[-3])]
        return self._assemble(self.action_layout, euclidean, rot6d, ROT6D)

    def velocity(
        self, net: VelocityNet, euclidean: Tensor, rotation: Tensor, t: Tensor, cond: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Velocities at a point of the flow.

        Args:
            euclidean: (B, H, E); rotation: (B, H, n, 3, 3); t: (B,) in [0, 1).
        Returns:
            (B, H, E) Euclidean velocity and (B, H, n, 3) body angular velocities.
        """
        out = net(self._net_input(euclidean, rotation), t * self.config.time_scale, cond)
        v = out.index_select(-1, self._output_euclidean_index.to(out.device))
        rotation_out = torch.stack([out[..., dims] for dims in self._output_rotation_dims], dim=-2)
        if self.predicts_velocity:
            omega = rotation_out
        else:  # the clean rotations' rot6d: the geodesic's velocity towards them
            remaining = time_left(t)[:, None, None, None]  # (B, 1, 1, 1)
            omega = so3.relative_rotvec(rotation, rot6d_to_matrix(rotation_out)) / remaining
        return velocity_from_output(self.config.prediction_type, v, euclidean, t), omega

    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        batch, horizon, _ = actions.shape
        for dims in self._rot6d_dims:
            norms = actions[..., dims].unflatten(-1, (2, 3)).norm(dim=-1)
            if not bool(((norms - 1).abs() < ROTATION_TOLERANCE).all()):
                raise ValueError(
                    "cfm_so3 needs the rot6d action dimensions as real rotations (unit columns), got column "
                    f"norms in [{norms.min().item():.3g}, {norms.max().item():.3g}] at dims "
                    f"{dims.start}:{dims.stop}. Were the actions normalized without leaving the objective's "
                    "raw_action_dims alone (make_pointflowmatch_pre_post_processors does)?"
                )
        e1, r1 = self.euclidean_part(actions), self.rotation_part(actions)
        e0 = torch.randn_like(e1)
        r0 = self.rotation_path.source((batch, horizon, len(self._rot6d_dims)), actions)
        t = torch.rand(batch, device=actions.device, dtype=actions.dtype)
        e_t, e_velocity = self.path.interpolate(e0, e1, t)
        r_t, w = self.rotation_path.interpolate(r0, r1, t)
        out = net(self._net_input(e_t, r_t), t * self.config.time_scale, cond)
        e_target = regression_target(self.config.prediction_type, e1, e_velocity)
        if self.predicts_velocity:
            target = self._assemble(self.output_layout, e_target, list(w.unbind(-2)), ROTVEC)
        else:  # the clean chunk, in the action layout
            target = self._net_input(e_target, r1)
        return (out - target) ** 2

    def draw(self, net: VelocityNet, cond: Tensor, request: Draw) -> Tensor:
        batch, horizon, generator = request.batch, request.horizon, request.generator
        start = (
            self.path.source((batch, horizon, len(self._euclidean_index)), cond, generator),
            self.rotation_path.source((batch, horizon, len(self._rot6d_dims)), cond, generator),
        )

        def velocity(state: tuple[Tensor, Tensor], t: float) -> tuple[Tensor, Tensor]:
            return self.velocity(net, *state, times_like(cond, t), cond)

        def advance(
            state: tuple[Tensor, Tensor], v: tuple[Tensor, Tensor], dt: float
        ) -> tuple[Tensor, Tensor]:
            return self.path.advance(state[0], v[0], dt), self.rotation_path.advance(state[1], v[1], dt)

        e, r = euler(start, velocity, advance, self.times(request.num_steps))
        out = self._net_input(e, r)
        # Remove the float drift of the product of k rotations (~1e-7 per step).
        for dims in self._rot6d_dims:
            out[..., dims] = orthonormalize_rot6d(out[..., dims])
        return out


def _rotvec_name(name: str) -> str:
    """The network output's name for a rot6d block's angular velocity ("rot6d" -> "rotvec")."""
    return name.replace(ROT6D, ROTVEC) if ROT6D in name else f"{name}_{ROTVEC}"


def _index_except(layout: ActionLayout, kind: str) -> Tensor:
    """(E,) the dims of ``layout`` outside its ``kind`` blocks, in order."""
    return torch.tensor(
        [i for b in layout.blocks if b.kind != kind for i in range(b.start, b.start + b.width)]
    )
