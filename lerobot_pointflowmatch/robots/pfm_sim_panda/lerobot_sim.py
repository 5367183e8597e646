"""What LeRobot 0.7's sim-robot code paths read from a ``SimRobot`` besides the ``Robot`` API.

``lerobot-rollout`` treats a ``SimRobot`` (``rollout/context.py``) by

- ``check_control_rate(robot, fps)``: ``robot.descriptor.fps`` must equal ``--fps``;
- ``make_env_pre_post_processors(robot.config.env, policy)``: the env's processors, run before
  the policy's pre-processor and after its post-processor;
- ``validate_checkpoint(robot.descriptor, policy, ..., env_preprocessor=...)``: the checkpoint's
  input features must be among the descriptor's observation features as the env pre-processor
  declares them (``transform_features``), RGB images channel first;
- keeping every state and action component (a real robot keeps only ``*.pos`` / ``*.vel``).

:func:`describe` gives the descriptor of the simulated Panda: the state, each RGB image, and each
depth image as a (H, W, 1) ``int32`` tensor of millimetres (LeRobot's ``FeatureSpec`` has no
``uint16`` and takes 3-channel images only; the robot's observation itself is ``uint16``).
:class:`RobotEnvView` is ``robot.config.env``: its pre-processor is one step,
:class:`DepthImageFeaturesStep`, which changes no observation and declares each depth image as
what LeRobot's ``prepare_observation_for_inference`` makes of it (every key with ``image`` in its
name is permuted to channel first): a (1, H, W) VISUAL feature, as a policy trained on a
``lerobot-record`` dataset of these depth images declares it.

The point cloud is made by the policy's own pre-processor from those depth images and the
calibration; it is not in the descriptor: a checkpoint that reads a ready cloud from its
observation (one trained on ``pfm-record`` clouds) is refused here, as it would be on a real arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline, ProcessorStepRegistry
from lerobot.sim import EnvDescriptor
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE
from lerobot.utils.feature_spec import FeatureSpec

from lerobot_pointflowmatch.geometry.layout import EE_NAMES

SEMANTICS = "pfm_sim_panda-eef-pose-v1"  # world-frame TCP pose actions and state, RealSense-like images


def describe(
    robot_type: str,
    task: str,
    fps: int,
    episode_length: int,
    images: dict[str, tuple[int, int, int]],
) -> EnvDescriptor:
    """The descriptor of a simulated Panda whose observation has the 10-D state and ``images``:
    {camera key: (H, W, 3) for RGB or (H, W, 1) for depth in millimetres}."""
    features = [FeatureSpec(OBS_STATE, (len(EE_NAMES),), "float32", names=EE_NAMES, semantics=SEMANTICS)]
    for key, shape in images.items():
        rgb = shape[-1] == 3
        features.append(
            FeatureSpec(
                f"{OBS_IMAGES}.{key}",
                shape,
                "uint8" if rgb else "int32",
                kind="rgb" if rgb else "tensor",
                semantics=SEMANTICS,
            )
        )
    return EnvDescriptor(
        sim_type=robot_type,
        semantics=SEMANTICS,
        features=tuple(features),
        action_feature=FeatureSpec(ACTION, (len(EE_NAMES),), "float32", names=EE_NAMES, semantics=SEMANTICS),
        control_mode="eef_pose",
        fps=float(fps),
        tasks={task: [0]},
        max_episode_steps=episode_length,
        robot_type=robot_type,
    )


@ProcessorStepRegistry.register(name="pointflowmatch_robot_depth_image_features")
@dataclass
class DepthImageFeaturesStep(ObservationProcessorStep):
    """Declares each depth image at ``depth_keys``, a (H, W, 1) tensor in the robot's descriptor,
    as the (1, H, W) VISUAL feature the policy receives; observations pass unchanged."""

    depth_keys: tuple[str, ...] = ()

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return observation

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        observed = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        for key in self.depth_keys:
            feature = observed.get(key)
            if feature is not None and len(feature.shape) == 3 and feature.shape[-1] == 1:
                height, width, _ = feature.shape
                observed[key] = PolicyFeature(FeatureType.VISUAL, (1, height, width))
        return {**features, PipelineFeatureType.OBSERVATION: observed}

    def get_config(self) -> dict[str, Any]:
        return {"depth_keys": list(self.depth_keys)}


@dataclass
class RobotEnvView(EnvConfig):
    """``robot.config.env`` of the simulated Panda: the env processors LeRobot runs around the
    policy (see the module docstring). Not registered as an env type, and no env is built from
    it."""

    task: str | None = None
    fps: int = 10
    depth_keys: tuple[str, ...] = field(default_factory=tuple)

    @property
    def type(self) -> str:
        return "pfm_sim_panda"

    def get_env_processors(self):
        return (
            PolicyProcessorPipeline(steps=[DepthImageFeaturesStep(depth_keys=tuple(self.depth_keys))]),
            PolicyProcessorPipeline(steps=[]),
        )

    def sim_settings(self) -> dict[str, Any]:
        raise TypeError(
            "The pfm_sim_panda robot simulates itself; its env view builds no LeRobot env. For an env, use "
            "--env.type=panda_pointcloud."
        )
