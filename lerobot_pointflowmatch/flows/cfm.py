"""Conditional flow matching in Euclidean space (Lipman et al., 2023), the paper's default.

Straight-line paths from Gaussian noise ``z0`` to data ``z1``: ``z_t = t z1 + (1 - t) z0``
with constant target velocity ``z1 - z0``; rot6d is treated as a plain 6-vector and only
orthonormalized after sampling (the "Euclidean formulation").

Two parametrizations of the same flow (``prediction``):

- ``velocity`` (the paper's): the network outputs the velocity and is regressed on
  ``z1 - z0``;
- ``sample``: the network outputs its estimate of the clean chunk ``z1`` and is regressed
  on it; the velocity is then ``(z1_hat - z_t) / (1 - t)``. Both describe the same ODE
  (for the true minimizer); ``sample`` is a reweighting of the loss by ``(1 - t)^2`` that a
  small network learns much faster, because it does not have to reproduce the ``-z_t``
  part of the velocity. k = 1 then returns the network's direct estimate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

from lerobot_pointflowmatch.flows.base import FlowObjective, VelocityNet
from lerobot_pointflowmatch.flows.schedules import integration_times

if TYPE_CHECKING:
    from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig

PREDICTIONS = ("velocity", "sample")


class EuclideanCFM(FlowObjective):
    """Args:
    time_scale: the network sees ``t * time_scale`` (the paper uses 20), which spreads
        t in [0, 1] over more of the sinusoidal embedding's frequencies.
    schedule: "uniform" or "exponential" Euler step sizes at inference.
    schedule_decay: rate of the exponential schedule.
    prediction: "velocity" (the paper's) or "sample" (see the module docstring).
    """

    def __init__(
        self,
        time_scale: float = 20.0,
        schedule: str = "uniform",
        schedule_decay: float = 4.0,
        prediction: str = "velocity",
    ):
        if prediction not in PREDICTIONS:
            raise ValueError(f"Unknown prediction {prediction!r}; choose one of {PREDICTIONS}.")
        self.time_scale = time_scale
        self.schedule = schedule
        self.schedule_decay = schedule_decay
        self.prediction = prediction
        integration_times(1, schedule, schedule_decay)  # fail now on an unknown schedule

    @classmethod
    def from_config(cls, config: PointFlowMatchConfig) -> EuclideanCFM:
        return cls(
            time_scale=config.time_scale,
            schedule=config.integration_schedule,
            schedule_decay=config.schedule_decay,
            prediction=config.prediction_type,
        )

    def velocity(self, net: VelocityNet, z_t: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        """(B, H, D) velocity at ``z_t`` (B, H, D) and times ``t`` (B,) in [0, 1)."""
        out = net(z_t, t * self.time_scale, cond)
        if self.prediction == "velocity":
            return out
        return (out - z_t) / (1 - t).clamp(min=1e-3)[:, None, None]

    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        z1 = actions
        z0 = torch.randn_like(z1)
        t = torch.rand(z1.shape[0], device=z1.device, dtype=z1.dtype)
        z_t = t[:, None, None] * z1 + (1 - t[:, None, None]) * z0
        out = net(z_t, t * self.time_scale, cond)
        target = z1 - z0 if self.prediction == "velocity" else z1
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
        batch = cond.shape[0]
        z = torch.randn((batch, *shape), generator=generator, device=cond.device, dtype=cond.dtype)
        times = integration_times(num_steps, self.schedule, self.schedule_decay).tolist()
        for t, t_next in zip(times[:-1], times[1:], strict=True):
            t_batch = torch.full((batch,), t, device=cond.device, dtype=cond.dtype)
            z = z + (t_next - t) * self.velocity(net, z, t_batch, cond)
        return z
