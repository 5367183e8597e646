"""LeRobot ``EnvConfig`` of the Panda point-cloud environments: ``--env.type=panda_pointcloud``.

Registered when the plugin is imported (LeRobot 0.4.4 discovers policy plugins but not env
plugins), so ``lerobot-eval --env.type=panda_pointcloud --env.task=open_drawer`` and
lerobot-train's periodic evaluation need no extra flag on any supported LeRobot line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs import VIDEO_CAMERA
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings
from lerobot_pointflowmatch.envs.registration import GYM_NAMESPACE, gym_id
from lerobot_pointflowmatch.geometry.layout import EE_DIM, EE_NAMES
from lerobot_pointflowmatch.processor.steps import OBS_POINTCLOUD


@EnvConfig.register_subclass("panda_pointcloud")
@dataclass
class PandaPointCloudEnvConfig(EnvConfig):
    """A simulated Franka Panda task observed through a depth-derived point cloud.

    The env emits the cloud under :data:`compat.ENV_CLOUD_KEY`: ``pointcloud`` on LeRobot 0.6+,
    which reach the policy as ``observation.pointcloud`` with no rename map; ``environment_state``
    on 0.4.4, whose lerobot-eval keeps only that, ``agent_pos``, ``pixels`` and ``robot_state``
    (the policy's point-cloud input step moves it to ``observation.pointcloud``). Videos show
    ``video_camera`` at ``video_height`` x ``video_width``; on 0.7, which records them from the
    first RGB observation, the env returns that frame in ``pixels`` too.
    """

    task: str = "open_drawer"
    fps: int = 10
    episode_length: int | None = None  # None: the task's default
    cloud: CloudSettings = field(default_factory=CloudSettings)  # --env.cloud.<field>
    image_cameras: tuple[str, ...] = ()
    image_height: int = 128
    image_width: int = 128
    render_mode: str = "rgb_array"
    video_camera: str = VIDEO_CAMERA
    video_height: int = 256
    video_width: int = 256
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        gym_id(self.task)  # raises on an unknown task, naming the known ones
        point_dim = 6 if self.cloud.use_color else 3
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(EE_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(EE_DIM,)),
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
    def gym_id(self) -> str:
        return gym_id(self.task)

    @property
    def gym_kwargs(self) -> dict:
        return {
            "cloud": self.cloud.to_dict(),
            "image_cameras": tuple(self.image_cameras),
            "image_size": (self.image_height, self.image_width),
            "control_hz": float(self.fps),
            "render_mode": self.render_mode,
            "episode_steps": self.episode_length,  # None: the task's default (see registration.py)
            "cloud_key": compat.ENV_CLOUD_KEY,
            "video_camera": self.video_camera,
            "video_size": (self.video_height, self.video_width),
            "video_in_observation": compat.VIDEO_FROM_OBSERVATION,
        }

    def sim_settings(self) -> dict:
        """LeRobot 0.7 builds its envs from this: our gym id and kwargs, absolute end-effector
        pose actions, and the names of the state and action components."""
        return compat.gym_sim_settings(
            gym_id=self.gym_id,
            gym_kwargs=self.gym_kwargs,
            task=self.task,
            fps=self.fps,
            control_mode="eef_pose",
            semantics="panda_pointcloud-eef-pose-v1",
            state_names=EE_NAMES,
            action_names=EE_NAMES,
        )
