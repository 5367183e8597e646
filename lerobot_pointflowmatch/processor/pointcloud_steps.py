"""Processor steps that turn depth images or raw clouds into the policy's fixed-size cloud.

Each step is a registered LeRobot ``ObservationProcessorStep`` (saved with the policy,
reloaded by lerobot-eval) over the batched torch geometry of
:mod:`lerobot_pointflowmatch.geometry.pointcloud`, on whatever device the tensors are.

Clouds between steps: a tensor (..., N, C) (any leading batch/time dims, xyz first, then
optional rgb) in which a **missing point is a row of NaN**. Depth pixels without a return
and points outside the crop box become NaN rows; voxel downsampling and outlier removal
drop them; the sampling step returns exactly ``num_points`` real points. So clouds of
different sizes batch together with no Python loop over samples, and every step can also
run on its own.

Typical pipeline: depth to points -> crop -> voxel downsample -> (outlier removal) ->
sample. See :func:`lerobot_pointflowmatch.processor.config.pointcloud_steps`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import EnvTransition, ObservationProcessorStep, ProcessorStepRegistry, TransitionKey
from torch import Tensor

from lerobot_pointflowmatch.geometry import pointcloud as pc
from lerobot_pointflowmatch.processor.steps import OBS_POINTCLOUD, PassFeatures

# --------------------------------------------------------------------------- helpers


def split_missing(cloud: Tensor) -> tuple[Tensor, Tensor, tuple[int, ...]]:
    """(..., N, C) cloud with NaN rows -> points (L, N, C) (a view), valid (L, N), lead dims.

    Missing rows keep their NaN: every geometry function ignores rows that are not valid.
    """
    lead = tuple(cloud.shape[:-2])
    flat = cloud.reshape(-1, *cloud.shape[-2:])
    return flat, pc.finite_points(flat), lead


def join_missing(points: Tensor, valid: Tensor, lead: tuple[int, ...]) -> Tensor:
    """Inverse of :func:`split_missing`: invalid rows become NaN, leading dims restored."""
    cloud = torch.where(valid[..., None], points, torch.full((), float("nan"), dtype=points.dtype))
    return cloud.reshape(*lead, *cloud.shape[-2:])


def _get_cloud(observation: dict[str, Any], key: str, step: str) -> Tensor:
    if key not in observation:
        raise KeyError(
            f"{step}: the observation has no point cloud at '{key}'; its keys are {sorted(observation)}."
        )
    cloud = torch.as_tensor(observation[key])
    if cloud.ndim < 2 or cloud.shape[-1] not in (3, 6):
        raise ValueError(
            f"{step}: '{key}' must be (..., N, 3) or (..., N, 6), got shape {tuple(cloud.shape)}."
        )
    if cloud.shape[-2] == 0:
        raise pc.EmptyPointCloudError(
            f"{step}: '{key}' is an empty point cloud (shape {tuple(cloud.shape)})."
        )
    if not cloud.is_floating_point():
        cloud = cloud.float()
    return cloud


def _as_matrix(value: Any, size: int, what: str) -> Tensor:
    """A (..., size, size) float32 camera matrix, checked: a 3x3 pinhole matrix needs positive
    focal lengths, a 4x4 camera-to-world pose must be a rigid transform."""
    matrix = torch.as_tensor(value, dtype=torch.float32)
    if matrix.shape[-2:] != (size, size):
        raise ValueError(
            f"{what} must be ({size}, {size}) (or batched (..., {size}, {size})), got {tuple(matrix.shape)}."
        )
    if not bool(torch.isfinite(matrix).all()):
        raise ValueError(f"{what} contains NaN or infinite values.")
    if size == 3:
        focal = matrix[..., [0, 1], [0, 1]]
        if not bool((focal > 0).all()):
            raise ValueError(
                f"{what} needs positive focal lengths fx, fy (entries [0, 0] and [1, 1]), got "
                f"{focal.reshape(-1, 2).tolist()}: every pixel would become a missing point."
            )
    else:
        rotation, last_row = matrix[..., :3, :3], matrix[..., 3, :]
        identity = torch.eye(3).expand_as(rotation)
        orthonormal = torch.allclose(rotation @ rotation.transpose(-1, -2), identity, atol=1e-3)
        proper = bool((torch.linalg.det(rotation) > 0).all())
        bottom = torch.allclose(last_row, torch.tensor([0.0, 0.0, 0.0, 1.0]).expand_as(last_row))
        if not (orthonormal and proper and bottom):
            raise ValueError(
                f"{what} must be a rigid transform: an orthonormal rotation with determinant +1 in the "
                "top-left 3x3, the translation in the last column, and a last row [0, 0, 0, 1]."
            )
    return matrix


# On the CPU the batch is processed a few clouds at a time: each elementwise pass then
# stays in cache, which measured about 1.5x faster per batch than one pass over all of it.
CPU_CHUNK_POINTS = 2**17


class _CloudStep(ObservationProcessorStep):
    """A step over the cloud at ``self.key``: (..., N, C) with NaN rows in and out.

    Subclasses implement :meth:`process` on flat (L, N, C) points with their (L, N) mask;
    ``checks_empty`` names what to blame when a cloud ends up with no point.
    """

    key: str
    step_name: ClassVar[str] = "point-cloud step"
    checks_empty: ClassVar[str | None] = None

    def process(self, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def process_cpu(self, cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The same as :meth:`process` in one compiled pass over a CPU cloud (L, N, C) with NaN
        rows (:mod:`~lerobot_pointflowmatch.geometry.cpu_kernels`): the result with NaN rows and
        each cloud's (L,) point count. None where a step has no such kernel."""
        return None

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        cloud = _get_cloud(observation, self.key, self.step_name)
        lead = tuple(cloud.shape[:-2])
        flat = cloud.reshape(-1, *cloud.shape[-2:])
        if pc.compiled_on_cpu(flat):
            compiled = self.process_cpu(np.ascontiguousarray(flat.numpy()))  # one layout to compile
            if compiled is not None:
                out, counts = compiled
                if self.checks_empty:
                    pc.check_counts(torch.from_numpy(counts), self.checks_empty)
                observation[self.key] = torch.from_numpy(out).reshape(*lead, *out.shape[-2:])
                return observation
        per_chunk = (
            len(flat) if flat.device.type != "cpu" else max(1, CPU_CHUNK_POINTS // max(1, flat.shape[1]))
        )
        outs = []
        for start in range(0, len(flat), per_chunk):
            points, valid = self.process(*split_missing(flat[start : start + per_chunk])[:2])
            if self.checks_empty:
                pc.check_not_empty(valid, self.checks_empty, offset=start)
            outs.append(join_missing(points, valid, (len(points),)))
        rows = max(o.shape[1] for o in outs)
        if len(outs) > 1 and any(o.shape[1] != rows for o in outs):  # kept counts differ per chunk
            outs = [
                torch.nn.functional.pad(o, (0, 0, 0, rows - o.shape[1]), value=float("nan")) for o in outs
            ]
        out = outs[0] if len(outs) == 1 else torch.cat(outs)
        observation[self.key] = out.reshape(*lead, *out.shape[-2:])
        return observation


# --------------------------------------------------------------------------- depth


def _stack_matrices(matrices: list[Tensor]) -> Tensor:
    """(batch, V, n, n) from V (batch, 1, n, n) camera matrices; a camera's matrix fixed for the
    whole batch stays a stride-0 expansion, so the cameras' rays are computed once, not per image."""
    if all(pc.same_for_every_image(m) for m in matrices):
        return torch.cat([m[:1] for m in matrices], dim=1).expand(matrices[0].shape[0], -1, -1, -1)
    return torch.cat(matrices, dim=1)


@dataclass
class DepthCamera:
    """One depth camera of :class:`DepthToPointCloudStep`.

    Attributes:
        depth_key: observation key of its depth image (..., H, W), or (..., 1, H, W) with
            ``depth_channel``: metric depth in units of the step's ``depth_scale`` (float
            metres, uint16 millimetres, ...). 0, NaN, inf and returns beyond ``max_depth`` or
            at ``min_depth`` and nearer count as no return.
        intrinsics: 3x3 pinhole matrix (OpenCV: x right, y down, z forward), or None to read
            it from ``intrinsics_key`` at every call.
        cam_to_world: 4x4 camera-to-world transform, or None to read it from
            ``cam_to_world_key`` (a moving wrist camera).
        intrinsics_key, cam_to_world_key: observation keys of (..., 3, 3) / (..., 4, 4).
        color_key: observation key of its RGB image, (..., H, W, 3) or (..., 3, H, W), uint8
            or float in [0, 1]; needed for every camera when the step keeps colour.
        depth_channel: the depth carries a channel dim of size 1 before (H, W), as LeRobot
            0.6+ depth image features do ((1, H, W) per frame, ``is_depth_map``). The policy's
            pre-processor sets it on its own step when the policy's input feature for
            ``depth_key`` has that shape (:func:`~lerobot_pointflowmatch.processor.config.pointcloud_steps`).
    """

    depth_key: str
    intrinsics: list[list[float]] | None = None
    cam_to_world: list[list[float]] | None = None
    intrinsics_key: str | None = None
    cam_to_world_key: str | None = None
    color_key: str | None = None
    depth_channel: bool = False

    def __post_init__(self) -> None:
        if self.intrinsics is None and not self.intrinsics_key:
            raise ValueError(f"camera '{self.depth_key}': give intrinsics or intrinsics_key.")
        if self.cam_to_world is None and not self.cam_to_world_key:
            raise ValueError(f"camera '{self.depth_key}': give cam_to_world or cam_to_world_key.")
        if self.intrinsics is not None:
            _as_matrix(self.intrinsics, 3, f"camera '{self.depth_key}' intrinsics")
        if self.cam_to_world is not None:
            _as_matrix(self.cam_to_world, 4, f"camera '{self.depth_key}' cam_to_world")


@ProcessorStepRegistry.register(name="pointflowmatch_depth_to_pointcloud")
@dataclass
class DepthToPointCloudStep(PassFeatures, ObservationProcessorStep):
    """Back-project each camera's depth to world-frame points and merge the cameras.

    Writes ``output_key`` as (..., sum of H*W, 3 or 6), the leading dims those of the depth
    images ((H, W) images give a batch of one); pixels without a return are NaN rows.

    When none of the cameras' depth keys is in the observation but ``output_key`` is, the
    step passes: the cloud was made earlier (a dataset recorded through the same steps).
    Some but not all depth keys present is an error.

    Attributes:
        cameras: the cameras (dicts with the fields of :class:`DepthCamera` in saved configs).
        depth_scale: metres per depth unit (1 for metres, 0.001 for millimetres).
        max_depth: metres; farther returns are dropped (None keeps all).
        min_depth: metres; returns at this depth or nearer are dropped (None keeps all).
        edge_jump: drop returns at depth edges, where neighbouring pixels differ by more than
            this fraction of the depth (flying pixels;
            :func:`~lerobot_pointflowmatch.geometry.pointcloud.depth_edges`). None keeps all.
        use_color: append rgb in [0, 1] from each camera's ``color_key``.
        output_key: where the merged cloud goes.
    """

    cameras: list[DepthCamera] = field(default_factory=list)
    depth_scale: float = 1.0
    max_depth: float | None = None
    min_depth: float | None = None
    edge_jump: float | None = None
    use_color: bool = False
    output_key: str = OBS_POINTCLOUD

    def __post_init__(self) -> None:
        self.cameras = [c if isinstance(c, DepthCamera) else DepthCamera(**c) for c in self.cameras]
        if not self.cameras:
            raise ValueError("DepthToPointCloudStep needs at least one camera.")
        if self.depth_scale <= 0:
            raise ValueError(f"depth_scale must be > 0 (metres per depth unit), got {self.depth_scale}.")
        if self.edge_jump is not None and self.edge_jump <= 0:
            raise ValueError(f"edge_jump must be > 0 (a fraction of the depth), got {self.edge_jump}.")
        if self.use_color:
            missing = [c.depth_key for c in self.cameras if not c.color_key]
            if missing:
                raise ValueError(f"use_color needs a color_key for every camera; missing for {missing}.")

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        present = [c.depth_key for c in self.cameras if c.depth_key in observation]
        if not present and self.output_key in observation:
            return observation
        if len(present) != len(self.cameras):
            missing = [c.depth_key for c in self.cameras if c.depth_key not in observation]
            raise KeyError(
                f"depth to points: {len(self.cameras)} cameras are configured but the observation lacks "
                f"{missing}; its keys are {sorted(observation)}."
            )
        depths, intrinsics, extrinsics, lead = [], [], [], None
        for camera in self.cameras:
            depth = torch.as_tensor(observation[camera.depth_key])
            if camera.depth_channel:
                if depth.ndim < 3 or depth.shape[-3] != 1:
                    raise ValueError(
                        f"depth '{camera.depth_key}' must be (..., 1, H, W) (depth_channel), got shape "
                        f"{tuple(depth.shape)}."
                    )
                depth = depth.squeeze(-3)
            if depth.ndim < 2:
                raise ValueError(
                    f"depth '{camera.depth_key}' must be (..., H, W), got shape {tuple(depth.shape)}."
                )
            depth_lead = tuple(depth.shape[:-2]) or (1,)
            if lead is None:
                lead = depth_lead
            elif depth_lead != lead:
                raise ValueError(
                    f"depth '{camera.depth_key}' has leading dims {depth_lead}, but the first camera has "
                    f"{lead}: every camera needs the same batch/time layout."
                )
            h, w = depth.shape[-2:]
            if h == 0 or w == 0:
                # Caught here: the reshape below cannot infer the batch of a 0-pixel image.
                raise pc.EmptyPointCloudError(
                    f"depth to points: camera '{camera.depth_key}' gave an empty depth image (shape "
                    f"{tuple(observation[camera.depth_key].shape)}, {h} x {w} pixels)."
                )
            depths.append(depth.reshape(-1, h, w))
            batch = depths[-1].shape[0]
            intrinsics.append(
                self._matrix(observation, camera.intrinsics, camera.intrinsics_key, 3, batch, camera)
            )
            extrinsics.append(
                self._matrix(observation, camera.cam_to_world, camera.cam_to_world_key, 4, batch, camera)
            )
        # Cameras of one image size back-project together, one group per size; the merged cloud
        # lists the cameras in their configured order whatever the grouping.
        by_shape: dict[tuple[int, ...], list[int]] = {}
        for i, depth in enumerate(depths):
            by_shape.setdefault(tuple(depth.shape), []).append(i)
        per_camera: dict[int, tuple[Tensor, Tensor]] = {}
        for group in by_shape.values():
            depth = torch.stack([depths[i] for i in group], dim=1).to(torch.float32) * self.depth_scale
            points, valid = pc.depth_to_points(
                depth,
                _stack_matrices([intrinsics[i] for i in group]),
                _stack_matrices([extrinsics[i] for i in group]),
                self.max_depth,
                self.min_depth,
                self.edge_jump,
            )
            if self.use_color:
                batch, h, w = depths[group[0]].shape
                colors = [
                    self._colors(observation[self.cameras[i].color_key], self.cameras[i], batch, h, w)
                    for i in group
                ]
                points = torch.cat([points, torch.cat(colors, dim=1)], -1)
            if len(group) == len(depths):  # one group: already in camera order
                per_camera = {0: (points, valid)}
                break
            for camera, part_points, part_valid in zip(
                group, points.chunk(len(group), dim=1), valid.chunk(len(group), dim=1), strict=True
            ):
                per_camera[camera] = (part_points, part_valid)
        parts = [per_camera[i] for i in sorted(per_camera)]
        points = parts[0][0] if len(parts) == 1 else torch.cat([p for p, _ in parts], dim=1)
        valid = parts[0][1] if len(parts) == 1 else torch.cat([v for _, v in parts], dim=1)
        pc.check_not_empty(
            valid, f"depth to points (no valid depth in {[c.depth_key for c in self.cameras]})"
        )
        # Pixels without a return already have NaN coordinates (depth_to_points): missing rows.
        observation[self.output_key] = points.reshape(*lead, *points.shape[-2:])
        return observation

    def _matrix(self, observation, fixed, key, size: int, batch: int, camera: DepthCamera) -> Tensor:
        """(batch, 1, size, size) camera matrix from the config or the observation."""
        what = f"camera '{camera.depth_key}' {'intrinsics' if size == 3 else 'cam_to_world'}"
        if fixed is not None:
            matrix = _as_matrix(fixed, size, what)
        else:
            if key not in observation:
                raise KeyError(f"{what}: the observation has no '{key}'; its keys are {sorted(observation)}.")
            matrix = _as_matrix(observation[key], size, f"{what} ('{key}')")
        matrix = matrix.reshape(-1, size, size)
        if matrix.shape[0] not in (1, batch):
            raise ValueError(
                f"{what} has {matrix.shape[0]} matrices for {batch} depth images: give one, or one per image."
            )
        return matrix.expand(batch, size, size)[:, None]

    @staticmethod
    def _colors(image: Any, camera: DepthCamera, batch: int, h: int, w: int) -> Tensor:
        """(batch, H*W, 3) rgb in [0, 1] from a channel-last or channel-first image."""
        image = torch.as_tensor(image)
        is_int = not image.is_floating_point()
        if image.shape[-3:] == (h, w, 3):
            rgb = image.reshape(-1, h * w, 3)
        elif image.shape[-3:] == (3, h, w):
            rgb = image.reshape(-1, 3, h * w).transpose(1, 2)
        else:
            raise ValueError(
                f"colour '{camera.color_key}' has shape {tuple(image.shape)}; expected (..., {h}, {w}, 3) or "
                f"(..., 3, {h}, {w}) to match depth '{camera.depth_key}'."
            )
        if rgb.shape[0] != batch:
            raise ValueError(
                f"colour '{camera.color_key}' has {rgb.shape[0]} images for {batch} depth images."
            )
        rgb = rgb.to(torch.float32)
        return rgb / 255.0 if is_int else rgb

    def get_config(self) -> dict[str, Any]:
        return {
            "cameras": [asdict(c) for c in self.cameras],
            "depth_scale": self.depth_scale,
            "max_depth": self.max_depth,
            "min_depth": self.min_depth,
            "edge_jump": self.edge_jump,
            "use_color": self.use_color,
            "output_key": self.output_key,
        }


# --------------------------------------------------------------------------- crop, voxel, outliers


@ProcessorStepRegistry.register(name="pointflowmatch_pointcloud_crop")
@dataclass
class PointCloudCropStep(PassFeatures, _CloudStep):
    """Keep the points inside the axis-aligned box ``low <= xyz <= high`` (world frame).

    Only the points inside are kept: each cloud's, in their order, then NaN rows up to the
    largest count (so the cloud gets shorter). A cloud left empty raises
    :class:`~lerobot_pointflowmatch.geometry.pointcloud.EmptyPointCloudError`.
    """

    low: tuple[float, float, float] = (-1.0, -1.0, -1.0)
    high: tuple[float, float, float] = (1.0, 1.0, 1.0)
    key: str = OBS_POINTCLOUD

    def __post_init__(self) -> None:
        self.low, self.high = tuple(float(v) for v in self.low), tuple(float(v) for v in self.high)
        if (
            len(self.low) != 3
            or len(self.high) != 3
            or not all(a < b for a, b in zip(self.low, self.high, strict=False))
        ):
            raise ValueError(
                f"crop box needs low < high in x, y and z; got low={self.low}, high={self.high}."
            )

    step_name: ClassVar[str] = "crop"

    @property
    def checks_empty(self) -> str:
        return f"the workspace crop to low={list(self.low)}, high={list(self.high)}"

    def process(self, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
        # Only the points inside move on: the box holds a fraction of a depth image's pixels,
        # and every later step then reads that fraction.
        return pc.compact(points, pc.crop(points, valid, torch.tensor(self.low), torch.tensor(self.high)))

    def process_cpu(self, cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from lerobot_pointflowmatch.geometry import cpu_kernels  # numba: imported when first needed

        # The bounds as process() compares them: float32, then in the cloud's dtype.
        low, high = (torch.tensor(b).numpy().astype(cloud.dtype) for b in (self.low, self.high))
        return cpu_kernels.crop(cloud, low, high)

    def get_config(self) -> dict[str, Any]:
        return {"low": list(self.low), "high": list(self.high), "key": self.key}


@ProcessorStepRegistry.register(name="pointflowmatch_voxel_downsample")
@dataclass
class VoxelDownsampleStep(PassFeatures, _CloudStep):
    """One point per occupied voxel of a world-fixed grid (its centroid, colour included).

    The output has as many rows as the batch's fullest cloud; the others are padded with
    NaN rows (missing points).
    """

    voxel_size: float = 0.01
    key: str = OBS_POINTCLOUD

    def __post_init__(self) -> None:
        if self.voxel_size <= 0:
            raise ValueError(f"voxel_size must be > 0 metres, got {self.voxel_size}.")

    step_name: ClassVar[str] = "voxel downsampling"

    def process(self, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
        return pc.voxel_downsample(points, valid, self.voxel_size)

    def process_cpu(self, cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from lerobot_pointflowmatch.geometry import cpu_kernels  # numba: imported when first needed

        return cpu_kernels.voxel_downsample(cloud, self.voxel_size, np.zeros(3, dtype=cloud.dtype))

    def get_config(self) -> dict[str, Any]:
        return {"voxel_size": self.voxel_size, "key": self.key}


@ProcessorStepRegistry.register(name="pointflowmatch_statistical_outlier_removal")
@dataclass
class StatisticalOutlierRemovalStep(PassFeatures, _CloudStep):
    """Drop points whose mean distance to their k nearest neighbours is unusually large.

    For real sensors (flying pixels at depth edges, as the depth-noise model of
    :mod:`~lerobot_pointflowmatch.envs.depth_noise` makes them); exact simulated depth has none.
    Same rule as open3d's ``remove_statistical_outlier(num_neighbors, std_ratio)``, with exact
    k-NN (:func:`~lerobot_pointflowmatch.geometry.pointcloud.statistical_outlier_mask`: a k-d
    tree on the CPU, brute force on a GPU, where voxel downsampling first keeps it fast).
    """

    num_neighbors: int = 20
    std_ratio: float = 2.0
    key: str = OBS_POINTCLOUD

    def __post_init__(self) -> None:
        if self.num_neighbors < 1 or self.std_ratio <= 0:
            raise ValueError(
                f"outlier removal needs num_neighbors >= 1 and std_ratio > 0, got {self.num_neighbors} and "
                f"{self.std_ratio}."
            )

    step_name: ClassVar[str] = "outlier removal"
    checks_empty: ClassVar[str] = "statistical outlier removal"

    def process(self, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
        return points, pc.statistical_outlier_mask(points, valid, self.num_neighbors, self.std_ratio)

    def get_config(self) -> dict[str, Any]:
        return {"num_neighbors": self.num_neighbors, "std_ratio": self.std_ratio, "key": self.key}


# --------------------------------------------------------------------------- sampling


@ProcessorStepRegistry.register(name="pointflowmatch_pointcloud_sample")
@dataclass
class PointCloudSampleStep(ObservationProcessorStep):
    """Exactly ``num_points`` real points per cloud: the policy's fixed-size input.

    Training and evaluation run the same pipeline; only the sampling mode differs. A
    transition that carries an action is a training batch (lerobot-train's batches do;
    lerobot-eval's and a robot's observations do not) and uses ``train_sampling``; any other
    uses ``eval_sampling``. Modes: ``random`` (a fresh uniform subset from torch's RNG),
    ``seeded`` (a uniform subset from a generator seeded with ``seed`` at every call:
    the same batch gets the same subsets), ``fps`` (farthest-point sampling from the first
    point: deterministic, even coverage).

    Fewer real points than ``num_points``: all of them are kept and repeated cyclically
    (resampling with repetition, never zero padding). An empty cloud raises, naming the
    step that emptied it.
    """

    num_points: int = 256
    train_sampling: str = "random"
    eval_sampling: str = "fps"
    seed: int = 0
    key: str = OBS_POINTCLOUD

    def __post_init__(self) -> None:
        if self.num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {self.num_points}.")
        for name in ("train_sampling", "eval_sampling"):
            if getattr(self, name) not in pc.SAMPLING_MODES:
                raise ValueError(
                    f"{name}={getattr(self, name)!r} is unknown; choose one of {pc.SAMPLING_MODES}."
                )
        self._training = False

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        self._training = transition.get(TransitionKey.ACTION) is not None
        return super().__call__(transition)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        points, valid, lead = split_missing(_get_cloud(observation, self.key, "sampling"))
        mode = self.train_sampling if self._training else self.eval_sampling
        observation[self.key] = self.sample(points, valid, mode).reshape(
            *lead, self.num_points, points.shape[-1]
        )
        return observation

    def sample(self, points: Tensor, valid: Tensor, mode: str) -> Tensor:
        """(L, num_points, C) from points (L, N, C) and valid (L, N)."""
        generator = None
        if mode == "seeded":
            generator = torch.Generator(device=points.device).manual_seed(self.seed)
        return pc.sample_points(points, valid, self.num_points, mode, generator=generator)

    def get_config(self) -> dict[str, Any]:
        return {
            "num_points": self.num_points,
            "train_sampling": self.train_sampling,
            "eval_sampling": self.eval_sampling,
            "seed": self.seed,
            "key": self.key,
        }

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        observation = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        channels = observation[self.key].shape[-1] if self.key in observation else 3
        observation[self.key] = PolicyFeature(FeatureType.STATE, (self.num_points, channels))
        return {**features, PipelineFeatureType.OBSERVATION: observation}
