"""The simulator suites that ``pfm-record`` records and ``pfm-benchmark`` compares on.

A suite is a family of tasks behind one env class: our Panda tasks (``panda``) and Meta-World's
50 (``metaworld``). It says what the recorder, the recording file and the benchmark need to
know of them, so that none of those names an env class:

- the tasks, the benchmark's task list and the camera of the image baseline;
- the env class, its cloud defaults (a :class:`CloudSettings` type) and how to make the
  time-limited env lerobot-eval makes;
- the names of the state and action components (the dataset's feature names, from which the
  policy reads its action layout);
- which env arguments shape the policy's inputs (recorded beside the demos) and the
  ``lerobot-eval --env.*`` flags that rebuild them (:meth:`Suite.env_flags`);
- what a random action is (the chance level).

Every env of a suite has ``reset(seed=...)``, ``step``, ``expert_action()`` (its scripted
expert), ``advance(action)`` (physics only, returns success), ``episode_steps`` and
``task_description``. Reading this module loads neither MuJoCo nor Meta-World (the env
classes are imported on first use).
"""

from __future__ import annotations

import importlib
import inspect
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings, draccus_value
from lerobot_pointflowmatch.envs.metaworld import defaults as metaworld_defaults
from lerobot_pointflowmatch.envs.metaworld import tasks as metaworld_tasks
from lerobot_pointflowmatch.envs.metaworld.defaults import MetaWorldCloudSettings
from lerobot_pointflowmatch.envs.panda.tasks import TASKS as PANDA_TASKS
from lerobot_pointflowmatch.envs.panda.tasks import check_task as check_panda_task
from lerobot_pointflowmatch.geometry.layout import EE_GRIPPER, EE_NAMES, EE_ROT6D
from lerobot_pointflowmatch.geometry.rotations import matrix_to_rot6d_np, random_rotation_np

# Env arguments that do not change how the policy's inputs are made (where the cloud is put,
# the video, and the time limit are for LeRobot's evaluation, not for the policy).
NOT_OBSERVATION = (
    "render_mode",
    "cloud_key",
    "video_camera",
    "video_size",
    "video_in_observation",
    "video_episodes",
    "cloud",
    "cloud_fields",
)


