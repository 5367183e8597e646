"""LeRobot ``EnvConfig`` of the Panda point-cloud environments: ``--env.type=panda_pointcloud``.

Registered when the plugin is imported (LeRobot 0.4.4 discovers policy plugins but not env
plugins), so ``lerobot-eval --env.type=panda_pointcloud --env.task=open_drawer`` and
lerobot-train's periodic evaluation need no extra flag on any supported LeRobot line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import OBS_STR

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings
from lerobot_pointflowmatch.envs.depth_images import depth_image_key
from lerobot_pointflowmatch.envs.depth_noise import LEVELS as DEPTH_NOISE_LEVELS
from lerobot_pointflowmatch.envs.env_config import PointCloudEnvConfig
from lerobot_pointflowmatch.envs.panda import VIDEO_CAMERA
from lerobot_pointflowmatch.envs.panda.registration import gym_id
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.geometry.layout import EE_NAMES


@EnvConfig.register_subclass("panda_pointcloud")
@dataclass
class PandaPointCloudEnvConfig(PointCloudEnvConfig):
    """A simulated Franka Panda task observed through a depth-derived point cloud: the 10-D end
    effector as state (``agent_pos`` -> ``observation.state``) and as absolute pose action, the
    cloud as :class:`PointCloudEnvConfig` describes, RGB ``image_cameras`` on request.
    ``episode_length`` None is the task's own time limit.

    ``depth_images`` (LeRobot 0.7): also pass each cloud camera's depth image as a robot's
    RealSense gives it, ``observation.images.<camera>_depth`` ((1, H, W) millimetres), so that
    ``lerobot-eval`` runs a policy that makes its cloud from depth (one trained on
    ``lerobot-record --robot.type=pfm_sim_panda`` data) through its own pre-processor. LeRobot
    0.7 types them as tensors, not images, and then refuses the policy, whose depth inputs are
    images, unless the command has a ``--rename_map`` (which skips that check; an identity map
    such as ``'{"observation.images.overview": "observation.images.overview"}'`` does).

    ``depth_noise``: the cloud cameras' depth with a RealSense-class noise model (``low``,
    ``medium``, ``high``; :mod:`~lerobot_pointflowmatch.envs.depth_noise`), as
    ``--robot.depth_noise`` gives the simulated robot's, so that ``lerobot-eval`` measures a
    policy under the noise it was trained on; ``none`` (default): exact depth.
    """

    STATE_NAMES = EE_NAMES
    ACTION_NAMES = EE_NAMES
    CONTROL_MODE = "eef_pose"
    SEMANTICS = "panda_pointcloud-eef-pose-v1"

    task: str = "open_drawer"
    fps: int = 10
    episode_length: int | None = None  # None: the task's default
    cloud: CloudSettings = field(default_factory=CloudSettings)  # --env.cloud.<field>
    video_camera: str = VIDEO_CAMERA
    depth_images: bool = False
    depth_noise: str = "none"

    def check(self) -> None:
        try:
            gym_id(self.task)
        except ValueError as error:  # an unknown task, naming the known ones
            raise ConfigError(str(error)) from error
        if self.depth_noise not in DEPTH_NOISE_LEVELS:
            raise ConfigError(
                f"env.depth_noise={self.depth_noise!r} is unknown; choose one of {list(DEPTH_NOISE_LEVELS)}."
            )
        if self.depth_images and compat.LINE != "0.7":
            raise ConfigError(
                f"env.depth_images needs LeRobot 0.7 (this is {compat.LINE}), whose lerobot-eval passes an "
                "env's depth images on to the policy."
            )
        from lerobot_pointflowmatch.robots.sim_robot_guard import refuse_lerobot_sim_robot

        refuse_lerobot_sim_robot("panda_pointcloud")  # --robot.type=sim drops the cloud

    @property
    def gym_id(self) -> str:
        return gym_id(self.task)

    def suite_gym_kwargs(self) -> dict:
        return {
            "control_hz": float(self.fps),
            "episode_steps": self.episode_length,  # None: the task's default (see registration.py)
            "video_camera": self.video_camera,
            "depth_images": self.depth_images,
            "depth_noise": self.depth_noise,
        }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.depth_images:  # as LeRobot 0.7 describes them: float tensors, not RGB
            for camera in self.cloud.cameras:
                key = depth_image_key(camera)
                self.features[key] = PolicyFeature(type=FeatureType.STATE, shape=(1, *self.cloud.camera_size))
                self.features_map[key] = f"{OBS_STR}.{key}"
