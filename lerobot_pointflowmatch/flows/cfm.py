"""Conditional flow matching in Euclidean space (Lipman et al., 2023), the paper's default.

Straight-line paths (:class:`.paths.StraightPath`) from Gaussian noise ``z0`` to data ``z1``;
rot6d is treated as a plain 6-vector and only orthonormalized after sampling (the "Euclidean
formulation"). Sampling integrates the learned velocity with Euler steps (:func:`.solvers.euler`).

Two parametrizations of the same flow (``prediction_type``):

- ``velocity`` (the paper's): the network outputs the velocity and is regressed on
  ``z1 - z0``;
- ``sample``: the network outputs its estimate of the clean chunk ``z1`` and is regressed
  on it; the velocity is then ``(z1_hat - z_t) / (1 - t)``. Both describe the same ODE
  (for the true minimizer); ``sample`` is a reweighting of the loss by ``(1 - t)^2``, and
  the network does not have to reproduce the ``-z_t`` part of the velocity. k = 1 then
  returns the network's direct estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from lerobot_pointflowmatch.flows.base import (
    Draw,
    FlowObjective,
    ObjectiveConfig,
    VelocityNet,
    unknown_choice,
)
from lerobot_pointflowmatch.flows.paths import StraightPath
from lerobot_pointflowmatch.flows.schedules import SCHEDULES, integration_times
from lerobot_pointflowmatch.flows.solvers import euler

PREDICTIONS = ("velocity", "sample")


@ObjectiveConfig.register_subclass("cfm")
@dataclass
class CFMConfig(ObjectiveConfig):
    """Euclidean conditional flow matching on every action dimension.

    Attributes:
        prediction_type: "sample" (the CPU preset: the network outputs the clean action chunk)
            or "velocity" (the paper's); see the module docstring.
        time_scale: the network sees ``t * time_scale`` (paper: 20), which spreads t in
            [0, 1] over more of the sinusoidal embedding's frequencies.
        integration_schedule: "uniform" or "exponential" Euler steps at inference (steps shrink
            as exp(-decay i / k), the reference implementation's choice).
        schedule_decay: the exponential schedule's rate.
    """

    prediction_type: str = "sample"
    time_scale: float = 20.0
    integration_schedule: str = "uniform"
    schedule_decay: float = 4.0

    def problems(self) -> list[str]:
        return [
            *unknown_choice("prediction_type", self.prediction_type, PREDICTIONS),
            *unknown_choice("integration_schedule", self.integration_schedule, SCHEDULES),
        ]


def velocity_from_output(prediction_type: str, out: Tensor, z_t: Tensor, t: Tensor) -> Tensor:
    """The velocity a network output stands for: itself, or ``(z1_hat - z_t) / (1 - t)`` for a
    clean-sample prediction. ``out``, ``z_t``: (B, H, D); ``t``: (B,)."""
    if prediction_type == "velocity":
        return out
    return (out - z_t) / time_left(t)[:, None, None]


def time_left(t: Tensor) -> Tensor:
    """(B,) ``1 - t``, kept at 1e-3 or more: a clean-sample prediction turns into a velocity by
    dividing by it, which must not blow up for t drawn close to 1."""
    return (1 - t).clamp(min=1e-3)


def times_like(cond: Tensor, t: float) -> Tensor:
    """(B,) the time ``t`` for each of ``cond``'s (B, C) rows, on its device and dtype."""
    return torch.full((cond.shape[0],), t, device=cond.device, dtype=cond.dtype)


def regression_target(prediction_type: str, z1: Tensor, velocity: Tensor) -> Tensor:
    """What the network is regressed on: the path's velocity, or the clean sample ``z1``."""
    return velocity if prediction_type == "velocity" else z1


class EuclideanCFM(FlowObjective, config=CFMConfig):
    """Straight-path CFM on the whole action (see the module docstring and :class:`CFMConfig`)."""

    path = StraightPath()

    def times(self, num_steps: int) -> Tensor:
        """(k + 1,) the inference time grid."""
        return integration_times(num_steps, self.config.integration_schedule, self.config.schedule_decay)

    def velocity(self, net: VelocityNet, z_t: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        """(B, H, D) velocity at ``z_t`` (B, H, D) and times ``t`` (B,) in [0, 1)."""
        out = net(z_t, t * self.config.time_scale, cond)
        return velocity_from_output(self.config.prediction_type, out, z_t, t)

    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        z1 = actions
        z0 = torch.randn_like(z1)
        t = torch.rand(z1.shape[0], device=z1.device, dtype=z1.dtype)
        z_t, velocity = self.path.interpolate(z0, z1, t)
        out = net(z_t, t * self.config.time_scale, cond)
        return (out - regression_target(self.config.prediction_type, z1, velocity)) ** 2

    def draw(self, net: VelocityNet, cond: Tensor, request: Draw) -> Tensor:
        shape = (request.batch, request.horizon, self.action_layout.dim)
        z0 = self.path.source(shape, cond, request.generator)

        def velocity(z: Tensor, t: float) -> Tensor:
            return self.velocity(net, z, times_like(cond, t), cond)

        return euler(z0, velocity, self.path.advance, self.times(request.num_steps))
