"""What ``pfm-view`` logs to rerun, and reading a ``.rrd`` back.

Entity tree (world = the calibration file's ``base`` frame, the frame of the clouds, the crop box
and the end-effector actions; timeline ``frame_index``, the episode's frame, from 0):

==========================================  ========  =================================================
entity                                      when      what
==========================================  ========  =================================================
``world``                                   static    ``ViewCoordinates`` right-handed, z up
``world/crop_box``                          static    ``Boxes3D``: the pre-processor's crop box
``world/cameras/<camera>``                  static    ``Transform3D``: camera-to-world pose (OpenCV
                                                      axes) and ``Arrows3D``: its x, y, z axes
``world/cameras/<camera>/image``            static    ``Pinhole``: intrinsics, W x H, x right y down z
                                                      forward
``world/cameras/<camera>/image/depth``      per step  ``DepthImage``: the depth image (metres = value *
                                                      ``depth_unit_m``; 0 no return), so it lives in 3D
``world/cameras/<camera>/image/rgb``        per step  ``Image``: the camera's RGB image, if recorded
``images/<camera>/depth``, ``.../rgb``      per step  the same for a camera with no calibration (2D)
``world/cloud``                             per step  ``Points3D``: the processed cloud, world frame, (N,
                                                      3) metres (coloured when it carries rgb)
``world/end_effector``                      per step  ``Points3D``: the state's xyz
``world/action_chunk/<block>``              per chunk ``LineStrips3D``: the xyz of each action of the
                                                      policy's predicted chunk (one strip per xyz
                                                      block of the action layout), unnormalized
``world/recorded_actions/<block>``          static    ``LineStrips3D``: a dataset episode's recorded
                                                      action xyz, the whole episode
==========================================  ========  =================================================

A camera is named by its key in the calibration file, which is the robot's camera key: its depth
is ``observation.images.<camera>_depth`` and its RGB ``observation.images.<camera>`` (as
``lerobot-record`` stores a RealSense's and the simulated Panda's).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_pointflowmatch.geometry.layout import EUCLIDEAN, ActionLayout, Block

IMAGES_PREFIX = "observation.images."
TIMELINE = "frame_index"
AXIS_LENGTH_M = 0.05
_XYZ_BLOCK = re.compile(r"(^|[_.])xyz$")


@dataclass(frozen=True)
class CameraView:
    """One camera as the viewer shows it.

    Attributes:
        name: the camera's key (entity ``world/cameras/<name>``).
        depth_key, rgb_key: observation keys of its depth (``(1, H, W)``, ``(H, W)`` or ``(H, W,
            1)``) and RGB image (``(3, H, W)`` float in [0, 1] or ``(H, W, 3)`` uint8), or None.
        intrinsics: (3, 3) pinhole matrix, or None (no calibration: shown in 2D only).
        cam_to_world: (4, 4) camera-to-world pose, or None.
        width, height: image size in pixels (for the pinhole).
        depth_unit_m: metres per depth value (0.001: millimetres).
    """

    name: str
    depth_key: str | None
    rgb_key: str | None
    intrinsics: np.ndarray | None = None
    cam_to_world: np.ndarray | None = None
    width: int | None = None
    height: int | None = None
    depth_unit_m: float = 0.001

    @property
    def calibrated(self) -> bool:
        return self.intrinsics is not None and self.cam_to_world is not None


def camera_name(depth_key: str) -> str:
    """``observation.images.front_depth`` -> ``front``."""
    name = depth_key[len(IMAGES_PREFIX) :] if depth_key.startswith(IMAGES_PREFIX) else depth_key
    return name[: -len("_depth")] if name.endswith("_depth") else name


def cameras_from_calibration(calibration, keys: Sequence[str] | None = None) -> list[CameraView]:
    """A :class:`CameraView` per camera of a calibration file (its depth at
    ``observation.images.<name>_depth``, its RGB at ``observation.images.<name>``); with ``keys``
    (the observation's), a stream not among them is None."""
    views = []
    for name, camera in calibration.cameras.items():
        depth_key, rgb_key = f"{IMAGES_PREFIX}{name}_depth", f"{IMAGES_PREFIX}{name}"
        if keys is not None:
            depth_key = depth_key if depth_key in keys else None
            rgb_key = rgb_key if rgb_key in keys else None
        views.append(
            CameraView(
                name=name,
                depth_key=depth_key,
                rgb_key=rgb_key,
                intrinsics=np.asarray(camera.intrinsics, dtype=np.float64),
                cam_to_world=np.asarray(camera.cam_to_frame, dtype=np.float64),
                width=camera.width,
                height=camera.height,
                depth_unit_m=camera.depth_unit_m,
            )
        )
    return views


def cameras_from_steps(steps: Sequence[Any], keys: Sequence[str] = ()) -> list[CameraView]:
    """The cameras of a pre-processor's ``DepthToPointCloudStep`` (fixed intrinsics and poses
    only; a camera whose matrices come with each observation is shown uncalibrated). A camera
    whose colour the policy does not read shows ``observation.images.<camera>`` when that is among
    ``keys``."""
    views = []
    for step in steps:
        if type(step).__name__ != "DepthToPointCloudStep":
            continue
        for camera in step.cameras:
            name = camera_name(camera.depth_key)
            rgb_key = camera.color_key or f"{IMAGES_PREFIX}{name}"
            views.append(
                CameraView(
                    name=name,
                    depth_key=camera.depth_key,
                    rgb_key=rgb_key if camera.color_key or rgb_key in keys else None,
                    intrinsics=None if camera.intrinsics is None else np.asarray(camera.intrinsics),
                    cam_to_world=None if camera.cam_to_world is None else np.asarray(camera.cam_to_world),
                    depth_unit_m=step.depth_scale,
                )
            )
    return views


def uncalibrated_cameras(keys: Sequence[str], known: Sequence[CameraView] = ()) -> list[CameraView]:
    """Views of the image keys no calibrated camera covers: ``..._depth`` keys as depth, the
    others as RGB, paired by name (shown in 2D under ``images/``)."""
    covered = {k for view in known for k in (view.depth_key, view.rgb_key) if k}
    names: dict[str, dict[str, str]] = {}
    for key in keys:
        if not key.startswith(IMAGES_PREFIX) or key in covered:
            continue
        kind = "depth" if key.endswith("_depth") else "rgb"
        names.setdefault(camera_name(key), {})[kind] = key
    return [CameraView(name, streams.get("depth"), streams.get("rgb")) for name, streams in names.items()]


def xyz_blocks(layout: ActionLayout) -> list[Block]:
    """The blocks of a layout that are absolute positions: 3-wide Euclidean blocks named ``xyz``
    or ``<prefix>_xyz`` (``delta_xyz`` is a displacement, not a place, and is left out)."""
    return [
        b
        for b in layout.blocks
        if b.kind == EUCLIDEAN and b.width == 3 and _XYZ_BLOCK.search(b.name) and "delta" not in b.name
    ]


def to_numpy(value: Any) -> np.ndarray:
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value)