class Suite(ABC):
    """A family of simulated tasks (see the module docstring). A subclass declares the class
    attributes below and writes what differs: its tasks, a random action, its own flags."""

    name: str
    env_type: str  # its lerobot-eval --env.type
    image_camera: str  # the camera whose RGB image the image-based baseline reads
    env_target: str  # "module:Class" of its env, imported on first use (MuJoCo, Meta-World)
    make_env_target: str  # "module:function" making the time-limited env lerobot-eval makes
    cloud_type: type[CloudSettings]  # its cloud defaults
    state_names: tuple[str, ...]  # the dataset's names of the state's components ...
    action_names: tuple[str, ...]  # ... and of the action's (they declare the policy's layout)
    benchmark_tasks: tuple[str, ...]
    # Env arguments recorded beside the demos that have no --env flag: evaluating such demos
    # needs them at the env's defaults (env_flags refuses otherwise).
    unflagged: tuple[str, ...] = ()
    not_observation: tuple[str, ...] = NOT_OBSERVATION

    @property
    @abstractmethod
    def tasks(self) -> tuple[str, ...]: ...

    @abstractmethod
    def check_task(self, task: str) -> str:
        """The task's name as the suite spells it; a ValueError naming the known ones."""

    @abstractmethod
    def random_action(self, rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """One random action; ``low``/``high``: the box the demos' actions span."""

    def _suite_flags(self, settings: dict[str, Any]) -> list[str]:
        """The suite's own ``--env.*`` flags, of the settings it pops from ``settings``."""
        return []

    # ------------------------------------------------------------------ shared

    def env_class(self) -> type:
        return _import(self.env_target)

    def make_env(self, task: str, **kwargs: Any):
        """The env lerobot-eval makes (the registered gym id's entry point, in its time limit)."""
        return _import(self.make_env_target)(task, **kwargs)

    def env_defaults(self) -> dict[str, Any]:
        """The env class's argument defaults, tuples as JSON gives them back (lists)."""
        return {
            name: jsonable(p.default)
            for name, p in inspect.signature(self.env_class()).parameters.items()
            if p.default is not inspect.Parameter.empty
        }

    def env_flags(self, settings: dict[str, Any], images: bool = True) -> list[str]:
        """The ``lerobot-eval`` flags (``--env.type=...``, ``--env.*``) that rebuild the env of a
        recording's settings (:func:`~lerobot_pointflowmatch.data.recording_settings.resolve_env_settings`).

        Args:
            images: also ask for the recorded RGB images (an image-based policy needs them; a
                point-cloud policy does not, and rendering them costs time).
        Raises:
            ValueError: a setting with no flag (one nobody mapped, or one of :attr:`unflagged`
                away from its default): evaluating would make other clouds than the demos'.
        """
        s = {k: v for k, v in settings.items() if k != "suite"}
        flags = [
            f"--env.type={self.env_type}",
            f"--env.task={s.pop('task')}",
            *self._suite_flags(s),
            *self.cloud_type.from_dict(s.pop("cloud")).cli_flags("--env.cloud."),
        ]
        image_height, image_width = s.pop("image_size")
        image_cameras = s.pop("image_cameras")
        if images and image_cameras:
            flags += [
                f"--env.image_cameras={draccus_value(image_cameras)}",
                f"--env.image_height={image_height}",
                f"--env.image_width={image_width}",
            ]
        defaults = self.env_defaults()
        for name in self.unflagged:
            if name in s and jsonable(s.pop(name)) != defaults[name]:
                raise ValueError(
                    f"the recording's {name} is not the {self.env_type} env's default, and "
                    f"--env.type={self.env_type} has no flag for it."
                )
        if s:  # a new env argument nobody mapped: fail here rather than evaluate on other clouds
            raise ValueError(f"no --env.* flag for the recording setting(s) {sorted(s)}.")
        return flags


class PandaSuite(Suite):
    """Our simulated Franka Panda's tasks (:mod:`lerobot_pointflowmatch.envs.panda.tasks`): 10-D
    end-effector state and absolute pose actions."""

    name = "panda"
    env_type = "panda_pointcloud"
    image_camera = "front"
    env_target = "lerobot_pointflowmatch.envs.panda.env:PandaPointCloudEnv"
    make_env_target = "lerobot_pointflowmatch.envs.panda.registration:make_panda_env"
    cloud_type = CloudSettings
    state_names = action_names = EE_NAMES  # absolute end-effector targets, in the state's layout
    benchmark_tasks = ("open_drawer", "unplug_charger", "close_door", "open_box")
    not_observation = (*NOT_OBSERVATION, "scene_config")

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(PANDA_TASKS)  # read anew: register_task() adds tasks

    def check_task(self, task: str) -> str:
        return check_panda_task(task)

    def random_action(self, rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """xyz uniform in the demos' box, a uniformly random rotation, a random opening."""
        action = rng.uniform(low, high)
        action[EE_ROT6D] = matrix_to_rot6d_np(random_rotation_np(rng))
        action[EE_GRIPPER] = rng.uniform()
        return action

    def _suite_flags(self, settings: dict[str, Any]) -> list[str]:
        control_hz = float(settings.pop("control_hz"))
        if not control_hz.is_integer():  # PandaPointCloudEnvConfig.fps is an int
            raise ValueError(f"control_hz {control_hz} has no --env.fps equivalent (an integer).")
        depth_images = settings.pop("depth_images", False)
        depth_noise = settings.pop("depth_noise", "none")
        return [
            f"--env.fps={int(control_hz)}",
            *(["--env.depth_images=true"] if depth_images else []),
            *([f"--env.depth_noise={depth_noise}"] if depth_noise != "none" else []),
        ]


class MetaWorldSuite(Suite):
    """Meta-World v3's 50 tasks (:mod:`lerobot_pointflowmatch.envs.metaworld`), observed as DP3
    observes them: 9-D state, 4-D delta actions in [-1, 1]."""

    name = "metaworld"
    env_type = "metaworld_pointcloud"
    image_camera = "corner2"  # DP3's camera, which LeRobot's Meta-World env also renders
    env_target = "lerobot_pointflowmatch.envs.metaworld.env:MetaWorldPointCloudEnv"
    make_env_target = "lerobot_pointflowmatch.envs.metaworld.registration:make_metaworld_env"
    cloud_type = MetaWorldCloudSettings
    state_names, action_names = metaworld_defaults.STATE_NAMES, metaworld_defaults.ACTION_NAMES
    benchmark_tasks = metaworld_tasks.BENCHMARK_TASKS
    unflagged = ("camera_pos", "crop_boxes", "draw_sites")
    not_observation = (*NOT_OBSERVATION, "episode_steps")
    tasks = metaworld_tasks.TASKS

    def check_task(self, task: str) -> str:
        return metaworld_tasks.canonical_task(task)

    def random_action(self, rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """Uniform in Meta-World's whole action box [-1, 1]^4 (any command is a valid one)."""
        return rng.uniform(-1.0, 1.0, size=len(self.action_names))


SUITES: dict[str, Suite] = {suite.name: suite for suite in (PandaSuite(), MetaWorldSuite())}


def get_suite(name: str) -> Suite:
    """The suite called ``name``; a ValueError naming the known ones."""
    if name not in SUITES:
        raise ValueError(f"Unknown suite {name!r}; choose one of {sorted(SUITES)}.")
    return SUITES[name]


def _import(target: str):
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)


def jsonable(value: Any) -> Any:
    """Tuples (nested too) as lists: what a value is once written to JSON and read back."""
    if isinstance(value, (tuple, list)):
        return [jsonable(v) for v in value]
    return value
