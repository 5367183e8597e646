"""Processor steps of the PointFlowMatch pipelines."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    EnvTransition,
    ObservationProcessorStep,
    PolicyActionProcessorStep,
    ProcessorStepRegistry,
    TransitionKey,
)
from lerobot.utils.constants import OBS_STATE
from torch import Tensor

from lerobot_pointflowmatch.geometry.layout import GRIPPER, ROT6D, ActionLayout
from lerobot_pointflowmatch.geometry.pointcloud import finite_points
from lerobot_pointflowmatch.geometry.rotations import degenerate_rot6d, orthonormalize_rot6d
from lerobot_pointflowmatch.processor.checks import check_pointcloud

OBS_POINTCLOUD = "observation.pointcloud"  # the policy's default cloud key (datasets store it there)


class PassFeatures:
    """For steps that change values, not which features there are or their shapes."""

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


@ProcessorStepRegistry.register(name="pointflowmatch_pointcloud_input")
@dataclass
class PointCloudInputStep(PassFeatures, ObservationProcessorStep):
    """Bring the point cloud to the policy's key and layout, and reject bad clouds early.

    A single unbatched cloud (N, C) gets a batch dimension (LeRobot's batching step only
    knows states and images). An empty cloud, a wrong channel count or a missing key raise
    a ValueError/KeyError that names the problem.

    Points with a NaN or infinite coordinate: with ``allow_missing_points`` (set when the
    pipeline has a sampling step) they are missing points (organized clouds from ROS or
    RealSense mark pixels without a return that way) that the downstream steps drop. Without
    it they are an error, since they would reach the network. A non-finite colour on a finite
    point is always an error.

    When the cloud is not at ``pointcloud_key`` it is moved there from the first of
    ``source_keys`` present: LeRobot 0.4.4's lerobot-eval passes an environment's cloud only
    as ``observation.environment_state``.

    Attributes:
        pointcloud_key: where the policy reads the cloud.
        point_dim: expected channels per point (3, or 6 with colour).
        source_keys: other keys the cloud may arrive under, in order of preference.
        allow_missing_points: treat points with non-finite coordinates as missing.
    """

    pointcloud_key: str = OBS_POINTCLOUD
    point_dim: int = 3
    source_keys: tuple[str, ...] = ("observation.environment_state",)
    allow_missing_points: bool = False

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if self.pointcloud_key not in observation:
            source = next((k for k in self.source_keys if k in observation), None)
            if source is None:
                raise KeyError(
                    f"The observation has no point cloud at '{self.pointcloud_key}' (nor at "
                    f"{list(self.source_keys)}); its keys are {sorted(observation)}."
                )
            observation = dict(observation)
            observation[self.pointcloud_key] = observation.pop(source)
        cloud = torch.as_tensor(observation[self.pointcloud_key])
        if cloud.is_floating_point():
            cloud = cloud.float()  # float64 (numpy, open3d) and float16 alike: the policy is float32
        if cloud.ndim == 2:
            cloud = cloud.unsqueeze(0)
        if self.allow_missing_points and cloud.is_floating_point():
            check_pointcloud(cloud, self.point_dim, self.pointcloud_key, finite=False)
            if cloud.shape[-1] > 3 and not bool(torch.isfinite(cloud[..., 3:])[finite_points(cloud)].all()):
                raise ValueError(f"'{self.pointcloud_key}' has NaN or infinite colours on valid points.")
        else:
            check_pointcloud(cloud, self.point_dim, self.pointcloud_key)
        observation[self.pointcloud_key] = cloud
        return observation

    def get_config(self) -> dict[str, Any]:
        return {
            "pointcloud_key": self.pointcloud_key,
            "point_dim": self.point_dim,
            "source_keys": list(self.source_keys),
            "allow_missing_points": self.allow_missing_points,
        }


@ProcessorStepRegistry.register(name="pointflowmatch_state_input")
@dataclass
class StateInputStep(PassFeatures, ObservationProcessorStep):
    """Bring the robot state to a float32 tensor of the policy's width, before anything else.

    Accepts numpy arrays and tensors of any float dtype (float64 from numpy, float16), with or
    without a batch dimension: (S,) gets one; training batches are (B, T, S). A state of the
    wrong width is a ValueError that names the key, the expected and the received shape
    (instead of a size mismatch deep in the normalizer), and so is a NaN or infinite value:
    this is the one check of the state, since the policy's ``forward`` and ``select_action``
    do not scan their inputs again (a device sync per step on a GPU).

    Attributes:
        key: the state's observation key.
        state_dim: S, the width the policy was trained on.
    """

    state_dim: int
    key: str = OBS_STATE

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if self.key not in observation:
            raise KeyError(f"The observation has no '{self.key}'; its keys are {sorted(observation)}.")
        state = torch.as_tensor(observation[self.key])
        if not (state.is_floating_point() or state.dtype in (torch.int32, torch.int64)):
            raise TypeError(f"'{self.key}' must be numeric, got {state.dtype}.")
        if state.ndim == 0 or state.shape[-1] != self.state_dim:
            raise ValueError(
                f"'{self.key}' has shape {tuple(state.shape)}; the policy expects ({self.state_dim},) per "
                f"frame (optionally batched: (B, {self.state_dim}))."
            )
        if state.is_floating_point() and not bool(torch.isfinite(state).all()):
            bad = int((~torch.isfinite(state)).any(-1).sum())
            raise ValueError(
                f"'{self.key}' has NaN or infinite values ({bad} of {state[..., 0].numel()} frames, shape "
                f"{tuple(state.shape)})."
            )
        if state.ndim == 1:
            state = state.unsqueeze(0)
        observation = dict(observation)
        observation[self.key] = state.float()
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"key": self.key, "state_dim": self.state_dim}


def describe_layout(layout: ActionLayout) -> str:
    """``'xyz:3, rot6d, gripper' (10 wide: xyz 3 + rot6d 6 + gripper 1)``, for messages."""
    widths = " + ".join(f"{b.name} {b.width}" for b in layout.blocks)
    return f"'{layout}' ({layout.dim} wide: {widths})"


@ProcessorStepRegistry.register(name="pointflowmatch_action_check")
@dataclass
class ActionCheckStep(PassFeatures, PolicyActionProcessorStep):
    """Refuse actions that do not fit the policy's layout before anything computes with them.

    First in the post-processor (the policy's (B, A) or (B, H, A) output, before LeRobot's
    unnormalizer) and before the device step in the pre-processor (a training batch's (B, H, A)
    chunk): an action whose last dimension is not the layout's width is a ValueError naming the
    layout's blocks and width, instead of LeRobot's "The size of tensor a (9) must match ..."
    from the (un)normalizer. Transitions without an action (inference) pass.

    Attributes:
        layout: the action layout's spelling, e.g. "xyz:3, rot6d, gripper".
        check_finite: also refuse NaN or infinite values (the pre-processor's check of the
            training actions; the post-processor's :class:`ActionLayoutStep` checks its output).
    """

    layout: str
    check_finite: bool = True

    def __post_init__(self) -> None:
        self._layout = ActionLayout.parse(self.layout)

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        if transition.get(TransitionKey.ACTION) is None:
            return transition
        return super().__call__(transition)

    def action(self, action: Tensor) -> Tensor:
        action = torch.as_tensor(action)
        if action.ndim == 0 or action.shape[-1] != self._layout.dim:
            raise ValueError(
                f"'action' has shape {tuple(action.shape)}; the policy's actions have the layout "
                f"{describe_layout(self._layout)}, so the last dimension must be {self._layout.dim}."
            )
        if self.check_finite and action.is_floating_point() and not bool(torch.isfinite(action).all()):
            bad = int((~torch.isfinite(action)).any(-1).sum())
            raise ValueError(
                f"'action' has NaN or infinite values ({bad} of {action[..., 0].numel()} actions, shape "
                f"{tuple(action.shape)})."
            )
        return action

    def get_config(self) -> dict[str, Any]:
        return {"layout": self.layout, "check_finite": self.check_finite}


@ProcessorStepRegistry.register(name="pointflowmatch_action_layout")
@dataclass
class ActionLayoutStep(PassFeatures, PolicyActionProcessorStep):
    """Make unnormalized actions valid for their layout (:mod:`~lerobot_pointflowmatch.geometry.layout`).

    Each rot6d block is Gram-Schmidt orthonormalized (the network regresses it in Euclidean
    space, or it drifts by float error on SO(3)) and each gripper block is clipped to its
    range; Euclidean blocks pass as they are. Every action must be finite: a NaN or infinite
    value is a ValueError, never a robot command. So is a rot6d block that Gram-Schmidt cannot
    make a rotation of (a 3-vector (nearly) zero, or the two (nearly) parallel: see
    :func:`~lerobot_pointflowmatch.geometry.rotations.degenerate_rot6d`): no rotation could be
    the one meant, and any fixed choice (the identity) could swing the tool around. Works on
    (..., A).

    Attributes:
        layout: the action layout's spelling, e.g. "xyz:3, rot6d, gripper".
        gripper_ranges: one (low, high) per gripper block, in order.
    """

    layout: str
    gripper_ranges: list[tuple[float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._layout = ActionLayout.parse(self.layout)
        grippers = self._layout.of_kind(GRIPPER)
        if len(self.gripper_ranges) != len(grippers):
            raise ValueError(
                f"The layout '{self.layout}' has {len(grippers)} gripper block(s) but "
                f"{len(self.gripper_ranges)} gripper range(s) were given."
            )
        self.gripper_ranges = [(float(lo), float(hi)) for lo, hi in self.gripper_ranges]

    def action(self, action: Tensor) -> Tensor:
        if action.shape[-1] != self._layout.dim:
            raise ValueError(
                f"'action' has shape {tuple(action.shape)}; the layout '{self.layout}' has "
                f"{self._layout.dim} dims."
            )
        if not bool(torch.isfinite(action).all()):
            raise ValueError(
                f"'action' has NaN or infinite values ({int((~torch.isfinite(action)).any(-1).sum())} of "
                f"{action[..., 0].numel()} actions); no robot command is made from it."
            )
        for block in self._layout.of_kind(ROT6D):
            degenerate = degenerate_rot6d(action[..., block.dims])
            if bool(degenerate.any()):
                raise ValueError(
                    f"'action' block '{block.name}' (rot6d, dims {block.start}..{block.start + 5}) is not a "
                    f"rotation in {int(degenerate.sum())} of {degenerate.numel()} actions: a 3-vector is "
                    "(nearly) zero or the two are (nearly) parallel, so no rotation can be made of it; no "
                    "robot command is made from it."
                )
        out = action.clone()
        for dims in self._layout.dims_of(ROT6D):
            out[..., dims] = orthonormalize_rot6d(action[..., dims])
        for dims, (low, high) in zip(self._layout.dims_of(GRIPPER), self.gripper_ranges, strict=True):
            out[..., dims] = action[..., dims].clamp(low, high)
        return out

    def get_config(self) -> dict[str, Any]:
        return {"layout": self.layout, "gripper_ranges": [list(r) for r in self.gripper_ranges]}
