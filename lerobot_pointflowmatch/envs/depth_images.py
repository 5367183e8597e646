"""Depth images as a RealSense gives them to LeRobot: uint16 millimetres, 0 where there is no return.

Cheap to import (NumPy only), so env and robot configs can name the keys without MuJoCo.
"""

from __future__ import annotations

import numpy as np

MM_PER_M = 1000.0
UINT16_MAX = np.iinfo(np.uint16).max


def depth_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) float metres (0: no return) -> (H, W) uint16 millimetres, rounded and clipped, as a
    RealSense's depth stream gives them."""
    return np.rint(depth_m * MM_PER_M).clip(0, UINT16_MAX).astype(np.uint16)


def depth_image_key(camera: str) -> str:
    """An env's observation key of ``camera``'s depth image, ``images.<camera>_depth``: LeRobot 0.7
    passes it on as ``observation.images.<camera>_depth``, a robot's key for that camera's depth."""
    return f"images.{camera}_depth"
