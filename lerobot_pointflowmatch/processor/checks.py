"""Input checks with errors that name the problem, shared by the processor and the policy."""

from __future__ import annotations

import torch
from torch import Tensor


def check_pointcloud(
    cloud: Tensor, point_dim: int, key: str, ndim: tuple[int, ...] = (3, 4), finite: bool = True
) -> None:
    """Raise a ValueError naming the problem if ``cloud`` is not a usable point cloud.

    Args:
        cloud: (..., N, C) points.
        point_dim: expected C.
        key: the observation key, for the message.
        ndim: accepted numbers of dimensions, e.g. 3 for (B, N, C) and 4 for (B, T, N, C).
        finite: also require every value to be finite.
    """
    if not isinstance(cloud, Tensor):
        raise TypeError(f"'{key}' must be a torch.Tensor, got {type(cloud).__name__}.")
    if cloud.ndim not in ndim:
        raise ValueError(
            f"'{key}' has shape {tuple(cloud.shape)}; expected {' or '.join(_layouts(n) for n in ndim)} "
            f"with C = {point_dim}."
        )
    if cloud.shape[-1] != point_dim:
        raise ValueError(
            f"'{key}' has {cloud.shape[-1]} channels per point (shape {tuple(cloud.shape)}); the policy "
            f"expects {point_dim} ({'xyz + rgb' if point_dim == 6 else 'xyz'}). Check use_color."
        )
    if cloud.shape[-2] == 0:
        raise ValueError(f"'{key}' is an empty point cloud (shape {tuple(cloud.shape)}).")
    if not cloud.is_floating_point():
        raise TypeError(f"'{key}' must be floating point, got {cloud.dtype}.")
    if not finite:
        return
    is_finite = torch.isfinite(cloud)
    if not bool(is_finite.all()):
        bad = int((~is_finite).any(-1).sum())
        raise ValueError(
            f"'{key}' contains {bad} points with NaN or infinite coordinates. If they mark missing points "
            "(an organized cloud), set cloud.num_points so the pipeline drops them and resamples."
        )


def _layouts(ndim: int) -> str:
    return {2: "(N, C)", 3: "(B, N, C)", 4: "(B, T, N, C)"}.get(ndim, f"{ndim} dims")
