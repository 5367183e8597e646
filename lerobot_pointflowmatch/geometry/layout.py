"""Action layouts: what each action dimension is, as an ordered list of typed blocks.

A block is one of three kinds:

- ``euclidean``: any width (joint positions, an xyz position, deltas); flowed as a vector,
  unnormalized and passed on as it is;
- ``rot6d``: 6 wide, the first two columns of a rotation matrix (Zhou et al., 2019), see
  :mod:`.rotations`; orthonormalized after sampling, and flowed on SO(3) by ``cfm_so3``;
- ``gripper``: 1 wide, clipped to its range after sampling.

The policy's ``action_layout`` spells a layout as comma-separated blocks::

    NAME:WIDTH        a Euclidean block, e.g. "joints:6", "xyz:3", "delta_xyz:3"
    [NAME:]rot6d      a rotation block (the name defaults to "rot6d")
    [NAME:]gripper    a gripper block (the name defaults to "gripper")

each optionally followed by ``*WEIGHT``, its weight in the loss (default 1 per dimension,
0.1 for a gripper: the paper's 10 : 10 : 1 for xyz, rot6d and gripper; the loss is the
weighted mean, so only ratios matter). Examples: our end effector ``"xyz:3, rot6d, gripper"``;
Meta-World ``"delta_xyz:3, gripper"``; a bimanual rig
``"left_xyz:3, left_rot:rot6d, left_gripper:gripper, right_xyz:3, right_rot:rot6d, right_gripper:gripper"``.

A dataset declares its layout through the names of its ``action`` feature
(:meth:`ActionLayout.from_names`): ``<p>r11 <p>r21 <p>r31 <p>r12 <p>r22 <p>r32`` in a row is a
rot6d block, ``<p>gripper_open`` a gripper block, ``<p>x <p>y <p>z`` an xyz block, anything
else Euclidean. ``pfm-record`` writes :data:`EE_NAMES`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

EUCLIDEAN, ROT6D, GRIPPER = "euclidean", "rot6d", "gripper"
ROTVEC = "rotvec"  # an SO(3) tangent vector: cfm_so3's velocity output for a rot6d block
KINDS = (EUCLIDEAN, ROT6D, GRIPPER)
FIXED_WIDTHS = {ROT6D: 6, GRIPPER: 1, ROTVEC: 3}
DEFAULT_WEIGHTS = {EUCLIDEAN: 1.0, ROT6D: 1.0, GRIPPER: 0.1}

# Our 10-D end effector (pfm-record's state and action): xyz (3), rot6d (6), gripper open (1).
# rot6d's names are the matrix's entries, row then column, first column first.
ROT6D_NAMES = ("r11", "r21", "r31", "r12", "r22", "r32")
GRIPPER_NAME = "gripper_open"
EE_NAMES = ("x", "y", "z", *ROT6D_NAMES, GRIPPER_NAME)
EE_SPEC = "xyz:3, rot6d, gripper"
EE_DIM = len(EE_NAMES)

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


class LayoutError(ValueError):
    """An action layout that cannot be parsed, or that does not fit the action."""


@dataclass(frozen=True)
class Block:
    """One block of an action layout.

    Attributes:
        name: unique within its layout; the loss logs ``loss_<name>``.
        kind: ``euclidean``, ``rot6d``, ``gripper`` (or ``rotvec`` in a network output).
        start: its first dimension.
        width: how many dimensions it spans.
        weight: its per-dimension weight in the loss.
    """

    name: str
    kind: str
    start: int
    width: int
    weight: float

    @property
    def dims(self) -> slice:
        """The block's dimensions, a slice of the action's last axis."""
        return slice(self.start, self.start + self.width)

    def spec(self) -> str:
        """This block in the layout spelling (module docstring)."""
        head = f"{self.name}:{self.width}" if self.kind == EUCLIDEAN else self.kind
        if self.kind != EUCLIDEAN and self.name != self.kind:
            head = f"{self.name}:{self.kind}"
        if self.weight != DEFAULT_WEIGHTS.get(self.kind, 1.0):
            head += f"*{self.weight:g}"
        return head


@dataclass(frozen=True)
class ActionLayout:
    """An ordered tuple of :class:`Block` covering dimensions 0 .. dim - 1 without gaps."""

    blocks: tuple[Block, ...]

    # ---------------------------------------------------------------- building
    @classmethod
    def from_blocks(cls, blocks: Sequence[tuple[str, str, int, float]]) -> ActionLayout:
        """Lay ``(name, kind, width, weight)`` blocks end to end."""
        out, start = [], 0
        for name, kind, width, weight in blocks:
            out.append(Block(name, kind, start, width, weight))
            start += width
        layout = cls(tuple(out))
        layout._check()
        return layout

    @classmethod
    def parse(cls, spec: str) -> ActionLayout:
        """Read the layout spelling of the module docstring.

        Raises:
            LayoutError: naming the block that is wrong and why.
        """
        if not spec or not spec.strip():
            raise LayoutError("The action layout is empty; declare at least one block, e.g. 'action:7'.")
        blocks, seen = [], set()
        for raw in spec.split(","):
            text = raw.strip()
            head, _, weight_text = text.partition("*")
            name, _, kind = head.strip().rpartition(":")
            name, kind = name.strip(), kind.strip()
            width: int | None = None
            if kind.isdigit():  # NAME:WIDTH
                kind, width = EUCLIDEAN, int(kind)
                if not name:
                    raise LayoutError(f"Block '{text}': a Euclidean block needs a name ('NAME:{width}').")
            elif kind in (ROT6D, GRIPPER):
                name = name or kind
                width = FIXED_WIDTHS[kind]
            else:
                raise LayoutError(
                    f"Block '{text}': expected 'NAME:WIDTH', '[NAME:]rot6d' or '[NAME:]gripper' (a block's "
                    "width, e.g. 'joints:6', or one of the kinds rot6d and gripper)."
                )
            if name in seen and name == kind:  # a second bare 'rot6d' / 'gripper'
                name = f"{kind}_{sum(b[1] == kind for b in blocks) + 1}"
            seen.add(name)
            try:
                weight = float(weight_text) if weight_text.strip() else DEFAULT_WEIGHTS[kind]
            except ValueError:
                raise LayoutError(
                    f"Block '{text}': weight '{weight_text.strip()}' is not a number."
                ) from None
            blocks.append((name, kind, width, weight))
        return cls.from_blocks(blocks)

    @classmethod
    def euclidean(cls, dim: int, name: str = "action") -> ActionLayout:
        """The default: every dimension Euclidean, one block."""
        return cls.from_blocks([(name, EUCLIDEAN, dim, DEFAULT_WEIGHTS[EUCLIDEAN])])

    @classmethod
    def from_names(cls, names: Sequence[str]) -> ActionLayout:
        """The layout a dataset declares through its action names (module docstring).

        Runs of names that are neither rotation nor gripper form Euclidean blocks; with no
        rotation and no gripper names at all, the result is :meth:`euclidean`.
        """
        names = [str(n) for n in names]
        blocks: list[tuple[str, str, int, float]] = []
        run: list[str] = []

        def close_run() -> None:
            if run:
                prefix = run[0][:-1]
                if [n[len(prefix) :] for n in run] == ["x", "y", "z"] and all(
                    n.startswith(prefix) for n in run
                ):
                    name = f"{prefix}xyz"
                else:
                    name = f"{EUCLIDEAN}{sum(b[1] == EUCLIDEAN for b in blocks)}"
                blocks.append((name, EUCLIDEAN, len(run), DEFAULT_WEIGHTS[EUCLIDEAN]))
                run.clear()

        i = 0
        while i < len(names):
            name = names[i]
            prefix = name[: -len(ROT6D_NAMES[0])] if name.endswith(ROT6D_NAMES[0]) else None
            if prefix is not None and names[i : i + 6] == [prefix + r for r in ROT6D_NAMES]:
                close_run()
                blocks.append((f"{prefix}{ROT6D}", ROT6D, 6, DEFAULT_WEIGHTS[ROT6D]))
                i += 6
            elif name.endswith(GRIPPER_NAME):
                close_run()
                blocks.append(
                    (f"{name[: -len(GRIPPER_NAME)]}{GRIPPER}", GRIPPER, 1, DEFAULT_WEIGHTS[GRIPPER])
                )
                i += 1
            else:
                run.append(name)
                i += 1
        if not any(b[1] != EUCLIDEAN for b in blocks):
            return cls.euclidean(len(names))
        close_run()
        return cls.from_blocks(blocks)

    # ---------------------------------------------------------------- reading
    @property
    def dim(self) -> int:
        """Dimensions the layout covers."""
        return sum(b.width for b in self.blocks)

    def of_kind(self, kind: str) -> tuple[Block, ...]:
        """The blocks of one kind, in order."""
        return tuple(b for b in self.blocks if b.kind == kind)

    def dims_of(self, kind: str) -> tuple[slice, ...]:
        """The slices of the blocks of one kind."""
        return tuple(b.dims for b in self.of_kind(kind))

    def weights(self) -> Tensor:
        """(dim,) each dimension's loss weight."""
        return torch.cat([torch.full((b.width,), float(b.weight)) for b in self.blocks])

    def spec(self) -> str:
        """The layout spelling; ``ActionLayout.parse(layout.spec()) == layout``."""
        return ", ".join(b.spec() for b in self.blocks)

    def __str__(self) -> str:
        return self.spec()

    def _check(self) -> None:
        names = [b.name for b in self.blocks]
        for b in self.blocks:
            if not _NAME.match(b.name):
                raise LayoutError(
                    f"Block name '{b.name}' must start with a letter and hold only letters, digits, _ . -"
                )
            if b.width < 1:
                raise LayoutError(f"Block '{b.name}' has width {b.width}; a block is at least 1 wide.")
            fixed = FIXED_WIDTHS.get(b.kind)
            if fixed is not None and b.width != fixed:
                raise LayoutError(f"Block '{b.name}' of kind {b.kind} must be {fixed} wide, got {b.width}.")
            if not b.weight >= 0 or b.weight == float("inf"):
                raise LayoutError(f"Block '{b.name}' has loss weight {b.weight}; it must be finite and >= 0.")
            if names.count(b.name) > 1:
                raise LayoutError(f"Block name '{b.name}' is used twice; names must be unique.")
        if not any(b.weight > 0 for b in self.blocks):
            raise LayoutError("Every block has loss weight 0; at least one must count.")


EE_LAYOUT = ActionLayout.parse(EE_SPEC)
# Where the end effector's parts sit (the simulator indexes its states and actions with these).
EE_XYZ, EE_ROT6D, EE_GRIPPER = (block.dims for block in EE_LAYOUT.blocks)


def action_names(feature: dict) -> list[str] | None:
    """The per-dimension names of a dataset feature (LeRobot stores a list, or a dict of lists)."""
    names = feature.get("names")
    if isinstance(names, dict):
        names = [
            n for group in names.values() for n in (group if isinstance(group, list | tuple) else [group])
        ]
    if not isinstance(names, list | tuple):
        return None
    return [str(n) for n in names]
