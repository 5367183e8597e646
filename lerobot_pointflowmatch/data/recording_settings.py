"""How a recorded dataset's clouds were made, saved beside it so evaluation can make them alike.

``pfm-record`` writes ``meta/pfm_recording.json``: the suite, the task, the seed and every
setting of the suite's env (:mod:`~lerobot_pointflowmatch.envs.suites`) that shapes an
observation: how the clouds are made (``cloud``, a
:class:`~lerobot_pointflowmatch.envs.cloud_settings.CloudSettings`), the RGB images, the
Panda's control rate, Meta-World's camera position and crop. :func:`eval_env_flags` turns it
into the ``lerobot-eval --env.*`` flags that rebuild that environment. Why: a cloud made
differently at evaluation time (the table kept, other cameras, a voxel grid) is a distribution
shift no policy reports; it just fails.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
from pathlib import Path
from typing import Any

from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings
from lerobot_pointflowmatch.envs.suites import get_suite, jsonable
from lerobot_pointflowmatch.errors import ConfigError

RECORDING_FILE = Path("meta") / "pfm_recording.json"


def resolve_env_settings(
    task: str, env_kwargs: dict[str, Any] | None = None, suite: str = "panda"
) -> dict[str, Any]:
    """Every observation-shaping argument of the suite's env made as ``Env(task, **env_kwargs)``,
    defaults filled: ``suite``, ``task``, the cloud settings as ``cloud``
    (:meth:`CloudSettings.to_dict`, with the suite's defaults) and the rest
    (:attr:`Suite.not_observation` left out).

    Tuples become lists, so the result is what JSON gives back.
    """
    the_suite = get_suite(suite)
    task = the_suite.check_task(task)
    kwargs = dict(env_kwargs or {})
    cloud_type = the_suite.cloud_type
    cloud_fields = {f.name for f in dataclasses.fields(cloud_type)}
    overrides = {k: kwargs.pop(k) for k in list(kwargs) if k in cloud_fields}
    cloud = kwargs.pop("cloud", None)
    cloud = cloud_type.from_dict(cloud.to_dict() if isinstance(cloud, CloudSettings) else dict(cloud or {}))
    if overrides:
        cloud = cloud_type.from_dict(cloud.to_dict() | overrides)
    env_class = the_suite.env_class()
    bound = inspect.signature(env_class).bind(task, **kwargs)
    bound.apply_defaults()
    if bound.arguments.get("cloud_fields"):  # a typo is not silently recorded
        raise TypeError(f"{env_class.__name__} has no argument(s) {sorted(bound.arguments['cloud_fields'])}.")
    settings = {k: v for k, v in bound.arguments.items() if k not in the_suite.not_observation}
    settings = {k: jsonable(v) for k, v in settings.items()}
    return {"suite": suite, "task": settings.pop("task"), "cloud": cloud.to_dict(), **settings}


# The cloud settings of files written before they had a type of their own (flat in ``env``).
_FLAT_CLOUD_KEYS = ("cameras", "num_points", "voxel_size", "table_clearance", "use_color", "sampling")


def upgrade_env_settings(env: dict[str, Any]) -> dict[str, Any]:
    """A recording file's ``env`` entry in today's form: older files kept the cloud settings
    flat beside the others (and the depth size as ``camera_size``); they move into ``cloud``."""
    env = dict(env)
    env.setdefault("suite", "panda")  # files from before Meta-World are Panda recordings
    if "cloud" in env:
        return env
    cloud = {k: env.pop(k) for k in _FLAT_CLOUD_KEYS if k in env}
    if "camera_size" in env:
        cloud["camera_height"], cloud["camera_width"] = env.pop("camera_size")
    return {
        "suite": env.pop("suite"),
        "task": env.pop("task"),
        "cloud": CloudSettings.of(cloud).to_dict(),
        **env,
    }


def write_recording_settings(root: str | Path, settings: dict[str, Any], **extra: Any) -> Path:
    """Write ``settings`` (from :func:`resolve_env_settings`) and ``extra`` to ``root/meta``."""
    from lerobot_pointflowmatch import __version__

    path = Path(root) / RECORDING_FILE
    record = {"env": settings, **extra, "package_version": __version__}
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def read_recording_settings(root: str | Path) -> dict[str, Any] | None:
    """The recording file of the dataset at ``root``; None when it has none (not made by pfm-record)."""
    path = Path(root) / RECORDING_FILE
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON ({error}).") from None
    if not isinstance(record, dict) or not isinstance(record.get("env"), dict) or "task" not in record["env"]:
        raise ValueError(f"{path} has no 'env' settings with a 'task'; it was not written by pfm-record.")
    try:
        record["env"] = upgrade_env_settings(record["env"])
    except (TypeError, ValueError, ConfigError) as error:
        raise ValueError(f"{path}: its cloud settings are not valid ({error}).") from None
    return record


def eval_env_flags(settings: dict[str, Any], images: bool = True) -> list[str]:
    """The ``lerobot-eval`` flags (``--env.type=<the suite's>``, ``--env.*``) of a recording's env.

    Args:
        settings: the ``env`` entry of :func:`read_recording_settings` (or :func:`resolve_env_settings`).
        images: also ask for the recorded RGB images (an image-based policy needs them; a
            point-cloud policy does not, and rendering them costs time).
    """
    settings = upgrade_env_settings(settings)
    return get_suite(settings["suite"]).env_flags(settings, images=images)