def depth_image(value: Any) -> np.ndarray:
    """(H, W) float32 depth from (1, H, W), (H, W, 1) or (H, W); batch dims of 1 dropped."""
    depth = to_numpy(value)
    while depth.ndim > 2 and depth.shape[0] == 1:
        depth = depth[0]
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise ValueError(f"a depth image must be (1, H, W), (H, W, 1) or (H, W), got shape {depth.shape}.")
    return depth.astype(np.float32, copy=False)


def rgb_image(value: Any) -> np.ndarray:
    """(H, W, 3) uint8 from (3, H, W) floats in [0, 1] or (H, W, 3) uint8; batch dims of 1 dropped."""
    image = to_numpy(value)
    while image.ndim > 3 and image.shape[0] == 1:
        image = image[0]
    if image.ndim == 3 and image.shape[0] == 3 and image.shape[-1] != 3:
        image = np.moveaxis(image, 0, -1)
    if image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"an RGB image must be (3, H, W) or (H, W, 3), got shape {image.shape}.")
    if image.dtype != np.uint8:
        image = (np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8)
    return image


class EpisodeRecorder:
    """Logs one episode to a rerun ``RecordingStream`` (entity tree: module docstring).

    Args:
        stream: the rerun recording (with a file sink or a viewer).
        cameras: the cameras to show.
        action_layout: the layout of the policy's or dataset's actions (which dims are xyz).
        state_layout: the layout of ``observation.state`` (its xyz is the end effector), or None.
        point_radius_m: radius of the cloud's points in the 3D view.
    """

    def __init__(
        self,
        stream,
        cameras: Sequence[CameraView],
        action_layout: ActionLayout | None = None,
        state_layout: ActionLayout | None = None,
        point_radius_m: float = 0.004,
    ):
        import rerun as rr

        self.rr = rr
        self.stream = stream
        self.cameras = list(cameras)
        self.action_blocks = xyz_blocks(action_layout) if action_layout is not None else []
        self.state_blocks = xyz_blocks(state_layout) if state_layout is not None else []
        self.point_radius_m = point_radius_m

    # ------------------------------------------------------------------ static

    def log_static(self, crop_box: tuple[Sequence[float], Sequence[float]] | None = None) -> None:
        """The world's axes, the crop box (low, high: metres, world frame) and each calibrated
        camera's pose, axes and pinhole."""
        rr, log = self.rr, self.stream.log
        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if crop_box is not None:
            low, high = (np.asarray(v, dtype=np.float64) for v in crop_box)
            log(
                "world/crop_box",
                rr.Boxes3D(centers=[(low + high) / 2], half_sizes=[(high - low) / 2], colors=[(255, 200, 0)]),
                static=True,
            )
        for camera in self.cameras:
            if not camera.calibrated:
                continue
            path = f"world/cameras/{camera.name}"
            pose = camera.cam_to_world
            log(path, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]), static=True)
            log(
                path,
                rr.Arrows3D(
                    vectors=np.eye(3) * AXIS_LENGTH_M,
                    colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)],
                ),
                static=True,
            )
            width, height = camera.width, camera.height
            if width is None or height is None:  # from the principal point, pixel centres at integers
                width = int(round(2 * camera.intrinsics[0, 2] + 1))
                height = int(round(2 * camera.intrinsics[1, 2] + 1))
            log(
                f"{path}/image",
                rr.Pinhole(
                    image_from_camera=camera.intrinsics,
                    resolution=[width, height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                ),
                static=True,
            )

    def log_recorded_actions(self, actions: np.ndarray) -> None:
        """A dataset episode's actions (T, A) as one static path per xyz block."""
        actions = to_numpy(actions)
        for block in self.action_blocks:
            self.stream.log(
                f"world/recorded_actions/{block.name}",
                self.rr.LineStrips3D([actions[:, block.dims]], colors=[(150, 150, 150)]),
                static=True,
            )

    # ------------------------------------------------------------------ per step

    def log_frame(
        self,
        index: int,
        observation: Mapping[str, Any],
        cloud: np.ndarray | None = None,
        chunk: np.ndarray | None = None,
    ) -> None:
        """One time step.

        Args:
            index: the frame's index in the episode (timeline ``frame_index``).
            observation: the frame's observation: images under their keys (any layout of
                :func:`depth_image` / :func:`rgb_image`) and ``observation.state``.
            cloud: the processed cloud, (N, 3) or (N, 6) metres in the world frame (rgb in [0, 1]
                after xyz); NaN rows (missing points) are dropped. None: not logged.
            chunk: the predicted action chunk, (H, A) unnormalized, or None (no new chunk).
        """
        rr, log = self.rr, self.stream.log
        self.stream.set_time(TIMELINE, sequence=int(index))
        for camera in self.cameras:
            base = f"world/cameras/{camera.name}/image" if camera.calibrated else f"images/{camera.name}"
            if camera.depth_key and camera.depth_key in observation:
                depth = depth_image(observation[camera.depth_key])
                log(f"{base}/depth", rr.DepthImage(depth, meter=1.0 / camera.depth_unit_m))
            if camera.rgb_key and camera.rgb_key in observation:
                log(f"{base}/rgb", rr.Image(rgb_image(observation[camera.rgb_key])))
        if cloud is not None:
            points = to_numpy(cloud).reshape(-1, to_numpy(cloud).shape[-1]).astype(np.float32)
            points = points[np.isfinite(points[:, :3]).all(axis=1)]
            colors = (np.clip(points[:, 3:6], 0, 1) * 255).astype(np.uint8) if points.shape[1] >= 6 else None
            log("world/cloud", rr.Points3D(points[:, :3], colors=colors, radii=self.point_radius_m))
        state = observation.get("observation.state")
        if state is not None and self.state_blocks:
            state = to_numpy(state).reshape(-1)
            log(
                "world/end_effector",
                rr.Points3D([state[b.dims] for b in self.state_blocks], radii=0.01, colors=[(255, 0, 255)]),
            )
        if chunk is not None:
            chunk = to_numpy(chunk)
            chunk = chunk.reshape(-1, chunk.shape[-1])
            for block in self.action_blocks:
                log(
                    f"world/action_chunk/{block.name}",
                    rr.LineStrips3D([chunk[:, block.dims]], colors=[(0, 220, 255)], radii=0.004),
                )


# --------------------------------------------------------------------------- reading back


@dataclass
class EntitySummary:
    """What a ``.rrd`` holds for one entity: its static rows, its rows on ``frame_index`` and the
    archetypes logged to it (``Points3D``, ``DepthImage``, ...)."""

    static_rows: int = 0
    rows: int = 0
    archetypes: set[str] | None = None


def read_rrd(path: str | Path) -> dict[str, EntitySummary]:
    """{entity path (without the leading ``/``): :class:`EntitySummary`} of a ``.rrd`` file's first
    recording, read with rerun's chunk reader (``rerun.chunk.RrdReader``, rerun-sdk 0.45; an
    older rerun-sdk without it is refused, naming the version)."""
    try:
        from rerun.chunk import RrdReader
    except ImportError as error:
        import rerun

        raise ImportError(
            f"read_rrd reads .rrd files with rerun.chunk.RrdReader (rerun-sdk 0.45); this is rerun-sdk "
            f"{rerun.__version__}: open the file in the viewer (rerun {path}) instead."
        ) from error

    out: dict[str, EntitySummary] = {}
    for chunk in RrdReader(Path(path)).stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__"):  # rerun's own properties
            continue
        summary = out.setdefault(entity, EntitySummary(archetypes=set()))
        if chunk.is_static:
            summary.static_rows += chunk.num_rows
        elif TIMELINE in chunk.timeline_names:
            summary.rows += chunk.num_rows
        for field in chunk.to_record_batch().schema:
            meta = {k.decode(): v.decode() for k, v in (field.metadata or {}).items()}
            archetype = meta.get("rerun:archetype") or meta.get("rerun.archetype")
            if archetype:
                summary.archetypes.add(archetype.split(".")[-1])
    return out
