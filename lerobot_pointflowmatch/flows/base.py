"""The interface every training objective implements, and the config each one owns.

An objective is two classes in one module: a small dataclass of its settings, registered under
its name (``@ObjectiveConfig.register_subclass("cfm")``: that is the registry entry, and
``--policy.objective.type=cfm`` picks it), and the :class:`FlowObjective` it builds, which
turns clean action sequences into a regression loss and draws sequences from a trained network.
Objectives compose the pieces of :mod:`.paths` (how noise is carried to data) and
:mod:`.solvers` (how a velocity field is integrated); they know nothing of the policy.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol

import draccus
import torch
from torch import Tensor

from lerobot_pointflowmatch.geometry.rotations import GRIPPER, ROT6D, XYZ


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


@dataclass
class ObjectiveConfig(draccus.ChoiceRegistry, ABC):
    """The settings of one objective, nested in the policy config as ``objective``.

    ``--policy.objective.type=<name>`` picks the objective (``cfm`` when not given),
    ``--policy.objective.<field>=...`` sets one of its fields; a saved ``config.json`` holds
    ``"objective": {"type": ..., <fields>}``.
    """

    @classmethod
    def default_choice_name(cls) -> str | None:
        return "cfm"

    @property
    def type(self) -> str:
        """The registered name."""
        return self.get_choice_name(self.__class__)

    def problems(self) -> list[str]:
        """What is wrong with these settings, each a sentence naming the field and the fix."""
        return []

    @property
    def max_inference_steps(self) -> int | None:
        """The most sampling steps k this objective can take (None: any)."""
        return None

    @property
    @abstractmethod
    def objective_class(self) -> type[FlowObjective]:
        """The objective these settings are for."""

    def build(self) -> FlowObjective:
        """The objective these settings describe."""
        return self.objective_class(self)


def check_config(config: ObjectiveConfig) -> None:
    """Raise a ValueError listing ``config.problems()``, if any."""
    problems = config.problems()
    if problems:
        raise ValueError(f"Invalid objective '{config.type}':\n  - " + "\n  - ".join(problems))


def unknown_choice(field: str, value: Any, allowed: tuple[str, ...]) -> list[str]:
    """``[message]`` when ``value`` is not one of ``allowed``, else ``[]``."""
    if value in allowed:
        return []
    return [f"objective.{field}={value!r} is unknown; choose one of {allowed}."]


class FlowObjective(ABC):
    """A generative objective over action sequences of shape (B, H, D).

    Attributes:
        layout: the parts of the network output (its width is ``layout.dim``) and of the
            unreduced loss, which the model weights per part.
        raw_action_dims: action dimensions the objective needs in their own units (real
            rotations, say); the processor factory leaves them un-normalized.
    """

    layout: ClassVar[OutputLayout] = EE_LAYOUT
    raw_action_dims: ClassVar[tuple[slice, ...]] = ()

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
