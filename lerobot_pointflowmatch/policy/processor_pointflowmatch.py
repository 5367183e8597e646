"""Pre- and post-processing pipelines of the PointFlowMatch policy.

LeRobot's four standard steps are kept under their standard names, because lerobot-eval
overrides ``device_processor`` and ``rename_observations_processor`` and fine-tuning
overrides ``normalizer_processor`` and ``unnormalizer_processor``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
from lerobot.utils.constants import (
    ACTION,
    OBS_STATE,
    POLICY_POSTPROCESSOR_DEFAULT_NAME,
    POLICY_PREPROCESSOR_DEFAULT_NAME,
)

from lerobot_pointflowmatch.geometry.layout import GRIPPER
from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.policy.features import action_layout, model_input_features
from lerobot_pointflowmatch.processor.config import pointcloud_steps
from lerobot_pointflowmatch.processor.steps import ActionCheckStep, ActionLayoutStep, StateInputStep


def widen_small_ranges(
    stats: dict[str, dict[str, Any]], keys: list[str], min_range: float
) -> dict[str, dict[str, Any]]:
    """Widen min/max ranges and std below ``min_range``, per dimension, around their centre.

    A dimension that is constant in the demos (an orientation that never changes, a gripper
    that is always open) otherwise gets a normalization denominator of ~1e-8, and any float
    noise at run time becomes a huge input.

    Args:
        stats: LeRobot dataset statistics, ``{key: {"min": ..., "max": ..., "std": ...}}``.
        keys: the features to widen.
        min_range: the smallest allowed range.
    Returns:
        A copy of ``stats`` with widened entries for ``keys``.
    """
    out = {key: dict(value) for key, value in stats.items()}
    for key in keys:
        if key not in out:
            continue
        entry = out[key]
        if "min" in entry and "max" in entry:
            lo, hi = np.asarray(entry["min"], dtype=np.float64), np.asarray(entry["max"], dtype=np.float64)
            centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, min_range / 2)
            entry["min"], entry["max"] = centre - half, centre + half
        if "std" in entry:
            entry["std"] = np.maximum(np.asarray(entry["std"], dtype=np.float64), min_range)
    return out


def leave_unnormalized(
    stats: dict[str, dict[str, Any]], key: str, dims: tuple[slice, ...]
) -> dict[str, dict[str, Any]]:
    """Set ``key``'s min/max statistics to -1/1 on ``dims``, which makes LeRobot's MIN_MAX
    normalization ``2 (x - min) / (max - min) - 1`` (and its inverse) the identity there.

    Args:
        stats: ``{key: {"min": ..., "max": ..., ...}}`` as numpy arrays.
        key: the feature, e.g. ``action``.
        dims: slices of its last dimension to leave in their own units.
    Returns:
        A copy of ``stats`` with those entries replaced.
    """
    if not dims or key not in stats:
        return stats
    out = dict(stats)
    entry = dict(out[key])
    for name, value in (("min", -1.0), ("max", 1.0)):
        if name in entry:
            array = np.array(entry[name], dtype=np.float64, copy=True)
            for dim in dims:
                array[dim] = value
            entry[name] = array
    out[key] = entry
    return out


def cloud_stats_from_crop(
    config: PointFlowMatchConfig, stats: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    """Give the cloud statistics when the dataset has none: its crop box.

    A cloud the pre-processor makes from depth images is in no dataset, so LeRobot computes no
    statistics for it, and its normalizer would pass it on in metres, unlike a recorded cloud,
    which is min-max normalized with the statistics of the demos. Every point of a cropped cloud
    lies in the crop box, so the box's corners are its min and max (colours: 0 and 1); mean and
    std are those of a uniform fill of the box. Without a crop box the cloud stays in its own
    units, with a warning.

    Args:
        config: the policy config; ``config.cloud`` holds the crop box.
        stats: the dataset's statistics as numpy arrays.
    Returns:
        ``stats``, with an entry for ``config.pointcloud_key`` added when it had none.
    """
    key = config.pointcloud_key
    if key in stats:
        return stats
    cloud = config.cloud
    if cloud.crop_low is None:
        logging.warning(
            "The dataset has no statistics of the point cloud '%s' (the pre-processor makes it) and "
            "cloud.crop_low/high are not set: the cloud enters the model unnormalized, in its own "
            "units. Set the crop box to the workspace to normalize it.",
            key,
        )
        return stats
    low = np.asarray(cloud.crop_low, dtype=np.float64)
    high = np.asarray(cloud.crop_high, dtype=np.float64)
    if config.use_color:
        low, high = np.concatenate([low, np.zeros(3)]), np.concatenate([high, np.ones(3)])
    entry = {"min": low, "max": high, "mean": (low + high) / 2, "std": (high - low) / np.sqrt(12.0)}
    return {**stats, key: entry}


def normalization_stats(
    config: PointFlowMatchConfig, stats: dict[str, dict[str, Any]]
) -> dict[str, dict[str, Any]]:
    """The statistics the (un)normalizer gets from a dataset's: the cloud's from its crop box
    when the dataset has none (:func:`cloud_stats_from_crop`), small ranges widened
    (:func:`widen_small_ranges`), the objective's raw action dimensions left unnormalized
    (:func:`leave_unnormalized`).

    Args:
        config: the policy config. stats: ``{key: {"min": ..., ...}}``, tensors or arrays.
    Returns:
        A new mapping of numpy arrays.
    """
    stats = {k: {s: _to_numpy(v) for s, v in d.items()} for k, d in stats.items()}
    features = {**model_input_features(config), **config.output_features}
    stats = cloud_stats_from_crop(config, stats)
    stats = widen_small_ranges(stats, list(features), config.min_normalization_range)
    raw = config.objective.raw_action_dims(action_layout(config))  # e.g. cfm_so3: real rotations
    return leave_unnormalized(stats, ACTION, raw)


def make_pointflowmatch_pre_post_processors(
    config: PointFlowMatchConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Build the pipelines.

    Pre-processing: rename keys -> the state as a float32 (B, S) tensor of the policy's width,
    finite -> a training batch's action chunk of the layout's width, finite -> add a batch
    dimension -> move to the device -> the point-cloud steps of ``config.cloud`` (depth to
    points, bring the cloud to (B, N, C) at the policy's key and reject bad clouds, crop, voxel,
    outliers, sampling; on the policy's device) -> normalize state, cloud and action (min-max
    with the dataset's statistics, small ranges widened; a cloud made from depth images, which
    has no statistics, with its crop box: :func:`cloud_stats_from_crop`). These are the checks
    of the inputs: the policy does not scan them again.

    Post-processing: refuse an action not of the layout's width -> unnormalize it -> make it
    valid for its layout (orthonormalize each rot6d block, clip each gripper block to its range,
    refuse non-finite values and degenerate rot6d blocks) -> move to the CPU.

    The normalizer works on what the model sees (:func:`model_input_features`: the state and the
    sampled cloud), never on raw inputs such as depth images.
    """
    features = {**model_input_features(config), **config.output_features}
    layout = action_layout(config)
    if dataset_stats is not None:
        dataset_stats = {k: {s: _to_numpy(v) for s, v in d.items()} for k, d in dataset_stats.items()}
    grippers = gripper_ranges(config, dataset_stats)
    if dataset_stats is not None:
        dataset_stats = normalization_stats(config, dataset_stats)
    input_steps = [
        RenameObservationsProcessorStep(rename_map={}),
        StateInputStep(key=OBS_STATE, state_dim=config.input_features[OBS_STATE].shape[0]),
        # Before the device step, so that checking a training chunk costs no device sync.
        ActionCheckStep(layout=layout.spec()),
        AddBatchDimensionProcessorStep(),
        DeviceProcessorStep(device=config.device),
        *pointcloud_steps(config.cloud, config.pointcloud_key, config.use_color, config.input_features),
        NormalizerProcessorStep(
            features=features, norm_map=config.normalization_mapping, stats=dataset_stats
        ),
    ]
    output_steps = [
        ActionCheckStep(layout=layout.spec(), check_finite=False),  # ActionLayoutStep checks values
        UnnormalizerProcessorStep(
            features=config.output_features, norm_map=config.normalization_mapping, stats=dataset_stats
        ),
        ActionLayoutStep(layout=layout.spec(), gripper_ranges=grippers),
        DeviceProcessorStep(device="cpu"),
    ]
    return (
        PolicyProcessorPipeline[dict[str, Any], dict[str, Any]](
            steps=input_steps, name=POLICY_PREPROCESSOR_DEFAULT_NAME
        ),
        PolicyProcessorPipeline[PolicyAction, PolicyAction](
            steps=output_steps,
            name=POLICY_POSTPROCESSOR_DEFAULT_NAME,
            to_transition=policy_action_to_transition,
            to_output=transition_to_policy_action,
        ),
    )


