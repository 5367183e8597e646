"""Batched point-cloud geometry in torch: depth to points, crop, voxel grid, fixed-size sampling.

One implementation serves the simulator, datasets and real RGB-D cameras, on whatever
device the tensors live. Clouds are padded tensors with a validity mask, so a batch of
clouds of different sizes is processed without a Python loop over samples:

- ``points``: (B, N, C) float, xyz first, then optional channels (rgb) that travel with
  their point through every step;
- ``valid``: (B, N) bool, which rows are real points.

Written here rather than taken from open3d: open3d works on one cloud at a time on the
CPU, is slower than torch for crop + voxel on these sizes (see the benchmark), and would be
a 500 MB dependency of every install.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

SAMPLING_MODES = ("random", "seeded", "fps")


class EmptyPointCloudError(ValueError):
    """A processing step left a cloud with no points."""


def depth_to_points(
    depth: Tensor,
    intrinsics: Tensor,
    cam_to_world: Tensor,
    max_depth: float | None = None,
    min_depth: float | None = None,
    edge_jump: float | None = None,
) -> tuple[Tensor, Tensor]:
    """Back-project metric depth images to world-frame points (OpenCV camera convention).

    Camera frame: x right, y down, z forward (the viewing direction); pixel (u, v) with u the
    column and v the row, ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy``.

    Args:
        depth: (B, V, H, W) metres, V cameras. 0, negative, NaN, inf or beyond ``max_depth``
            mean no return.
        intrinsics: (B, V, 3, 3), or (V, 3, 3) / (1, V, 3, 3) for every image alike.
        cam_to_world: (B, V, 4, 4), or (V, 4, 4) / (1, V, 4, 4) for every image alike.
        max_depth: drop returns farther than this (metres).
        min_depth: drop returns this near or nearer (metres): depth stored as LeRobot video
            comes back clamped to its ``video.depth_min`` (0.01 m) where there was no return.
        edge_jump: drop the returns at depth edges (:func:`depth_edges` with this ratio), where a
            stereo camera's flying pixels are.
    Returns:
        points (B, V*H*W, 3) in the world frame (rows without a return are NaN) and valid
        (B, V*H*W).
    """
    if depth.dim() != 4:
        raise ValueError(f"depth must be (B, V, H, W), got shape {tuple(depth.shape)}.")
    b, v, h, w = depth.shape
    if intrinsics.shape[-2:] != (3, 3) or cam_to_world.shape[-2:] != (4, 4):
        raise ValueError(
            f"intrinsics must be (..., 3, 3) and cam_to_world (..., 4, 4), got {tuple(intrinsics.shape)} "
            f"and {tuple(cam_to_world.shape)}."
        )
    if intrinsics.shape[-3] != v or cam_to_world.shape[-3] != v:
        raise ValueError(
            f"{v} depth images but {intrinsics.shape[-3]} intrinsics and {cam_to_world.shape[-3]} extrinsics."
        )
    for name, matrix in (("intrinsics", intrinsics), ("cam_to_world", cam_to_world)):
        if matrix.dim() == 4 and matrix.shape[0] not in (1, b):
            raise ValueError(
                f"{name} has {matrix.shape[0]} batch entries for {b} depth images: give 1 or {b}."
            )
    if edge_jump is not None:
        _check_edge_jump(edge_jump)
    if _compiled_depth_on_cpu(depth):
        from lerobot_pointflowmatch.geometry import cpu_kernels  # numba: imported when first needed

        rays, origins = _camera_rays(intrinsics, cam_to_world, b, h, w, depth)
        points, valid = cpu_kernels.depth_to_points(
            *(np.ascontiguousarray(t.numpy()) for t in (depth, rays, origins)),
            -np.inf if min_depth is None else min_depth,
            np.inf if max_depth is None else max_depth,
            edge_jump or 0.0,
        )
        return torch.from_numpy(points), torch.from_numpy(valid)
    valid = torch.isfinite(depth) & (depth > 0)
    if max_depth is not None:
        valid &= depth <= max_depth
    if min_depth is not None:
        valid &= depth > min_depth
    if edge_jump is not None:
        valid &= ~depth_edges(depth.masked_fill(~valid, float("nan")), edge_jump)
    # Each pixel's world point is origin + z * ray, with the ray R K^-1 (u, v, 1) computed once
    # per camera (not per image when the cameras are fixed): one fused pass over the pixels.
    # No return gives z = NaN, so its point is NaN with no masking pass.
    rays, origins = _camera_rays(intrinsics, cam_to_world, b, h, w, depth)
    z = depth.masked_fill(~valid, float("nan"))
    world = torch.addcmul(origins[:, :, None, None, :], z[..., None], rays)
    return world.reshape(b, v * h * w, 3), valid.reshape(b, v * h * w)


def depth_edges(depth: Tensor, ratio: float) -> Tensor:
    """The pixels at depth edges: those whose depth differs from a 4-neighbour's by more than
    ``ratio`` times the nearer of the two depths.

    A stereo camera's flying pixels (depth matched across an edge, between the near and the far
    surface) sit there; so do the true outline pixels on both sides of the edge, which go too.
    A surface seen obliquely enough that neighbours differ by ``ratio`` of their depth counts as
    an edge. Pixels without a return (NaN) have no neighbours and make no edge.

    Args:
        depth: (..., H, W) metres, NaN where there is no return.
        ratio: > 0, e.g. 0.03: a 3 cm jump between neighbouring pixels at 1 m.
    Returns:
        (..., H, W) bool.
    """
    _check_edge_jump(ratio)
    edges = torch.zeros(depth.shape, dtype=torch.bool, device=depth.device)
    for dim in (-1, -2):
        n = depth.shape[dim]
        if n < 2:
            continue
        first, second = depth.narrow(dim, 0, n - 1), depth.narrow(dim, 1, n - 1)
        jump = (first - second).abs() > ratio * torch.minimum(first, second)  # NaN compares False
        edges.narrow(dim, 0, n - 1).logical_or_(jump)
        edges.narrow(dim, 1, n - 1).logical_or_(jump)
    return edges


def _check_edge_jump(ratio: float) -> None:
    if ratio <= 0:
        raise ValueError(f"edge_jump must be > 0 (a fraction of the depth), got {ratio}.")


def same_for_every_image(matrix: Tensor) -> bool:
    """Whether camera matrices (V, n, n) or (B, V, n, n) are one set for the whole batch: given
    once, with a batch of one, or expanded over the batch with stride 0 (a fixed camera). Such
    cameras' rays are computed once, not per image."""
    return matrix.dim() == 3 or matrix.shape[0] == 1 or matrix.stride(0) == 0


