"""How a recorded dataset's clouds were made, saved beside it so evaluation can make them alike.

``pfm-record`` writes ``meta/pfm_recording.json``: the task, the seed and every
:class:`~lerobot_pointflowmatch.envs.panda_env.PandaPointCloudEnv` setting that shapes an
observation: how the clouds are made (``cloud``, a
:class:`~lerobot_pointflowmatch.envs.cloud_settings.CloudSettings`), the RGB images and the
control rate. :func:`eval_env_flags` turns it into the ``lerobot-eval --env.*`` flags that rebuild
that environment. Why: a cloud made differently at evaluation time (the table kept, other
cameras, a voxel grid) is a distribution shift no policy reports; it just fails.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
from pathlib import Path
from typing import Any

from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings, draccus_value

RECORDING_FILE = Path("meta") / "pfm_recording.json"

# PandaPointCloudEnv arguments that do not change how the policy's inputs are made (where the
# cloud is put, and the video frames, are for LeRobot's evaluation, not for the policy).
_NOT_OBSERVATION = (
    "render_mode",
    "scene_config",
    "cloud_key",
    "video_camera",
    "video_size",
    "video_in_observation",
)


def resolve_env_settings(task: str, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every observation-shaping argument of ``PandaPointCloudEnv(task, **env_kwargs)``, defaults
    filled, with the cloud settings as ``cloud`` (:meth:`CloudSettings.to_dict`).

    Tuples become lists, so the result is what JSON gives back.
    """
    from lerobot_pointflowmatch.envs.panda_env import PandaPointCloudEnv

    kwargs = dict(env_kwargs or {})
    cloud_fields = {f.name for f in dataclasses.fields(CloudSettings)}
    overrides = {k: kwargs.pop(k) for k in list(kwargs) if k in cloud_fields}
    cloud = CloudSettings.of(kwargs.pop("cloud", None))
    if overrides:
        cloud = CloudSettings.from_dict(cloud.to_dict() | overrides)
    bound = inspect.signature(PandaPointCloudEnv).bind(task, **kwargs)
    bound.apply_defaults()
    if bound.arguments.get("cloud_fields"):  # a typo is not silently recorded
        raise TypeError(f"PandaPointCloudEnv has no argument(s) {sorted(bound.arguments['cloud_fields'])}.")
    settings = {
        k: v for k, v in bound.arguments.items() if k not in (*_NOT_OBSERVATION, "cloud", "cloud_fields")
    }
    settings = {k: list(v) if isinstance(v, tuple) else v for k, v in settings.items()}
    return {"task": settings.pop("task"), "cloud": cloud.to_dict(), **settings}


# The cloud settings of files written before they had a type of their own (flat in ``env``).
_FLAT_CLOUD_KEYS = ("cameras", "num_points", "voxel_size", "table_clearance", "use_color", "sampling")


def upgrade_env_settings(env: dict[str, Any]) -> dict[str, Any]:
    """A recording file's ``env`` entry in today's form: older files kept the cloud settings
    flat beside the others (and the depth size as ``camera_size``); they move into ``cloud``."""
    if "cloud" in env:
        return env
    env = dict(env)
    cloud = {k: env.pop(k) for k in _FLAT_CLOUD_KEYS if k in env}
    if "camera_size" in env:
        cloud["camera_height"], cloud["camera_width"] = env.pop("camera_size")
    return {"task": env.pop("task"), "cloud": CloudSettings.of(cloud).to_dict(), **env}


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
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: its cloud settings are not valid ({error}).") from None
    return record


def eval_env_flags(settings: dict[str, Any], images: bool = True) -> list[str]:
    """The ``lerobot-eval`` flags (``--env.type=panda_pointcloud``, ``--env.*``) of a recording's env.

    Args:
        settings: the ``env`` entry of :func:`read_recording_settings` (or :func:`resolve_env_settings`).
        images: also ask for the recorded RGB images (an image-based policy needs them; a
            point-cloud policy does not, and rendering them costs time).
    """
    s = dict(upgrade_env_settings(settings))
    control_hz = float(s.pop("control_hz"))
    if not control_hz.is_integer():  # PandaPointCloudEnvConfig.fps is an int
        raise ValueError(f"control_hz {control_hz} has no --env.fps equivalent (an integer).")
    flags = [
        "--env.type=panda_pointcloud",
        f"--env.task={s.pop('task')}",
        f"--env.fps={int(control_hz)}",
        *CloudSettings.from_dict(s.pop("cloud")).cli_flags("--env.cloud."),
    ]
    image_height, image_width = s.pop("image_size")
    image_cameras = s.pop("image_cameras")
    if images and image_cameras:
        flags += [
            f"--env.image_cameras={draccus_value(image_cameras)}",
            f"--env.image_height={image_height}",
            f"--env.image_width={image_width}",
        ]
    if s:  # a new env argument nobody mapped: fail here rather than evaluate on a different cloud
        raise ValueError(f"no --env.* flag for the recording setting(s) {sorted(s)}.")
    return flags