def make_pointflowmatch_pre_post_processors_from_pretrained(
    config: PointFlowMatchConfig,
    pretrained_path: str | Path,
    *,
    revision: str | None = None,
    dataset_stats: dict[str, dict[str, Any]] | None = None,
    dataset_meta: Any | None = None,
    preprocessor_overrides: dict[str, Any] | None = None,
    postprocessor_overrides: dict[str, Any] | None = None,
    preprocessor_config_filename: str = f"{POLICY_PREPROCESSOR_DEFAULT_NAME}.json",
    postprocessor_config_filename: str = f"{POLICY_POSTPROCESSOR_DEFAULT_NAME}.json",
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Load a checkpoint's pipelines (LeRobot 0.7 calls this for a saved policy).

    Fine-tuning (``lerobot-train --policy.path=...``) hands the new dataset's raw statistics to
    the (un)normalizer as an override; they get the adaptations a new pipeline gives them
    (:func:`normalization_stats`), and the gripper clip its new range, so that a fine-tuned
    policy normalizes as one trained from scratch (a cloud made from depth would otherwise enter
    the model in metres), and the normalizer the features the model sees (the cloud, not the
    depth images LeRobot names). Without statistics in the overrides (evaluation, a resumed
    training) the saved pipelines load as they are.
    """
    from lerobot.processor.factory import load_pretrained_policy_processors

    pre = {k: dict(v) for k, v in (preprocessor_overrides or {}).items()}
    post = {k: dict(v) for k, v in (postprocessor_overrides or {}).items()}
    new_stats = post.get("unnormalizer_processor", {}).get("stats")
    if new_stats is not None and "pointflowmatch_action_layout" not in post:
        raw = {k: {s: _to_numpy(v) for s, v in d.items()} for k, d in new_stats.items()}
        post["pointflowmatch_action_layout"] = {"gripper_ranges": gripper_ranges(config, raw)}
    for overrides, name in ((pre, "normalizer_processor"), (post, "unnormalizer_processor")):
        if overrides.get(name, {}).get("stats") is not None:
            overrides[name]["stats"] = normalization_stats(config, overrides[name]["stats"])
    if "features" in pre.get("normalizer_processor", {}):
        # LeRobot passes the policy's input features: depth images, not the cloud made of them.
        pre["normalizer_processor"]["features"] = {
            **model_input_features(config),
            **config.output_features,
        }
    return load_pretrained_policy_processors(
        pretrained_path,
        revision=revision,
        preprocessor_overrides=pre,
        postprocessor_overrides=post,
        preprocessor_config_filename=preprocessor_config_filename,
        postprocessor_config_filename=postprocessor_config_filename,
    )


def gripper_ranges(
    config: PointFlowMatchConfig, stats: dict[str, dict[str, Any]] | None
) -> list[tuple[float, float]]:
    """The (low, high) each gripper block of the action layout is clipped to: ``config.gripper_range``
    when set, else the range the demos span (the action statistics), else no clipping."""
    blocks = action_layout(config).of_kind(GRIPPER)
    if config.gripper_range is not None:
        return [tuple(map(float, config.gripper_range))] * len(blocks)
    entry = (stats or {}).get(ACTION, {})
    if "min" not in entry or "max" not in entry:
        return [(-float("inf"), float("inf"))] * len(blocks)
    low, high = np.asarray(entry["min"], dtype=np.float64), np.asarray(entry["max"], dtype=np.float64)
    return [(float(low[b.start]), float(high[b.start])) for b in blocks]


def _to_numpy(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return value
