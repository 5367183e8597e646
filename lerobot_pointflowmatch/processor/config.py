"""Configuration of the point-cloud observation processing, part of the policy's config.

``PointFlowMatchConfig.cloud`` holds a :class:`PointCloudProcessingConfig`; the policy's
pre-processor is built from it (:func:`pointcloud_steps`), saved with every checkpoint and
reloaded by lerobot-eval, so training and evaluation run the same steps with the same
parameters. On the command line: ``--policy.cloud.voxel_size=0.01``; the cameras come from a
calibration file (``--policy.cloud.calibration=calibration.json``) or, as a list, from a JSON
config file.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path

from lerobot.configs.types import PolicyFeature
from lerobot.processor import ProcessorStep

from lerobot_pointflowmatch.calibration.calibration_file import (
    Calibration,
    CalibrationFileError,
    load_calibration,
)
from lerobot_pointflowmatch.geometry.pointcloud import SAMPLING_MODES
from lerobot_pointflowmatch.processor.pointcloud_steps import (
    DepthCamera,
    DepthToPointCloudStep,
    PointCloudCropStep,
    PointCloudSampleStep,
    StatisticalOutlierRemovalStep,
    VoxelDownsampleStep,
)
from lerobot_pointflowmatch.processor.steps import PointCloudInputStep


@dataclass
class PointCloudProcessingConfig:
    """What the pre-processor does to the observation before the policy sees the cloud.

    Everything is off by default: the simulator and the datasets it records already give
    clouds of a fixed size (the env runs the same geometry). Turn steps on for real cameras
    or for clouds recorded larger than the policy's input.

    Attributes:
        cameras: depth cameras to build the cloud from (see
            :class:`~lerobot_pointflowmatch.processor.pointcloud_steps.DepthCamera`); empty:
            the observation carries a cloud.
        calibration: path of a camera-calibration file
            (:mod:`~lerobot_pointflowmatch.calibration.calibration_file`, written by
            ``pfm-calibrate`` or a robot of this package) to fill ``cameras`` from, when they are
            not given: camera ``<name>`` reads ``observation.images.<name>_depth`` (colour:
            ``observation.images.<name>``, LeRobot's keys for a robot's camera), with the file's
            intrinsics and pose, and ``depth_scale`` becomes the file's depth unit. Read when the
            config is built; the cameras are then saved in the checkpoint's ``config.json``, so a
            checkpoint does not need the file (given ``cameras`` win over it, with a warning
            when the file differs).
        depth_scale: metres per depth unit (1 for metres, 0.001 for millimetres).
        max_depth: metres; farther depth returns are dropped.
        min_depth: metres; depth returns this near or nearer are dropped. For depth that
            LeRobot 0.6+ stored as video, set it just above the dataset's ``video.depth_min``
            (0.01 m by default), where pixels without a return come back.
        edge_jump: drop the depth returns at edges, where neighbouring pixels differ by more
            than this fraction of their depth (0.03: 3 cm at 1 m): a stereo camera's flying
            pixels, and the outline pixels on both sides of the edge with them
            (:func:`~lerobot_pointflowmatch.geometry.pointcloud.depth_edges`). None: off.
        source_keys: keys a ready cloud may arrive under besides the policy's
            ``pointcloud_key`` (lerobot-eval 0.4.4 passes an env's cloud as
            ``observation.environment_state``).
        crop_low, crop_high: workspace box (world frame, metres); both or neither.
        voxel_size: metres; one point (the centroid) per occupied voxel.
        outlier_neighbors: k of statistical outlier removal; 0 turns it off.
        outlier_std_ratio: the removal threshold in standard deviations.
        num_points: sample every cloud to this size (required by crop, voxel, outlier and
            depth, which leave clouds of varying size). None keeps the incoming size.
        train_sampling, eval_sampling: ``random``, ``seeded`` or ``fps`` for training
            batches (transitions with an action) and for inference.
        sampling_seed: the generator seed of ``seeded`` sampling.
    """

    cameras: list[DepthCamera] = field(default_factory=list)
    calibration: str | None = None
    depth_scale: float = 1.0
    max_depth: float | None = None
    min_depth: float | None = None
    edge_jump: float | None = None
    source_keys: tuple[str, ...] = ("observation.environment_state",)
    crop_low: tuple[float, float, float] | None = None
    crop_high: tuple[float, float, float] | None = None
    voxel_size: float | None = None
    outlier_neighbors: int = 0
    outlier_std_ratio: float = 2.0
    num_points: int | None = None
    train_sampling: str = "random"
    eval_sampling: str = "fps"
    sampling_seed: int = 0

    def __post_init__(self) -> None:
        self.cameras = [c if isinstance(c, DepthCamera) else DepthCamera(**c) for c in self.cameras]
        # A bad file is one of problems(), raised by the policy's config with the others: an
        # error raised here, inside LeRobot's parser, would lose its message.
        self._calibration_problem: str | None = None
        if self.calibration is not None:
            try:
                self._apply_calibration(self.calibration)
            except CalibrationFileError as error:
                self._calibration_problem = f"cloud.calibration: {error}"

    def _apply_calibration(self, path: str) -> None:
        """Fill ``cameras`` and ``depth_scale`` from the calibration file at ``path``."""
        if self.cameras and not Path(path).is_file():
            return  # a checkpoint's config.json, loaded where the file is not: its cameras hold it
        calibration = load_calibration(path)
        cameras = calibration_cameras(calibration)
        units = sorted({camera.depth_unit_m for camera in calibration.cameras.values()})
        if len(units) > 1:
            raise CalibrationFileError(
                f"{path}: its cameras' depth units differ ({units} m); one cloud.depth_scale serves all "
                "cameras, so store their depth in one unit."
            )
        if self.cameras:
            if self.cameras != cameras:
                logging.warning(
                    "cloud.cameras are given and differ from the calibration file %s; using cloud.cameras "
                    "(a checkpoint keeps the calibration it was trained with).",
                    path,
                )
            return
        if self.depth_scale not in (1.0, units[0]):
            raise CalibrationFileError(
                f"{path} stores depth in units of {units[0]} m but cloud.depth_scale={self.depth_scale}; "
                "leave cloud.depth_scale unset to take the file's."
            )
        self.cameras = cameras
        self.depth_scale = units[0]

    def problems(self) -> list[str]:
        """What is wrong with this configuration, each as a sentence saying what to change."""
        out = [self._calibration_problem] if self._calibration_problem else []
        if (self.crop_low is None) != (self.crop_high is None):
            out.append("cloud.crop_low and cloud.crop_high go together: give both or neither.")
        elif self.crop_low is not None:
            if len(self.crop_low) != 3 or len(self.crop_high) != 3:
                out.append(
                    f"cloud.crop_low/high need 3 values each, got {self.crop_low} and {self.crop_high}."
                )
            elif not all(a < b for a, b in zip(self.crop_low, self.crop_high, strict=True)):
                out.append(
                    f"cloud.crop_low={self.crop_low} must be below cloud.crop_high={self.crop_high} "
                    "on every axis."
                )
        if self.voxel_size is not None and self.voxel_size <= 0:
            out.append(f"cloud.voxel_size={self.voxel_size} must be > 0 metres (or null to skip).")
        if self.outlier_neighbors < 0 or self.outlier_std_ratio <= 0:
            out.append("cloud.outlier_neighbors must be >= 0 (0 = off) and cloud.outlier_std_ratio > 0.")
        if self.num_points is not None and self.num_points < 1:
            out.append(
                f"cloud.num_points={self.num_points} must be >= 1 (or null to keep the incoming size)."
            )
        for name in ("train_sampling", "eval_sampling"):
            if getattr(self, name) not in SAMPLING_MODES:
                out.append(
                    f"cloud.{name}={getattr(self, name)!r} is unknown; choose one of {SAMPLING_MODES}."
                )
        if self.depth_scale <= 0:
            out.append(f"cloud.depth_scale={self.depth_scale} must be > 0 (metres per depth unit).")
        if self.min_depth is not None and not (
            self.min_depth >= 0 and (self.max_depth is None or self.min_depth < self.max_depth)
        ):
            out.append(
                f"cloud.min_depth={self.min_depth} must be >= 0 metres and below "
                f"cloud.max_depth={self.max_depth}."
            )
        if self.edge_jump is not None and not (self.edge_jump > 0 and self.cameras):
            out.append(
                f"cloud.edge_jump={self.edge_jump} needs depth cameras (cloud.calibration or "
                "cloud.cameras) and a value > 0 (a fraction of the depth, e.g. 0.03)."
            )
        resizing = [
            name
            for name, on in (
                ("cameras", bool(self.cameras)),
                ("crop", self.crop_low is not None),
                ("voxel_size", self.voxel_size is not None),
                ("outlier_neighbors", self.outlier_neighbors > 0),
            )
            if on
        ]
        if resizing and self.num_points is None:
            out.append(
                f"cloud.{resizing[0]} leaves clouds of varying size; set cloud.num_points to the policy's "
                "input size so they are sampled to it."
            )
        return out


def calibration_cameras(calibration: Calibration) -> list[DepthCamera]:
    """The depth cameras of a calibration file, in its order, under LeRobot's keys for a robot's
    camera ``<name>``: depth ``observation.images.<name>_depth``, colour ``observation.images.<name>``."""
    return [
        DepthCamera(
            depth_key=f"observation.images.{name}_depth",
            intrinsics=camera.intrinsics.tolist(),
            cam_to_world=camera.cam_to_frame.tolist(),
            color_key=f"observation.images.{name}",
        )
        for name, camera in calibration.cameras.items()
    ]


def is_channel_first_depth(feature: PolicyFeature | None) -> bool:
    """Whether a depth input feature is LeRobot 0.6+'s depth image, (1, H, W) per frame."""
    return feature is not None and len(feature.shape) == 3 and feature.shape[0] == 1


