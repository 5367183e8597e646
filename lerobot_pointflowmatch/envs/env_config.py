"""What the plugin's LeRobot ``EnvConfig`` classes share: a task observed through a point cloud.

:class:`PointCloudEnvConfig` holds the fields every one of them has (task, rate, the cloud's
settings, RGB images for image-based baselines, videos) and builds from them LeRobot's
``features`` / ``features_map``, the common gym kwargs and LeRobot 0.7's ``sim_settings``. A
suite's config (``panda_pointcloud``, ``metaworld_pointcloud``) adds its defaults, its state
and action names and its own gym kwargs.

The env emits the cloud under :data:`compat.ENV_CLOUD_KEY`: ``pointcloud`` on LeRobot 0.6+,
which reaches the policy as ``observation.pointcloud`` with no rename map; ``environment_state``
on 0.4.4, whose lerobot-eval keeps only that, ``agent_pos``, ``pixels`` and ``robot_state``
(the policy's point-cloud input step moves it to ``observation.pointcloud``). Videos show the
video camera at ``video_height`` x ``video_width``; on 0.7, which records them from the first
RGB observation, the env returns that frame in ``pixels`` too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs import GYM_NAMESPACE
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.processor.steps import OBS_POINTCLOUD


@dataclass
class PointCloudEnvConfig(EnvConfig):
    """Base of the plugin's env configs (not registered itself; see the module docstring).

    Subclasses set the class attributes below and :meth:`suite_gym_kwargs`.

    An invalid setting raises :class:`~lerobot_pointflowmatch.errors.ConfigError` when the
    config is built (on the command line: while LeRobot parses it), one line naming the field
    and its fix; so does a cloud that the pretrained policy of the command line does not take
    (:meth:`check_policy_cloud`).
    """

    STATE_NAMES: ClassVar[tuple[str, ...]] = ()
    ACTION_NAMES: ClassVar[tuple[str, ...]] = ()
    CONTROL_MODE: ClassVar[str] = ""  # LeRobot 0.7's action semantics: "eef_pose", "delta"
    SEMANTICS: ClassVar[str] = ""
    ROBOT_TYPE: ClassVar[str | None] = None

    task: str = ""
    fps: int = 10
    cloud: CloudSettings = field(default_factory=CloudSettings)  # --env.cloud.<field>
    image_cameras: tuple[str, ...] = ()
    image_height: int = 128
    image_width: int = 128
    render_mode: str = "rgb_array"
    video_height: int = 256
    video_width: int = 256
    # Episodes (from the env's creation) whose video frames are rendered; later ones get a black
    # frame. lerobot-eval keeps the videos of its first 10 episodes, so 10 saves the rest of
    # the rendering (a third of a Meta-World step on the CPU). None: every episode.
    video_episodes: int | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def check(self) -> None:
        """Validate (and canonicalize) the suite's own fields; raise ConfigError naming the problem."""

    def check_policy_cloud(self) -> None:
        """Refuse clouds that the pretrained policy named on the command line cannot take.

        lerobot-eval and a fine-tuning lerobot-train name it with ``--policy.path`` (a local
        checkpoint or a Hub repository). When its ``config.json`` declares an
        ``observation.pointcloud`` input of shape (N, C), this env must make clouds of C
        channels, and of N points unless the policy samples every cloud to its own size
        (``cloud.num_points``; LeRobot 0.7's lerobot-eval still admits a checkpoint only on the
        shapes it declares). Otherwise a :class:`ConfigError` names the ``--env.cloud.*`` flags to
        set. Checked here, while LeRobot parses the command line, so that it is the CLI's last
        line: later, LeRobot 0.7 refuses the checkpoint with a traceback, and 0.4.4 and 0.6 run
        the policy on clouds of another density than it was trained on. No ``--policy.path``, or
        a policy without that input: nothing to check.
        """
        found = _pretrained_policy_cloud()
        if found is None:
            return
        path, (points, channels), samples = found
        flags = []
        if points != self.cloud.num_points and (not samples or compat.LINE == "0.7"):
            flags.append(f"--env.cloud.num_points={points}")
        if channels in (3, 6) and (channels == 6) != self.cloud.use_color:
            flags.append(f"--env.cloud.use_color={str(channels == 6).lower()}")
        if flags:
            made = (self.cloud.num_points, 6 if self.cloud.use_color else 3)
            raise ConfigError(
                f"The policy at {path} takes clouds of shape ({points}, {channels}) and this env makes "
                f"{made}: set {' '.join(flags)}."
            )

    def suite_gym_kwargs(self) -> dict:
        """The env arguments of the suite's own fields."""
        return {}

    def __post_init__(self) -> None:
        self.check()
        self.check_policy_cloud()
        point_dim = 6 if self.cloud.use_color else 3
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(self.ACTION_NAMES),)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(self.STATE_NAMES),)),
            # STATE, as LeRobot types the same cloud when it comes from a dataset.
            compat.ENV_CLOUD_KEY: PolicyFeature(
                type=FeatureType.STATE, shape=(self.cloud.num_points, point_dim)
            ),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE, compat.ENV_CLOUD_KEY: OBS_POINTCLOUD}
        for camera in self.image_cameras:
            key = f"pixels/{camera}"
            self.features[key] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.image_height, self.image_width, 3)
            )
            self.features_map[key] = f"{OBS_IMAGES}.{camera}"

    @property
    def package_name(self) -> str:
        return GYM_NAMESPACE  # importing it registers the gym ids

    @property
    def gym_kwargs(self) -> dict:
        return {
            "cloud": self.cloud.to_dict(),
            "image_cameras": tuple(self.image_cameras),
            "image_size": (self.image_height, self.image_width),
            "render_mode": self.render_mode,
            "cloud_key": compat.ENV_CLOUD_KEY,
            "video_size": (self.video_height, self.video_width),
            "video_in_observation": compat.VIDEO_FROM_OBSERVATION,
            "video_episodes": self.video_episodes,
            **self.suite_gym_kwargs(),
        }

    def sim_settings(self) -> dict:
        """LeRobot 0.7 builds its envs from this: our gym id and kwargs, the action semantics,
        the names of the state and action components, and the robot where one is named."""
        settings = compat.gym_sim_settings(
            gym_id=self.gym_id,
            gym_kwargs=self.gym_kwargs,
            task=self.task,
            fps=self.fps,
            control_mode=self.CONTROL_MODE,
            semantics=self.SEMANTICS,
            state_names=self.STATE_NAMES,
            action_names=self.ACTION_NAMES,
        )
        if self.ROBOT_TYPE:
            settings["robot_type"] = self.ROBOT_TYPE  # what a recorded dataset names its robot
        return settings


