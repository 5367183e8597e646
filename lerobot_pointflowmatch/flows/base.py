"""The interface every training objective implements."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Protocol

import torch
from torch import Tensor


class VelocityNet(Protocol):
    """The network an objective trains: ``(x (B, H, D), time (B,), cond (B, C)) -> (B, H, D)``.

    ``time`` is whatever the objective feeds it (a scaled continuous time for flow
    matching, an integer timestep for diffusion).
    """

    def __call__(self, x: Tensor, time: Tensor, cond: Tensor) -> Tensor: ...


class FlowObjective(ABC):
    """A generative objective over action sequences of shape (B, H, D)."""

    @abstractmethod
    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        """Per-element regression loss for one batch.

        Args:
            net: the network being trained.
            actions: (B, H, D) clean (normalized) action sequences.
            cond: (B, C) condition.
        Returns:
            (B, H, D) unreduced loss; the caller weights and reduces it.
        """

    @abstractmethod
    def sample(
        self,
        net: VelocityNet,
        cond: Tensor,
        shape: tuple[int, int],
        num_steps: int,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Draw action sequences.

        Args:
            net: the trained network.
            cond: (B, C) condition.
            shape: (H, D) of one sequence.
            num_steps: k, the number of network evaluations.
            generator: optional RNG for the initial noise (global RNG when None).
        Returns:
            (B, H, D) action sequences in normalized space.
        """
