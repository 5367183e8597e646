"""The observation space every point-cloud env of the package has (gymnasium ``spaces.Dict``)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from gymnasium import spaces


def pointcloud_observation_space(
    state: spaces.Box,
    cloud_key: str,
    num_points: int,
    box_low: np.ndarray,
    box_high: np.ndarray,
    use_color: bool,
    pixels: Mapping[str, tuple[int, int]],
) -> spaces.Dict:
    """``agent_pos`` (the robot state), the cloud at ``cloud_key`` and, when any camera is named,
    ``pixels``.

    Args:
        state: the space of ``agent_pos``.
        num_points: N, the cloud's rows.
        box_low, box_high: (3,) world-frame bounds of every point (the crop); colours, with
            ``use_color``, are in [0, 1].
        pixels: {camera: (height, width)} of the RGB frames in ``pixels`` (uint8, (H, W, 3)).
    Returns:
        The ``spaces.Dict``: the cloud is (N, 3) or (N, 6) float32.
    """
    low, high = np.asarray(box_low, dtype=np.float64), np.asarray(box_high, dtype=np.float64)
    if use_color:
        low, high = np.r_[low, 0, 0, 0], np.r_[high, 1, 1, 1]
    observation = {
        "agent_pos": state,
        cloud_key: spaces.Box(
            np.broadcast_to(low, (num_points, len(low))).astype(np.float32),
            np.broadcast_to(high, (num_points, len(high))).astype(np.float32),
            dtype=np.float32,
        ),
    }
    if pixels:
        observation["pixels"] = spaces.Dict(
            {camera: spaces.Box(0, 255, (*size, 3), np.uint8) for camera, size in pixels.items()}
        )
    return spaces.Dict(observation)
