"""The interface every training objective implements."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import torch
from torch import Tensor

from lerobot_pointflowmatch.geometry.rotations import GRIPPER, ROT6D, XYZ

if TYPE_CHECKING:
    from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig


class OutputLayout(NamedTuple):
    """Where the xyz, rotation and gripper parts sit in a network output (and in the loss).

    Attributes:
        xyz, rotation, gripper: slices of the last dimension.
        rotation_name: name of the rotation part in logs ("rot6d", "rotvec").
    """

    xyz: slice
    rotation: slice
    gripper: slice
    rotation_name: str = "rot6d"

    @property
    def dim(self) -> int:
        """Channels of the network output."""
        return max(s.stop for s in (self.xyz, self.rotation, self.gripper))


# The 10-D end-effector layout: objectives whose network outputs one value per action dim.
EE_LAYOUT = OutputLayout(XYZ, ROT6D, GRIPPER)


class VelocityNet(Protocol):
    """The network an objective trains: ``(x (B, H, D), time (B,), cond (B, C)) -> (B, H, O)``,
    with ``O = layout.dim`` of the objective (usually D).

    ``time`` is whatever the objective feeds it (a scaled continuous time for flow
    matching, an integer timestep for diffusion).
    """

    def __call__(self, x: Tensor, time: Tensor, cond: Tensor) -> Tensor: ...


class FlowObjective(ABC):
    """A generative objective over action sequences of shape (B, H, D).

    Attributes:
        layout: the parts of the network output (its width is ``layout.dim``) and of the
            unreduced loss, which the model weights per part.
    """

    layout: OutputLayout = EE_LAYOUT

    @classmethod
    @abstractmethod
    def from_config(cls, config: PointFlowMatchConfig) -> FlowObjective:
        """Build the objective from the policy config's fields."""

    @staticmethod
    def adjust_action_stats(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """Change the dataset statistics the normalizer uses before it is built.

        Called by the processor factory; the default keeps them. An objective that needs
        some action dimensions in their raw units (e.g. real rotations) overrides it.

        Args:
            stats: ``{key: {"min": ..., "max": ..., ...}}`` as numpy arrays.
        Returns:
            The statistics to normalize with.
        """
        return stats

    @abstractmethod
    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        """Per-element regression loss for one batch.

        Args:
            net: the network being trained.
            actions: (B, H, D) clean (normalized) action sequences.
            cond: (B, C) condition.
        Returns:
            (B, H, layout.dim) unreduced loss; the caller weights its parts and reduces it.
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