def _camera_rays(
    intrinsics: Tensor, cam_to_world: Tensor, batch: int, h: int, w: int, like: Tensor
) -> tuple[Tensor, Tensor]:
    """World-frame rays of unit depth (B', V, H, W, 3) and camera origins (B', V, 3), on
    ``like``'s device and dtype; B' = 1 when every image shares its camera's matrices (given
    once, or expanded over the batch with stride 0), else ``batch``."""

    v = intrinsics.shape[-3]
    if same_for_every_image(intrinsics) and same_for_every_image(cam_to_world):
        intrinsics = intrinsics.reshape(-1, v, 3, 3)[:1]
        cam_to_world = cam_to_world.reshape(-1, v, 4, 4)[:1]
    else:
        intrinsics, cam_to_world = intrinsics.expand(batch, v, 3, 3), cam_to_world.expand(batch, v, 4, 4)
    intrinsics, cam_to_world = intrinsics.to(like), cam_to_world.to(like)  # after [:1]: no per-image copy
    rows = torch.arange(h, device=like.device, dtype=like.dtype).view(1, 1, h, 1)
    cols = torch.arange(w, device=like.device, dtype=like.dtype).view(1, 1, 1, w)
    fx, fy = intrinsics[..., 0, 0, None, None], intrinsics[..., 1, 1, None, None]
    cx, cy = intrinsics[..., 0, 2, None, None], intrinsics[..., 1, 2, None, None]
    x, y = (cols - cx) / fx, (rows - cy) / fy  # (B', V, 1, W), (B', V, H, 1): camera-frame ray at z = 1
    rot = cam_to_world[..., :3, :3]  # columns: the camera's axes in the world frame
    axis = [rot[..., :, j][:, :, None, None, :] for j in range(3)]  # (B', V, 1, 1, 3) each
    rays = x[..., None] * axis[0] + y[..., None] * axis[1] + axis[2]
    return rays, cam_to_world[..., :3, 3]


