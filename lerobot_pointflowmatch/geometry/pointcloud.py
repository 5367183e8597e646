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

import torch
from torch import Tensor

SAMPLING_MODES = ("random", "seeded", "fps")


class EmptyPointCloudError(ValueError):
    """A processing step left a cloud with no points."""


def depth_to_points(
    depth: Tensor, intrinsics: Tensor, cam_to_world: Tensor, max_depth: float | None = None
) -> tuple[Tensor, Tensor]:
    """Back-project metric depth images to world-frame points (OpenCV camera convention).

    Camera frame: x right, y down, z forward (the viewing direction); pixel (u, v) with u the
    column and v the row, ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy``.

    Args:
        depth: (B, V, H, W) metres, V cameras. 0, negative, NaN, inf or beyond ``max_depth``
            mean no return.
        intrinsics: (B, V, 3, 3) or (V, 3, 3) pinhole matrices.
        cam_to_world: (B, V, 4, 4) or (V, 4, 4) camera-to-world transforms.
        max_depth: drop returns farther than this (metres).
    Returns:
        points (B, V*H*W, 3) in the world frame (invalid rows are 0) and valid (B, V*H*W).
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
    intrinsics = intrinsics.to(depth).expand(b, v, 3, 3)
    cam_to_world = cam_to_world.to(depth).expand(b, v, 4, 4)
    valid = torch.isfinite(depth) & (depth > 0)
    if max_depth is not None:
        valid &= depth <= max_depth
    z = torch.where(valid, depth, torch.zeros_like(depth))
    rows = torch.arange(h, device=depth.device, dtype=depth.dtype).view(1, 1, h, 1)
    cols = torch.arange(w, device=depth.device, dtype=depth.dtype).view(1, 1, 1, w)
    fx, fy = intrinsics[..., 0, 0, None, None], intrinsics[..., 1, 1, None, None]
    cx, cy = intrinsics[..., 0, 2, None, None], intrinsics[..., 1, 2, None, None]
    cam = torch.stack([(cols - cx) * z / fx, (rows - cy) * z / fy, z], dim=-1)  # (B, V, H, W, 3)
    rot, trans = cam_to_world[..., :3, :3], cam_to_world[..., :3, 3]
    world = torch.einsum("bvij,bvhwj->bvhwi", rot, cam) + trans[:, :, None, None, :]
    world = torch.where(valid[..., None], world, torch.zeros_like(world))
    return world.reshape(b, v * h * w, 3), valid.reshape(b, v * h * w)


def crop(points: Tensor, valid: Tensor, low: Tensor, high: Tensor) -> Tensor:
    """Keep the points inside the axis-aligned box ``low <= xyz <= high``.

    Args:
        points: (B, N, C). valid: (B, N). low, high: (3,).
    Returns:
        The new (B, N) validity mask.
    """
    low, high = low.to(points), high.to(points)
    xyz = points[..., :3]
    return valid & ((xyz >= low) & (xyz <= high)).all(dim=-1)


def voxel_downsample(points: Tensor, valid: Tensor, voxel_size: float) -> tuple[Tensor, Tensor]:
    """One point per occupied voxel: the centroid (of every channel) of its points.

    Voxels are cells of a grid aligned with the origin (``floor(xyz / voxel_size)``).

    Args:
        points: (B, N, C). valid: (B, N). voxel_size: metres, > 0.
    Returns:
        points (B, M, C) and valid (B, M), M the largest voxel count of the batch; each
        cloud's voxels come first, in the order of their grid keys.
    """
    if voxel_size <= 0:
        raise ValueError(f"voxel_size must be > 0, got {voxel_size}.")
    b, n, c = points.shape
    cells = torch.floor(points[..., :3] / voxel_size).to(torch.int64)
    if valid.any():
        lo = cells[valid].min(dim=0).values
        span = cells[valid].max(dim=0).values - lo + 1
    else:
        lo = torch.zeros(3, dtype=torch.int64, device=points.device)
        span = torch.ones(3, dtype=torch.int64, device=points.device)
    cells = (cells - lo).clamp(min=0)
    # One int64 key per (cloud, voxel); the cloud index is the most significant part, so
    # sorted keys group each cloud's voxels together. Invalid points get a key past the end.
    volume = span[0] * span[1] * span[2]
    key = (torch.arange(b, device=points.device)[:, None] * span[0] + cells[..., 0]) * span[1] + cells[..., 1]
    key = key * span[2] + cells[..., 2]
    key = torch.where(valid, key, torch.full_like(key, b * volume))
    unique, inverse = torch.unique(key.reshape(-1), return_inverse=True)
    sums = torch.zeros(len(unique), c, dtype=points.dtype, device=points.device)
    sums.index_add_(0, inverse, points.reshape(-1, c))
    counts = torch.zeros(len(unique), dtype=points.dtype, device=points.device)
    counts.index_add_(0, inverse, torch.ones(b * n, dtype=points.dtype, device=points.device))
    keep = unique < b * volume
    centroids, unique = (sums / counts[:, None])[keep], unique[keep]
    cloud = unique // volume
    per_cloud = torch.bincount(cloud, minlength=b)
    m = int(per_cloud.max()) if len(cloud) else 0
    start = torch.cumsum(per_cloud, 0) - per_cloud
    slot = torch.arange(len(cloud), device=points.device) - start[cloud]
    out = torch.zeros(b, max(m, 1), c, dtype=points.dtype, device=points.device)
    out_valid = torch.zeros(b, max(m, 1), dtype=torch.bool, device=points.device)
    out[cloud, slot] = centroids
    out_valid[cloud, slot] = True
    return out, out_valid


def check_not_empty(valid: Tensor, step: str) -> None:
    """Raise :class:`EmptyPointCloudError` naming ``step`` if a cloud has no valid point."""
    counts = valid.sum(dim=-1)
    if bool((counts == 0).any()):
        empty = torch.nonzero(counts == 0).flatten().tolist()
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
    if mode == "fps":
        order = _farthest_point_order(points[..., :3], valid, num_points)
        count = valid.sum(dim=-1).clamp(max=num_points)
    else:
        keys = torch.rand(valid.shape, generator=generator, device=generator.device if generator else None)
        keys = keys.to(points.device).masked_fill(~valid, 2.0)  # invalid sorts last
        # The k smallest random keys are a uniform subset of the valid points; topk is much
        # cheaper than a full argsort of every point.
        order = torch.topk(keys, min(num_points, keys.shape[-1]), dim=-1, largest=False, sorted=True).indices
        count = valid.sum(dim=-1).clamp(max=num_points)
    slots = torch.arange(num_points, device=points.device)[None, :] % count[:, None]
    index = torch.gather(order, 1, slots)
    return torch.gather(points, 1, index[..., None].expand(-1, -1, points.shape[-1]))


def _farthest_point_order(xyz: Tensor, valid: Tensor, num_points: int) -> Tensor:
    """(B, min(num_points, N)) indices chosen by farthest-point sampling, batched over B.

    Starts at each cloud's first valid point. Once a cloud's valid points are exhausted its
    remaining picks are arbitrary; :func:`sample_points` only uses the first ``count``.
    """
    b, n, _ = xyz.shape
    k = min(num_points, n)
    chosen = torch.zeros(b, k, dtype=torch.long, device=xyz.device)
    distance = torch.full((b, n), float("inf"), device=xyz.device, dtype=xyz.dtype)
    distance = distance.masked_fill(~valid, -1.0)
    current = torch.argmax(valid.to(torch.int8), dim=-1)  # first valid point
    rows = torch.arange(b, device=xyz.device)
    for i in range(k):
        chosen[:, i] = current
        step = ((xyz - xyz[rows, current][:, None, :]) ** 2).sum(dim=-1)
        distance = torch.where(valid, torch.minimum(distance, step), distance)
        current = torch.argmax(distance, dim=-1)
    return chosen
