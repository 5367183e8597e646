"""The interface every training objective implements, and the config each one owns.

An objective is two classes in one module: a small dataclass of its settings, registered under
its name (``@ObjectiveConfig.register_subclass("cfm")``: that is the registry entry, and
``--policy.objective.type=cfm`` picks it), and the :class:`FlowObjective` it builds, which
turns clean action sequences into a regression loss and draws sequences from a trained network;
``class EuclideanCFM(FlowObjective, config=CFMConfig)`` links the two.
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

from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.geometry.layout import EE_LAYOUT, ActionLayout


class VelocityNet(Protocol):
    """The network an objective trains: ``(x (B, H, D), time (B,), cond (B, C)) -> (B, H, O)``,
    with ``O = output_layout.dim`` of the objective (usually D).

    ``time`` is whatever the objective feeds it (a scaled continuous time for flow
    matching, an integer timestep for diffusion).
    """

    def __call__(self, x: Tensor, time: Tensor, cond: Tensor) -> Tensor: ...


@dataclass
class ObjectiveConfig(draccus.ChoiceRegistry, ABC):
    """The settings of one objective, nested in the policy config as ``objective``.

    ``--policy.objective.type=<name>`` picks the objective (``cfm`` when not given),
    ``--policy.objective.<field>=...`` sets one of its fields; a saved ``config.json`` holds
    ``"objective": {"type": ..., <fields>}``. An unknown name in a config file, and the
    :meth:`problems` of the fields (which the policy config raises), are a
    :class:`~lerobot_pointflowmatch.errors.ConfigError`.
    """

    @classmethod
    def default_choice_name(cls) -> str | None:
        return "cfm"

    @classmethod
    def get_choice_class(cls, name: str) -> type[ObjectiveConfig]:
        """The config class registered as ``name``; an unknown name is a :class:`ConfigError`
        listing the registered ones (draccus would only say it found no choice class)."""
        known = cls.get_known_choices()
        if name not in known:
            raise ConfigError(
                f"objective.type={name!r} is unknown; choose one of {sorted(known)} "
                "(--policy.objective.type=...)."
            )
        return known[name]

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

    def layout_problems(self, layout: ActionLayout) -> list[str]:
        """What keeps this objective from flowing actions of ``layout`` (each a sentence)."""
        return []

    def raw_action_dims(self, layout: ActionLayout) -> tuple[slice, ...]:
        """Action dimensions this objective needs in their own units (real rotations, say); the
        processor factory leaves them un-normalized."""
        return ()

    # The objective these settings are for (a FlowObjective subclass), set by its class statement
    # (FlowObjective's config=). Typed Any: in this class's namespace ``type`` is the property.
    objective_class: ClassVar[Any] = None

    def build(self, layout: ActionLayout) -> FlowObjective:
        """The objective these settings describe, for actions of ``layout``."""
        if self.objective_class is None:
            raise TypeError(
                f"objective '{self.type}' has no FlowObjective; declare one as "
                f"class MyObjective(FlowObjective, config={type(self).__name__})."
            )
        return self.objective_class(self, layout)


def check_config(config: ObjectiveConfig, layout: ActionLayout | None = None) -> None:
    """Raise a :class:`ConfigError` listing ``config.problems()`` (and its problems with
    ``layout``), if any."""
    problems = config.problems() + (config.layout_problems(layout) if layout is not None else [])
    if problems:
        raise ConfigError.listing(f"objective '{config.type}'", problems)


def unknown_choice(field: str, value: Any, allowed: tuple[str, ...]) -> list[str]:
    """``[message]`` when ``value`` is not one of ``allowed``, else ``[]``."""
    if value in allowed:
        return []
    return [f"objective.{field}={value!r} is unknown; choose one of {allowed}."]


class FlowObjective(ABC):
    """A generative objective over action sequences of shape (B, H, D).

    A subclass names its settings' class, ``class DDIM(FlowObjective, config=DDIMConfig)``, so
    that ``DDIMConfig().build(layout)`` makes a DDIM and ``DDIM()`` takes DDIMConfig's defaults.

    Args:
        config: its settings (None: the defaults of its config class).
        layout: the blocks of the D action dimensions (default the 10-D end effector).

    Attributes:
        action_layout: ``layout``.
        output_layout: the blocks of the network output (its width is ``output_layout.dim``)
            and of the unreduced loss, which the model weights per block. The action layout
            itself unless the objective outputs something else (cfm_so3 predicting velocities:
            an angular velocity for each rot6d block).
    """

    config_class: ClassVar[type[ObjectiveConfig]]

    def __init_subclass__(cls, config: type[ObjectiveConfig] | None = None, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if config is not None:
            cls.config_class = config
            config.objective_class = cls

    def __init__(self, config: ObjectiveConfig | None = None, layout: ActionLayout = EE_LAYOUT):
        config = config if config is not None else self.config_class()
        check_config(config, layout)
        self.config = config
        self.action_layout = layout
        self.output_layout = layout

    @abstractmethod
    def loss(self, net: VelocityNet, actions: Tensor, cond: Tensor) -> Tensor:
        """Per-element regression loss for one batch.

        Args:
            net: the network being trained.
            actions: (B, H, D) clean (normalized) action sequences.
            cond: (B, C) condition.
        Returns:
            (B, H, output_layout.dim) unreduced loss; the caller weights its blocks and reduces it.
        """

    @torch.no_grad()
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
            shape: (H, D) of one sequence; D must be the action layout's width.
            num_steps: k, the number of network evaluations.
            generator: optional RNG for the initial noise (global RNG when None).
        Returns:
            (B, H, D) action sequences in normalized space.
        """
        horizon, dim = shape
        if dim != self.action_layout.dim:
            raise ValueError(
                f"{type(self).__name__} samples actions of layout '{self.action_layout}' "
                f"({self.action_layout.dim} dims), got shape {tuple(shape)}."
            )
        return self.draw(net, cond, Draw(cond.shape[0], horizon, num_steps, generator))

    @abstractmethod
    def draw(self, net: VelocityNet, cond: Tensor, request: Draw) -> Tensor:
        """(B, H, D) normalized samples for ``request``; :meth:`sample` checked the shape."""


class Draw(NamedTuple):
    """What :meth:`FlowObjective.sample` asks an objective to draw: ``batch`` sequences of
    ``horizon`` steps in ``num_steps`` network evaluations, noise from ``generator``."""

    batch: int
    horizon: int
    num_steps: int
    generator: torch.Generator | None = None
