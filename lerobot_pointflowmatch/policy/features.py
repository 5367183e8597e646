"""What the policy reads, and what its model sees, derived from the config's features.

LeRobot's ``make_policy`` fills ``config.input_features`` with every observation feature of
the dataset (or the env) and ``config.output_features`` with the action; the config's
``validate_features`` only checks them. The derivations live here:

- :func:`resolve_features`, once, when the policy is built: the action layout's Euclidean
  default, and the inputs the pre-processor reads. Both are saved in ``config.json``;
- :func:`action_layout` and :func:`model_input_features`, pure, wherever they are needed:
  the layout of a config that was not resolved yet, and the (state, cloud) the model sees
  after the pre-processor, which is what the normalizer works on.

``config.input_features`` stays what the policy asks of a dataset, an env or a robot: the
state and the cloud as they arrive (any number of points when the pre-processor samples them),
or each camera's depth image. So LeRobot 0.7's ``validate_checkpoint`` (lerobot-eval) and the
policy server compare the raw observation with them.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_pointflowmatch.geometry.layout import ActionLayout

if TYPE_CHECKING:
    from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig


def action_layout(config: PointFlowMatchConfig) -> ActionLayout:
    """``config.action_layout``, or when empty the default: every dimension of the (A,)
    action feature Euclidean."""
    if config.action_layout:
        return ActionLayout.parse(config.action_layout)
    action = (config.output_features or {}).get(ACTION)
    if action is None:
        raise ValueError(
            f"The action layout is empty and there is no '{ACTION}' output feature to default it from."
        )
    return ActionLayout.euclidean(action.shape[0])


def read_input_keys(config: PointFlowMatchConfig) -> list[str]:
    """The observation keys the pre-processor reads from a dataset: the state, the cloud and
    each camera's depth, per-frame matrices and, with ``use_color``, colour. (``cloud.source_keys``
    are not among them: only an env's cloud arrives there, at evaluation on LeRobot 0.4.4.)"""
    keys = [OBS_STATE, config.pointcloud_key]
    for camera in config.cloud.cameras:
        color = camera.color_key if config.use_color else None
        keys += [camera.depth_key, color, camera.intrinsics_key, camera.cam_to_world_key]
    return [k for k in dict.fromkeys(keys) if k]


def resolve_features(config: PointFlowMatchConfig) -> None:
    """Fill in what the policy derives from its features; its constructor calls this once,
    after ``validate_features``.

    - ``action_layout``, when empty, becomes :func:`action_layout`'s default (a layout the
      dataset declares through its action names was taken before, by
      ``declare_layout_from_features``);
    - ``input_features`` keep only the keys the pre-processor reads (:func:`read_input_keys`).
      Others (RGB images recorded for image baselines, ...) are dropped, so that lerobot-eval
      and a robot are not asked for them. The data loader's history queries are unaffected:
      LeRobot asks them for every ``observation.*`` key of the dataset.
    """
    config.action_layout = action_layout(config).spec()
    inputs = config.input_features or {}
    read = set(read_input_keys(config))
    unused = [k for k in inputs if k not in read]
    if unused:
        logging.info("PointFlowMatch ignores the inputs %s.", unused)
        config.input_features = {k: v for k, v in inputs.items() if k in read}


def model_input_features(config: PointFlowMatchConfig) -> dict[str, PolicyFeature]:
    """What the model sees after the pre-processor: the state (S,) and the cloud
    (N, 3 or 6) at ``pointcloud_key``, N being ``cloud.num_points`` when the pre-processor
    samples, else the incoming cloud's size.

    The normalizer is built over these (with the action), so depth images and other raw
    inputs never reach it.
    """
    inputs = config.input_features or {}
    cloud = inputs.get(config.pointcloud_key)
    points = config.cloud.num_points
    if points is None:
        if cloud is None:
            raise ValueError(
                f"Without cloud.num_points the policy needs a ready cloud '{config.pointcloud_key}' among "
                f"its inputs; got {sorted(inputs)}."
            )
        points = cloud.shape[0]
    cloud_type = cloud.type if cloud is not None else FeatureType.STATE
    return {
        OBS_STATE: inputs[OBS_STATE],
        config.pointcloud_key: PolicyFeature(cloud_type, (points, config.point_dim)),
    }
