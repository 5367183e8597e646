"""How an env makes its point clouds: one frozen settings type that every place takes.

The env (``PandaPointCloudEnv(task, cloud=...)``), its LeRobot EnvConfig (nested as ``cloud``:
``--env.cloud.<field>=...``), ``pfm-record`` (one flag per field, :func:`add_cloud_arguments`),
the recording file ``meta/pfm_recording.json`` (its ``cloud`` entry) and the benchmark all read
and write :class:`CloudSettings`, and the flags are made from its fields by one generic function
(:meth:`CloudSettings.cli_flags`): a field added here reaches every one of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from lerobot_pointflowmatch.errors import ConfigError

# The Panda scene's cameras whose depth forms the cloud by default (the paper's four).
DEFAULT_CAMERAS = ("front", "left_shoulder", "right_shoulder", "overhead")
SAMPLINGS = ("random", "fps")
# The point cloud keeps only points this far above the table top. The table is a fixed plane
# that says nothing about the task, and it is most of what the cameras see: at 256 points it
# took 83 % of the unplug_charger cloud, leaving 2 points on the charger.
TABLE_CLEARANCE = 0.005  # metres


@dataclass(frozen=True)
class CloudSettings:
    """How depth images become the policy's fixed-size cloud: (num_points, 3), or
    (num_points, 6) with ``use_color``.

    Attributes:
        cameras: cameras whose depth forms the cloud, at least one (the Panda scene's
            ``front``, ``left_shoulder``, ``right_shoulder``, ``overhead``, ``wrist``).
        camera_height, camera_width: depth image size in pixels, >= 1.
        num_points: points per cloud, >= 1.
        voxel_size: metres, > 0; None skips voxel downsampling.
        table_clearance: metres, >= 0; the cloud keeps points more than this above the table
            top (the crop box's floor is raised to it). None keeps the table.
        use_color: append rgb in [0, 1] to each point.
        sampling: ``random`` (from the env's seeded RNG) or ``fps`` (farthest point).

    Invalid settings raise :class:`~lerobot_pointflowmatch.errors.ConfigError`, one line
    listing every field at fault.
    """

    cameras: tuple[str, ...] = DEFAULT_CAMERAS
    camera_height: int = 128
    camera_width: int = 128
    num_points: int = field(default=256, metadata={"aliases": ("--points",)})
    voxel_size: float | None = None
    table_clearance: float | None = TABLE_CLEARANCE
    use_color: bool = field(default=False, metadata={"aliases": ("--color",)})
    sampling: str = "random"

    def __post_init__(self) -> None:
        object.__setattr__(self, "cameras", tuple(self.cameras))  # lists from JSON or draccus
        problems = self.problems()
        if problems:
            raise ConfigError.listing("cloud settings", problems)

    def problems(self) -> list[str]:
        """What is wrong, each a sentence naming the field."""
        problems = []
        if not self.cameras:
            problems.append("cameras is empty: at least one camera is needed for the point cloud.")
        if self.camera_height < 1 or self.camera_width < 1:
            problems.append(f"camera size {self.camera_height} x {self.camera_width} must be positive.")
        if self.num_points < 1:
            problems.append(f"num_points must be >= 1, got {self.num_points}.")
        if self.voxel_size is not None and not (self.voxel_size > 0 and math.isfinite(self.voxel_size)):
            problems.append(
                f"voxel_size must be > 0 metres (or None for no voxel grid), got {self.voxel_size}."
            )
        if self.table_clearance is not None and not (
            self.table_clearance >= 0 and math.isfinite(self.table_clearance)
        ):
            problems.append(
                "table_clearance must be >= 0 metres (or None to keep the table), got "
                f"{self.table_clearance}."
            )
        if self.sampling not in SAMPLINGS:
            problems.append(f"sampling must be one of {SAMPLINGS}, got {self.sampling!r}.")
        return problems

    @property
    def camera_size(self) -> tuple[int, int]:
        """(height, width) of the depth images."""
        return self.camera_height, self.camera_width

    # ------------------------------------------------------------------ as data
    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON gives them back (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CloudSettings:
        """The settings of :meth:`to_dict`; unknown keys are a ValueError naming them."""
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(
                f"unknown cloud setting(s) {unknown}; known: {[f.name for f in dataclasses.fields(cls)]}."
            )
        return cls(**data)

    @classmethod
    def of(cls, value: CloudSettings | Mapping[str, Any] | None) -> CloudSettings:
        """``value`` as settings: itself, from a mapping (:meth:`from_dict`), or the defaults."""
        if value is None:
            return cls()
        if isinstance(value, CloudSettings):
            return value
        return cls.from_dict(value)

    def cli_flags(self, prefix: str = "--env.cloud.") -> list[str]:
        """One ``<prefix><field>=<value>`` flag per field, in draccus' syntax (``null``, ``true``,
        ``[a,b]``): what rebuilds these settings from a LeRobot CLI."""
        return [f"{prefix}{f.name}={draccus_value(getattr(self, f.name))}" for f in dataclasses.fields(self)]


def draccus_value(value: Any) -> str:
    """A value as a draccus CLI flag takes it: ``null``, ``true``, ``[a,b]``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(str(v) for v in value) + "]"
    return str(value)


# ---------------------------------------------------------------------- argparse (pfm-record)
def add_cloud_arguments(
    parser: argparse.ArgumentParser, defaults: Mapping[str, type[CloudSettings]] | None = None
) -> None:
    """One ``--<field-name>`` option per :class:`CloudSettings` field (``--num-points``, also
    ``--points``; ``--voxel-size none``; ``--use-color`` / ``--no-use-color``). Options not given
    stay out of the namespace, so :func:`cloud_from_args` fills the type's own defaults.

    Args:
        defaults: {label: CloudSettings type} whose defaults the help lists (default: CloudSettings').
    """
    group = parser.add_argument_group("how the clouds are made (CloudSettings)")
    hints = typing.get_type_hints(CloudSettings)
    defaults = defaults or {"": CloudSettings}
    for f in dataclasses.fields(CloudSettings):
        flags = [f"--{f.name.replace('_', '-')}", *f.metadata.get("aliases", ())]
        kind, optional = _base_type(hints[f.name])
        shown = {label: draccus_value(getattr(cls(), f.name)) for label, cls in defaults.items()}
        common = {
            "dest": f"cloud_{f.name}",
            "default": argparse.SUPPRESS,
            "help": "default " + "; ".join(f"{label} {value}".strip() for label, value in shown.items()),
        }
        if kind is bool:
            group.add_argument(*flags, action=argparse.BooleanOptionalAction, **common)
        elif kind is tuple:
            group.add_argument(*flags, nargs="+", metavar=f.name.upper(), **common)
        else:
            parse = _nullable(kind) if optional else kind
            group.add_argument(*flags, type=parse, metavar=f.name.upper(), **common)


def cloud_argv(cloud: CloudSettings) -> list[str]:
    """The options of :func:`add_cloud_arguments` that describe ``cloud`` (its inverse)."""
    argv: list[str] = []
    for f in dataclasses.fields(cloud):
        flag, value = f"--{f.name.replace('_', '-')}", getattr(cloud, f.name)
        if isinstance(value, bool):
            argv.append(flag if value else f"--no-{f.name.replace('_', '-')}")
        elif isinstance(value, tuple):
            argv += [flag, *map(str, value)]
        else:
            argv += [flag, "none" if value is None else str(value)]
    return argv


def cloud_from_args(
    args: argparse.Namespace, settings_type: type[CloudSettings] = CloudSettings, **overrides: Any
) -> CloudSettings:
    """The settings :func:`add_cloud_arguments`' options describe (unset options: the defaults
    of ``settings_type``, a CloudSettings subclass with a suite's defaults; ``overrides`` win
    over both)."""
    values = vars(args)
    given = {
        f.name: values[f"cloud_{f.name}"]
        for f in dataclasses.fields(settings_type)
        if f"cloud_{f.name}" in values
    }
    return settings_type(**(given | overrides))


def _base_type(hint: Any) -> tuple[type, bool]:
    """(the type, whether None is allowed) of a field's annotation."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _base_type(inner[0])[0], True
    origin = typing.get_origin(hint)
    return (origin or hint), False


def _nullable(kind: type):
    def parse(text: str):
        return None if text.lower() in ("none", "null") else kind(text)

    parse.__name__ = kind.__name__
    return parse