def _compiled_depth_on_cpu(depth: Tensor) -> bool:
    """Whether ``cpu_kernels.depth_to_points`` takes these depth images: float32 on the CPU."""
    return depth.device.type == "cpu" and depth.dtype == torch.float32 and not depth.requires_grad


def compiled_on_cpu(points: Tensor) -> bool:
    """Whether ``cpu_kernels`` takes this (B, N, C) cloud: on the CPU, float32 / float64, no
    autograd; other clouds (GPU, float16, bfloat16) run the torch code."""
    return (
        points.device.type == "cpu"
        and points.dim() == 3
        and points.dtype in (torch.float32, torch.float64)
        and not points.requires_grad
    )


def finite_points(points: Tensor) -> Tensor:
    """(B, N) True where a point's xyz are all finite.

    Tests the sum of the coordinates (finite values cannot add up to inf at coordinate
    scales): one pass instead of a reduction over a dimension of size 3, which torch does
    slowly on the CPU, where a compiled loop makes it (for float32 / float64 (B, N, C) clouds).
    """
    if compiled_on_cpu(points):
        from lerobot_pointflowmatch.geometry import cpu_kernels  # numba: imported when first needed

        return torch.from_numpy(cpu_kernels.finite_rows(np.ascontiguousarray(points.numpy())))
    return torch.isfinite(points[..., 0] + points[..., 1] + points[..., 2])


def crop(points: Tensor, valid: Tensor, low: Tensor, high: Tensor) -> Tensor:
    """Keep the points inside the axis-aligned box ``low <= xyz <= high``.

    Args:
        points: (B, N, C). valid: (B, N). low, high: (3,).
    Returns:
        The new (B, N) validity mask (NaN coordinates are never inside).
    """
    low, high = low.tolist(), high.tolist()
    inside = valid.clone()
    for axis in range(3):  # per axis: avoids a (B, N, 3) intermediate and a slow size-3 reduction
        coordinate = points[..., axis]
        inside &= (coordinate >= low[axis]) & (coordinate <= high[axis])
    return inside