def _pretrained_policy_cloud() -> tuple[str, tuple[int, int], bool] | None:
    """(``--policy.path``, the (N, C) of its ``observation.pointcloud`` input, whether it samples
    every cloud to its ``cloud.num_points``), or None when the command line names no pretrained
    policy, or one whose config has no such input or cannot be read (LeRobot reports an
    unreadable policy itself, moments later)."""
    from lerobot.configs import parser

    path = parser.get_path_arg("policy")
    config = _read_policy_config(path) if path else None
    feature = (config.get("input_features") or {}).get(OBS_POINTCLOUD) if config else None
    shape = feature.get("shape") if isinstance(feature, dict) else None
    if not isinstance(shape, list) or len(shape) != 2:
        return None
    cloud = config.get("cloud")
    samples = isinstance(cloud, dict) and cloud.get("num_points") is not None
    return path, (int(shape[0]), int(shape[1])), samples


def _read_policy_config(path: str) -> dict[str, Any] | None:
    """The ``config.json`` of a checkpoint directory or Hub repository, or None."""
    try:
        if Path(path).is_dir():
            return json.loads((Path(path) / "config.json").read_text())
        from huggingface_hub import hf_hub_download

        return json.loads(Path(hf_hub_download(repo_id=path, filename="config.json")).read_text())
    except Exception:  # anything unreadable: LeRobot's own loading of it says why
        return None
