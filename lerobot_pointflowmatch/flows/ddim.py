"""The paper's diffusion baseline: DDPM training, DDIM sampling (diffusers' ``DDIMScheduler``).

Training: ``x_t = sqrt(a_t) x0 + sqrt(1 - a_t) noise`` at an integer timestep
``t ~ U{0, ..., T - 1}``; the network sees ``(x_t, t, cond)`` and regresses ``noise``
("epsilon", the paper's), ``x0`` ("sample") or ``v`` ("v_prediction").

Sampling: k deterministic DDIM steps (eta = 0) from pure noise. The inference timesteps
are spaced "trailing" by default: the first evaluation is at ``t = T - 1`` (pure noise)
and the last step goes to ``alpha = 1`` (``set_alpha_to_one``), so k = 1 returns the
network's (clipped) clean-sample estimate. diffusers' default "leading" spacing starts
k = 1 at ``t = 0``, where the input is treated as almost clean, and returns the noise
nearly unchanged; it is available for comparison.

When k does not divide T, diffusers steps each time to ``t - T // k`` while the next
evaluation sits at the rounded ``t - T / k``: a mismatch of at most one timestep, as in
every diffusers DDIM pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from diffusers import DDIMScheduler
from torch import Tensor

from lerobot_pointflowmatch.flows.base import (
    Draw,
    FlowObjective,
    ObjectiveConfig,
    VelocityNet,
    unknown_choice,
)
from lerobot_pointflowmatch.geometry.layout import EE_LAYOUT, ActionLayout

DDIM_PREDICTIONS = ("epsilon", "sample", "v_prediction")
BETA_SCHEDULES = ("squaredcos_cap_v2", "linear", "scaled_linear")
TIMESTEP_SPACINGS = ("trailing", "leading", "linspace")


@ObjectiveConfig.register_subclass("ddim")
@dataclass
class DDIMConfig(ObjectiveConfig):
    """The paper's diffusion baseline: DDPM training, DDIM sampling (diffusers' scheduler).

    Attributes:
        train_steps: T, diffusion steps of training (paper: 100); k is at most T.
        beta_schedule: diffusers beta schedule: "squaredcos_cap_v2" (paper), "linear" or
            "scaled_linear".
        prediction_type: "epsilon" (paper), "sample" or "v_prediction".
        clip_sample: clip the clean-sample estimate to [-1, 1] at every step (paper: True);
            the actions are min-max normalized to that range.
        timestep_spacing: "trailing" (k = 1 evaluates the network at pure noise and returns its
            clean-sample estimate), or diffusers' "leading" / "linspace", which start k = 1 at
            timestep 0.
    """

    train_steps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "epsilon"
    clip_sample: bool = True
    timestep_spacing: str = "trailing"

    def problems(self) -> list[str]:
        problems = [
            *unknown_choice("prediction_type", self.prediction_type, DDIM_PREDICTIONS),
            *unknown_choice("beta_schedule", self.beta_schedule, BETA_SCHEDULES),
            *unknown_choice("timestep_spacing", self.timestep_spacing, TIMESTEP_SPACINGS),
        ]
        if self.train_steps < 1:
            problems.append(f"objective.train_steps={self.train_steps} must be >= 1.")
        return problems

    @property
    def max_inference_steps(self) -> int:
        return self.train_steps  # one DDIM step per training timestep at most


class DDIM(FlowObjective, config=DDIMConfig):
    """DDPM training and DDIM sampling with diffusers' scheduler (:class:`DDIMConfig`)."""

    def __init__(self, config: DDIMConfig | None = None, layout: ActionLayout = EE_LAYOUT):
        super().__init__(config, layout)
        self.train_steps = self.config.train_steps
        self.scheduler = DDIMScheduler(
            num_train_timesteps=self.config.train_steps,
            beta_schedule=self.config.beta_schedule,
            prediction_type=self.config.prediction_type,
            clip_sample=self.config.clip_sample,
            set_alpha_to_one=True,
            timestep_spacing=self.config.timestep_spacing,
        )

    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        noise = torch.randn_like(actions)
        t = torch.randint(0, self.train_steps, (actions.shape[0],), device=actions.device)
        noisy = self.scheduler.add_noise(actions, noise, t)
        out = net(noisy, t, cond)
        prediction = self.scheduler.config.prediction_type
        if prediction == "epsilon":
            target = noise
        elif prediction == "sample":
            target = actions
        else:
            target = self.scheduler.get_velocity(actions, noise, t)
        return (out - target) ** 2

    def draw(self, net: VelocityNet, cond: Tensor, request: Draw) -> Tensor:
        if not 1 <= request.num_steps <= self.train_steps:
            raise ValueError(
                f"num_inference_steps must be in [1, objective.train_steps={self.train_steps}], "
                f"got {request.num_steps}"
            )
        batch, shape = request.batch, (request.batch, request.horizon, self.action_layout.dim)
        x = torch.randn(shape, generator=request.generator, device=cond.device, dtype=cond.dtype)
        scheduler = self.scheduler
        scheduler.set_timesteps(request.num_steps, device=cond.device)  # cheap; k may change between calls
        for t in scheduler.timesteps:
            out = net(x, torch.full((batch,), int(t), device=cond.device, dtype=torch.long), cond)
            x = scheduler.step(out, int(t), x, eta=0.0).prev_sample
        return x