def compact(points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Each cloud's valid points moved to its front in their order, the rest dropped.

    Args:
        points: (B, N, C). valid: (B, N).
    Returns:
        points (B, M, C), M the largest valid count, rows past a cloud's count NaN; and valid
        (B, M). Unchanged when some cloud has every point valid.
    """
    counts = valid.sum(dim=-1)
    size = int(counts.max()) if len(counts) else 0
    if size == points.shape[1]:
        return points, valid
    kept = torch.arange(size, device=points.device)[None, :] < counts[:, None]
    out = points.new_full((points.shape[0], size, points.shape[-1]), float("nan"))
    # masked_scatter_ fills the kept slots in row-major order: row by row, as points[valid] lists them.
    out.masked_scatter_(kept[..., None].expand_as(out), points[valid])
    return out, kept


def voxel_downsample(
    points: Tensor, valid: Tensor, voxel_size: float, origin: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """One point per occupied voxel: the centroid (of every channel) of its points.

    Voxels are the cells ``floor((xyz - origin) / voxel_size)`` of a grid fixed in the world
    (``origin`` defaults to 0), so the grid does not shift with the cloud's extent and the same
    scene gives the same voxels at training and at evaluation. (open3d's ``voxel_down_sample``
    puts the origin at each cloud's minimum bound minus half a voxel; pass that origin to get
    its result.)

    Args:
        points: (B, N, C). valid: (B, N). voxel_size: metres, > 0. origin: (3,) or None.
    Returns:
        points (B, M, C) and valid (B, M), M the largest voxel count of the batch; each
        cloud's voxels come first, in the order of their grid keys.
    """
    if voxel_size <= 0:
        raise ValueError(f"voxel_size must be > 0, got {voxel_size}.")
    b, _, c = points.shape
    device = points.device
    # Only valid points enter the sort: after a crop they are usually a small fraction.
    cloud, index = torch.nonzero(valid, as_tuple=True)
    kept = points[cloud, index]  # (P, C)
    xyz = kept[:, :3] if origin is None else kept[:, :3] - origin.to(kept)
    cells = torch.floor(xyz / voxel_size)
    if len(kept):
        lo = cells.amin(dim=0)
        span = (cells.amax(dim=0) - lo + 1).to(torch.int64).tolist()
        cells = cells - lo
    else:
        span = [1, 1, 1]
    volume = span[0] * span[1] * span[2]
    if b * volume >= 2**62:
        raise ValueError(
            f"the cloud spans {span} voxels of {voxel_size} m: too far apart for a voxel grid; "
            "crop it to the workspace first."
        )
    # One integer key per (cloud, voxel); the cloud index is the most significant part, so
    # sorted keys group each cloud's voxels together. int32 keys when they fit: sorting them
    # is about twice as fast as int64.
    dtype = torch.int32 if b * volume < 2**31 else torch.int64
    cells = cells.to(dtype)
    key = (cloud.to(dtype) * span[0] + cells[:, 0]) * span[1] + cells[:, 1]
    key = key * span[2] + cells[:, 2]
    unique, inverse, counts = torch.unique(key, return_inverse=True, return_counts=True)
    sums = torch.zeros(len(unique), c, dtype=points.dtype, device=device).index_add_(0, inverse, kept)
    centroids = sums / counts[:, None].to(points.dtype)
    voxel_cloud = (unique // volume).to(torch.int64)
    per_cloud = torch.bincount(voxel_cloud, minlength=b)
    m = int(per_cloud.max()) if len(voxel_cloud) else 0
    start = torch.cumsum(per_cloud, 0) - per_cloud
    slot = torch.arange(len(voxel_cloud), device=device) - start[voxel_cloud]
    out = torch.zeros(b, max(m, 1), c, dtype=points.dtype, device=device)
    out_valid = torch.zeros(b, max(m, 1), dtype=torch.bool, device=device)
    out[voxel_cloud, slot] = centroids
    out_valid[voxel_cloud, slot] = True
    return out, out_valid


def statistical_outlier_mask(
    points: Tensor, valid: Tensor, num_neighbors: int, std_ratio: float, chunk_size: int | None = None
) -> Tensor:
    """Drop points far from their neighbours, as open3d's ``remove_statistical_outlier``.

    For each valid point, d = the mean distance to its ``num_neighbors`` nearest valid points
    (the point itself included, as open3d counts it). A point is kept when
    ``d < mean(d) + std_ratio * std(d)``, mean and (sample) standard deviation over its cloud,
    all in float64 as open3d computes them.

    Exact k-nearest neighbours: on the CPU from a uniform grid per cloud (a compiled loop,
    :func:`~lerobot_pointflowmatch.geometry.cpu_kernels.knn_distances`: about O(N k) on clouds
    of even density such as a voxel grid's, slower where the density varies by orders of
    magnitude); on other devices by brute force in chunks of queries (O(N^2) per cloud, which a
    GPU runs fast on a few thousand points).

    Args:
        points: (B, N, C), xyz first. valid: (B, N).
        num_neighbors: k >= 1. std_ratio: > 0.
        chunk_size: brute force only: query points per chunk (bounds memory at B * chunk * N
            floats).
    Returns:
        The new (B, N) validity mask.
    """
    if num_neighbors < 1 or std_ratio <= 0:
        raise ValueError(f"need num_neighbors >= 1 and std_ratio > 0, got {num_neighbors} and {std_ratio}.")
    xyz = points[..., :3].detach()
    if xyz.device.type == "cpu":
        mean_dist = _mean_neighbour_distance_grid(xyz, valid, num_neighbors)
    else:
        mean_dist = _mean_neighbour_distance_brute_force(xyz, valid, num_neighbors, chunk_size)
    count = valid.sum(-1, keepdim=True).to(mean_dist.dtype)
    masked = torch.where(valid, mean_dist, torch.zeros_like(mean_dist))
    cloud_mean = masked.sum(-1, keepdim=True) / count.clamp(min=1)
    var = (torch.where(valid, mean_dist - cloud_mean, torch.zeros_like(mean_dist)) ** 2).sum(-1, keepdim=True)
    std = (var / (count - 1).clamp(min=1)).sqrt()
    return valid & (mean_dist < cloud_mean + std_ratio * std)


def _mean_neighbour_distance_grid(xyz: Tensor, valid: Tensor, num_neighbors: int) -> Tensor:
    """(B, N) float64: each valid point's mean distance to its k nearest valid points (itself
    included; fewer when the cloud has fewer), 0 for invalid rows."""
    from lerobot_pointflowmatch.geometry import cpu_kernels  # numba: imported when first needed

    mean_dist = torch.zeros(valid.shape, dtype=torch.float64)
    for b in range(xyz.shape[0]):
        rows = valid[b].nonzero().flatten()
        if len(rows) == 0:
            continue
        cloud = np.ascontiguousarray(xyz[b, rows].to(torch.float64).numpy())
        distances = cpu_kernels.knn_distances(cloud, min(num_neighbors, len(rows)))
        mean_dist[b, rows] = torch.from_numpy(distances.mean(axis=1))
    return mean_dist


def _mean_neighbour_distance_brute_force(
    xyz: Tensor, valid: Tensor, num_neighbors: int, chunk_size: int | None
) -> Tensor:
    """As :func:`_mean_neighbour_distance_grid`, by brute force on ``xyz``'s device."""
    b, n, _ = xyz.shape
    k = min(num_neighbors, n)
    if chunk_size is None:
        chunk_size = max(1, int(2**25 // max(1, b * n)))  # about 128 MB of float32 distances
    far = torch.finfo(xyz.dtype).max
    wide = torch.float32 if xyz.device.type == "mps" else torch.float64  # MPS has no float64
    mean_dist = torch.empty(b, n, dtype=wide, device=xyz.device)
    for lo in range(0, n, chunk_size):
        d2 = torch.cdist(xyz[:, lo : lo + chunk_size], xyz).square_()  # (B, chunk, N)
        d2.masked_fill_(~valid[:, None, :], far)
        nearest = torch.topk(d2, k, dim=-1, largest=False).values  # (B, chunk, k)
        found = nearest < far
        dist = torch.where(found, nearest.clamp(min=0).sqrt(), torch.zeros_like(nearest)).to(wide)
        mean_dist[:, lo : lo + chunk_size] = dist.sum(-1) / found.sum(-1).clamp(min=1)
    return torch.where(valid, mean_dist, torch.zeros_like(mean_dist))


def check_not_empty(valid: Tensor, step: str, offset: int = 0) -> None:
    """Raise :class:`EmptyPointCloudError` naming ``step`` if a cloud has no valid point.

    ``offset`` is added to the reported batch indices (for a chunk of a larger batch).
    """
    if bool(valid.any(dim=-1).all()):  # a boolean reduction: far cheaper than counting
        return
    check_counts(valid.sum(dim=-1), step, offset)


def check_counts(counts: Tensor, step: str, offset: int = 0) -> None:
    """:func:`check_not_empty` from each cloud's (B,) point count."""
    if bool((counts == 0).any()):
        empty = (torch.nonzero(counts == 0).flatten() + offset).tolist()
        raise EmptyPointCloudError(
            f"the point cloud is empty after {step} (batch items {empty[:10]}): check the crop box, "
            f"the depth range and the camera poses."
        )


def sample_points(
    points: Tensor,
    valid: Tensor,
    num_points: int,
    mode: str = "random",
    generator: torch.Generator | None = None,
) -> Tensor:
    """Exactly ``num_points`` points per cloud, drawn from its valid points.

    Modes: ``random`` (a uniform subset without replacement, from ``generator`` or torch's
    global RNG; for training), ``seeded`` (the same, but reproducible: pass a seeded
    ``generator``), ``fps`` (farthest-point sampling from the first valid point:
    deterministic, spreads points evenly; for evaluation).

    Fewer valid points than asked: every valid point is kept, in a random (or, for ``fps``,
    the selection) order, and the list is repeated cyclically until ``num_points`` rows are
    filled (resampling with repetition; never zero padding). An empty cloud raises.

    Args:
        points: (B, N, C). valid: (B, N).
    Returns:
        (B, num_points, C).
    """
    if mode not in SAMPLING_MODES:
        raise ValueError(f"Unknown sampling mode {mode!r}; choose one of {SAMPLING_MODES}.")
    if num_points < 1:
        raise ValueError(f"num_points must be >= 1, got {num_points}.")
    check_not_empty(valid, "cropping/downsampling (before sampling)")
    if mode != "fps" and compiled_on_cpu(points):
        from lerobot_pointflowmatch.geometry import cpu_kernels  # numba: imported when first needed

        # The same keys as below, from the same generator: the same subset.
        keys = torch.rand(valid.shape, generator=generator, device=generator.device if generator else "cpu")
        out = cpu_kernels.sample_by_keys(
            *(np.ascontiguousarray(t.numpy()) for t in (points, valid, keys.cpu())), num_points
        )
        return torch.from_numpy(out)
    if mode == "fps":
        order = _farthest_point_order(points[..., :3], valid, num_points)
        count = valid.sum(dim=-1).clamp(max=num_points)
    else:
        keys = torch.rand(
            valid.shape, generator=generator, device=generator.device if generator else points.device
        )
        keys = keys.to(points.device).masked_fill(~valid, 2.0)  # invalid sorts last
        # The k smallest random keys are a uniform subset of the valid points; topk is much
        # cheaper than a full argsort of every point.
        order = torch.topk(keys, min(num_points, keys.shape[-1]), dim=-1, largest=False, sorted=True).indices
        count = valid.sum(dim=-1).clamp(max=num_points)
    slots = torch.arange(num_points, device=points.device)[None, :] % count[:, None]
    index = torch.gather(order, 1, slots)
    return torch.gather(points, 1, index[..., None].expand(-1, -1, points.shape[-1]))


def depth_to_cloud(
    depth: Tensor,
    intrinsics: Tensor,
    cam_to_world: Tensor,
    crop_boxes: Sequence[tuple[Tensor, Tensor]],
    num_points: int,
    *,
    rgb: Tensor | None = None,
    voxel_size: float | None = None,
    sampling: str = "random",
    generator: torch.Generator | None = None,
    where: str = "the workspace",
) -> Tensor:
    """Depth images of calibrated cameras to fixed-size clouds: back-project, crop, voxel, sample.

    The pipeline every simulator of the package observes through (and the one the processor's
    steps run one by one on a robot's depth images).

    Args:
        depth: (B, V, H, W) metres, V cameras (see :func:`depth_to_points`).
        intrinsics: (V, 3, 3) or (B, V, 3, 3). cam_to_world: (V, 4, 4) or (B, V, 4, 4).
        crop_boxes: one or more ``(low, high)`` (3,) world boxes; a point inside any is kept.
        num_points: points per cloud (:func:`sample_points`).
        rgb: (B, V, H, W, 3) uint8 colours to append to each point as [0, 1] channels, or None.
        voxel_size: metres, or None for no voxel grid.
        sampling: a mode of :func:`sample_points` (``random`` draws from ``generator``: seed it
            for reproducible clouds).
        where: what the crop boxes are, for the error when nothing is left in them.
    Returns:
        (B, num_points, 3) xyz, or (B, num_points, 6) xyz + rgb.
    Raises:
        EmptyPointCloudError: no point of a cloud lies inside the crop boxes.
    """
    if not crop_boxes:
        raise ValueError("crop_boxes is empty: give at least one (low, high) box.")
    points, valid = depth_to_points(depth, intrinsics, cam_to_world)
    if rgb is not None:
        points = torch.cat([points, rgb.reshape(points.shape[0], -1, 3).to(points) / 255.0], dim=-1)
    inside = torch.zeros_like(valid)
    for low, high in crop_boxes:
        inside |= crop(points, valid, low, high)
    check_not_empty(inside, f"cropping to {where}")
    if voxel_size:
        points, inside = voxel_downsample(points, inside, voxel_size)
    return sample_points(points, inside, num_points, sampling, generator)


def _farthest_point_order(xyz: Tensor, valid: Tensor, num_points: int) -> Tensor:
    """(B, min(num_points, N)) indices chosen by farthest-point sampling.

    Starts at each cloud's first valid point and never picks an invalid point while a valid one
    is left; once a cloud's valid points are exhausted its remaining picks are arbitrary
    (:func:`sample_points` only uses the first ``count``). On the CPU each cloud runs through
    NumPy (a 512-step loop is dominated by per-operation overhead, which NumPy's is a sixth of
    torch's: 15 ms against 90 ms for 3500 points); elsewhere the clouds run batched in torch.
    Both give the same indices.
    """
    if xyz.device.type == "cpu":
        return _farthest_point_order_numpy(xyz, valid, num_points)
    return _farthest_point_order_batched(xyz, valid, num_points)


def _farthest_point_order_numpy(xyz: Tensor, valid: Tensor, num_points: int) -> Tensor:
    """:func:`_farthest_point_order` of CPU tensors, one cloud at a time over its valid points."""
    b, n, _ = xyz.shape
    k = min(num_points, n)
    chosen = np.zeros((b, k), dtype=np.int64)
    for row, (cloud, mask) in enumerate(zip(xyz.detach().numpy(), valid.numpy(), strict=True)):
        keep = np.flatnonzero(mask)  # the valid points, in their order: the first is the start
        if len(keep) == 0:
            continue
        x, y, z = (np.ascontiguousarray(c) for c in cloud[keep].T)
        distance = np.full(len(keep), np.inf, dtype=cloud.dtype)
        squared, term = np.empty_like(distance), np.empty_like(distance)
        current = 0
        picks = min(k, len(keep))
        for i in range(picks):
            chosen[row, i] = keep[current]
            # x^2 + y^2 + z^2 in that order, as the batched path sums them: the same float ops.
            np.subtract(x, x[current], out=squared)
            np.multiply(squared, squared, out=squared)
            np.subtract(y, y[current], out=term)
            squared += np.multiply(term, term, out=term)
            np.subtract(z, z[current], out=term)
            squared += np.multiply(term, term, out=term)
            np.minimum(distance, squared, out=distance)
            current = int(distance.argmax())
        chosen[row, picks:] = keep[0]
    return torch.from_numpy(chosen)


def _farthest_point_order_batched(xyz: Tensor, valid: Tensor, num_points: int) -> Tensor:
    """:func:`_farthest_point_order` of every cloud at once, on any device."""
    b, n, _ = xyz.shape
    k = min(num_points, n)
    chosen = torch.zeros(b, k, dtype=torch.long, device=xyz.device)
    # Coordinates as three contiguous (B, N) planes: summing squares over a leading dim of 3
    # is a few elementwise passes, where a sum over a trailing dim of 3 is slow on the CPU.
    coords = torch.where(valid, xyz.permute(2, 0, 1), 0.0).contiguous()  # (3, B, N), no NaN
    # Invalid points start at -1 and stay there (squared distances are >= 0), so argmax
    # never picks them while a valid point is left.
    distance = torch.full((b, n), float("inf"), device=xyz.device, dtype=xyz.dtype).masked_fill_(~valid, -1.0)
    current = torch.argmax(valid.to(torch.int8), dim=-1)  # first valid point
    rows = torch.arange(b, device=xyz.device)
    for i in range(k):
        chosen[:, i] = current
        offset = coords - coords[:, rows, current][..., None]
        torch.minimum(distance, (offset * offset).sum(0), out=distance)
        current = torch.argmax(distance, dim=-1)
    return chosen