def pointcloud_steps(
    config: PointCloudProcessingConfig,
    key: str,
    use_color: bool,
    input_features: dict[str, PolicyFeature] | None = None,
) -> list[ProcessorStep]:
    """The pre-processor's point-cloud steps, in order.

    depth to points (with cameras) -> bring the cloud to ``key`` and check it -> crop ->
    voxel downsample -> outlier removal -> sample to ``num_points``; the optional ones only
    when configured. A camera whose depth is a (1, H, W) feature in ``input_features`` (the
    policy's, from the dataset) reads its depth with ``depth_channel`` on; ``config`` itself is
    left as it is.
    """
    steps: list[ProcessorStep] = []
    if config.cameras:
        features = input_features or {}
        cameras = [
            replace(c, depth_channel=True)
            if not c.depth_channel and is_channel_first_depth(features.get(c.depth_key))
            else c
            for c in config.cameras
        ]
        steps.append(
            DepthToPointCloudStep(
                cameras=cameras,
                depth_scale=config.depth_scale,
                max_depth=config.max_depth,
                min_depth=config.min_depth,
                edge_jump=config.edge_jump,
                use_color=use_color,
                output_key=key,
            )
        )
    steps.append(
        PointCloudInputStep(
            pointcloud_key=key,
            point_dim=6 if use_color else 3,
            source_keys=tuple(config.source_keys),
            allow_missing_points=config.num_points is not None,
        )
    )
    if config.crop_low is not None:
        steps.append(PointCloudCropStep(low=tuple(config.crop_low), high=tuple(config.crop_high), key=key))
    if config.voxel_size is not None:
        steps.append(VoxelDownsampleStep(voxel_size=config.voxel_size, key=key))
    if config.outlier_neighbors > 0:
        steps.append(
            StatisticalOutlierRemovalStep(
                num_neighbors=config.outlier_neighbors, std_ratio=config.outlier_std_ratio, key=key
            )
        )
    if config.num_points is not None:
        steps.append(
            PointCloudSampleStep(
                num_points=config.num_points,
                train_sampling=config.train_sampling,
                eval_sampling=config.eval_sampling,
                seed=config.sampling_seed,
                key=key,
            )
        )
    return steps
