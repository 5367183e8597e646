"""LeRobot ``EnvConfig`` of the Meta-World point-cloud envs: ``--env.type=metaworld_pointcloud``.

Registered when the plugin is imported, like ``panda_pointcloud``, and importable without
Meta-World (only making the env needs it), so ``lerobot-eval --env.type=metaworld_pointcloud
--env.task=drawer-open`` and lerobot-train's periodic evaluation need no extra flag.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.envs.configs import EnvConfig

from lerobot_pointflowmatch.envs.env_config import PointCloudEnvConfig
from lerobot_pointflowmatch.envs.metaworld import defaults
from lerobot_pointflowmatch.envs.metaworld.defaults import MetaWorldCloudSettings
from lerobot_pointflowmatch.envs.metaworld.registration import gym_id
from lerobot_pointflowmatch.envs.metaworld.tasks import canonical_task
from lerobot_pointflowmatch.errors import ConfigError


@EnvConfig.register_subclass("metaworld_pointcloud")
@dataclass
class MetaWorldPointCloudEnvConfig(PointCloudEnvConfig):
    """A Meta-World v3 task observed through a depth point cloud, DP3's protocol by default.

    ``task`` takes any of the 50 MT50 names, with or without ``-v3``. The env emits DP3's 9-D
    state as ``agent_pos`` (-> ``observation.state``) and the cloud as
    :class:`~lerobot_pointflowmatch.envs.env_config.PointCloudEnvConfig` describes, and takes
    Meta-World's 4-D action (dx, dy, dz, gripper in [-1, 1]). ``cloud`` defaults to DP3's
    (``corner2`` at 128 x 128, 512 points by farthest-point sampling; ``--env.cloud.<field>``).
    Episodes last ``episode_length`` steps (DP3: 200) and succeed at the first successful step.
    Videos and RGB ``image_cameras`` (``corner2`` for an image baseline) are right side up.
    """

    STATE_NAMES = defaults.STATE_NAMES
    ACTION_NAMES = defaults.ACTION_NAMES
    CONTROL_MODE = "delta"  # 0.7's own Meta-World integration says delta too
    SEMANTICS = "metaworld_pointcloud-delta-v1"
    ROBOT_TYPE = "sawyer"  # what 0.7's Meta-World datasets name their robot

    task: str = "drawer-open-v3"
    fps: int = defaults.FPS
    episode_length: int = defaults.EPISODE_STEPS
    cloud: MetaWorldCloudSettings = field(default_factory=MetaWorldCloudSettings)  # --env.cloud.<field>

    def check(self) -> None:
        try:
            self.task = canonical_task(self.task)
        except ValueError as error:  # an unknown task, naming the known ones
            raise ConfigError(str(error)) from error
        if self.episode_length < 1:
            raise ConfigError(f"episode_length must be >= 1, got {self.episode_length}.")

    @property
    def gym_id(self) -> str:
        return gym_id(self.task)

    def suite_gym_kwargs(self) -> dict:
        return {"episode_steps": self.episode_length}
