"""LeRobot ``EnvConfig`` of the Meta-World point-cloud envs: ``--env.type=metaworld_pointcloud``.

Registered when the plugin is imported, like ``panda_pointcloud``, and importable without
Meta-World (only making the env needs it), so ``lerobot-eval --env.type=metaworld_pointcloud
--env.task=drawer-open`` and lerobot-train's periodic evaluation need no extra flag.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs.metaworld import defaults
from lerobot_pointflowmatch.envs.metaworld.defaults import MetaWorldCloudSettings
from lerobot_pointflowmatch.envs.metaworld.registration import gym_id
from lerobot_pointflowmatch.envs.metaworld.tasks import canonical_task
from lerobot_pointflowmatch.envs.registration import GYM_NAMESPACE
from lerobot_pointflowmatch.processor.steps import OBS_POINTCLOUD


@EnvConfig.register_subclass("metaworld_pointcloud")
@dataclass
class MetaWorldPointCloudEnvConfig(EnvConfig):
    """A Meta-World v3 task observed through a depth point cloud, DP3's protocol by default.

    ``task`` takes any of the 50 MT50 names, with or without ``-v3``. The env emits DP3's 9-D
    state as ``agent_pos`` (-> ``observation.state``) and the cloud under
    :data:`compat.ENV_CLOUD_KEY` (-> ``observation.pointcloud``; ``environment_state`` on LeRobot
    0.4.4, moved back by the policy's point-cloud input step) and takes Meta-World's 4-D action
    (dx, dy, dz, gripper in [-1, 1]). ``cloud`` defaults to DP3's (``corner2`` at 128 x 128, 512
    points by farthest-point sampling; ``--env.cloud.<field>``). Episodes last ``episode_length``
    steps (DP3: 200) and succeed at the first successful step. Videos show ``corner2`` at
    ``video_height`` x ``video_width``; on 0.7, which records them from the first RGB observation,
    the env returns that frame in ``pixels`` too.
    """

    task: str = "drawer-open-v3"
    fps: int = defaults.FPS
    episode_length: int = defaults.EPISODE_STEPS
    cloud: MetaWorldCloudSettings = field(default_factory=MetaWorldCloudSettings)  # --env.cloud.<field>
    render_mode: str = "rgb_array"
    video_height: int = 256
    video_width: int = 256
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.task = canonical_task(self.task)  # raises on an unknown task, naming the known ones
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}.")
        point_dim = 6 if self.cloud.use_color else 3
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(defaults.ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(defaults.STATE_DIM,)),
            # STATE, as LeRobot types the same cloud when it comes from a dataset.
            compat.ENV_CLOUD_KEY: PolicyFeature(
                type=FeatureType.STATE, shape=(self.cloud.num_points, point_dim)
            ),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE, compat.ENV_CLOUD_KEY: OBS_POINTCLOUD}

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
            "episode_steps": self.episode_length,
            "render_mode": self.render_mode,
            "cloud_key": compat.ENV_CLOUD_KEY,
            "video_size": (self.video_height, self.video_width),
            "video_in_observation": compat.VIDEO_FROM_OBSERVATION,
        }

    def sim_settings(self) -> dict:
        """LeRobot 0.7 builds its envs from this: our gym id and kwargs, delta end-effector
        actions (0.7's own Meta-World integration says ``delta`` too), the names of the state and
        action components, and the robot."""
        settings = compat.gym_sim_settings(
            gym_id=self.gym_id,
            gym_kwargs=self.gym_kwargs,
            task=self.task,
            fps=self.fps,
            control_mode="delta",
            semantics="metaworld_pointcloud-delta-v1",
            state_names=defaults.STATE_NAMES,
            action_names=defaults.ACTION_NAMES,
        )
        settings["robot_type"] = "sawyer"  # what a recorded dataset names its robot (0.7's Meta-World)
        return settings
