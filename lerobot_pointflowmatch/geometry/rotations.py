"""Rotation representations of the action layouts' rot6d blocks (:mod:`.layout`): every
rotation map of the package.

The rot6d maps are batched over any leading dimensions. The 6-D representation
("rot6d") is the first two columns of the rotation matrix, column-major:
``[R00, R10, R20, R01, R11, R21]`` (Zhou et al., 2019), as in the paper.

The torch maps (the policy, the processor, the objectives) use roma. The ``*_np`` twins
(float64 numpy, for the MuJoCo code: the simulator's state, its controller, the experts) are
written out rather than wrapped around roma: the recorded demos depend on them bit for bit, and
roma's float64 Gram-Schmidt differs from them by up to 8e-15, which the simulator's contacts
turn into other trajectories (``tests/geometry/test_rotations.py`` holds the two together).
The angle between two rotations and the bounded turn toward a target (the experts' waypoint
steps, the controller's turn-rate limit) are numpy on single (3, 3) matrices, for the same code.
"""

from __future__ import annotations

import math

import numpy as np
import roma
import torch
from torch import Tensor


def rot6d_to_matrix(rot6d: Tensor) -> Tensor:
    """Map (possibly non-orthonormal) rot6d vectors to rotation matrices by Gram-Schmidt.

    Args:
        rot6d: (..., 6) first two matrix columns, concatenated.
    Returns:
        (..., 3, 3) rotation matrices (det = +1).
    """
    columns = rot6d.unflatten(-1, (2, 3)).transpose(-1, -2)  # (..., 3, 2)
    return roma.special_gramschmidt(columns)


def matrix_to_rot6d(matrix: Tensor) -> Tensor:
    """Inverse of :func:`rot6d_to_matrix` for rotation matrices.

    Args:
        matrix: (..., 3, 3) rotation matrices.
    Returns:
        (..., 6) first two columns, column-major.
    """
    return matrix[..., :, :2].transpose(-1, -2).flatten(-2)


def orthonormalize_rot6d(rot6d: Tensor) -> Tensor:
    """Project rot6d vectors onto valid rotations (Gram-Schmidt), keeping the 6-D layout.

    Args:
        rot6d: (..., 6).
    Returns:
        (..., 6) whose two 3-vectors are unit length and orthogonal.
    """
    return matrix_to_rot6d(rot6d_to_matrix(rot6d))


# Below these, Gram-Schmidt has no direction to keep: a 3-vector shorter than ROT6D_MIN_NORM
# (a real rot6d's are about 1 long; far shorter ones also underflow float32's squares), or
# the second at an angle below ROT6D_MIN_SINE rad to the first (float32 rounding would then
# pick the rotation about the first axis).
ROT6D_MIN_NORM = 1e-6
ROT6D_MIN_SINE = 1e-4


def degenerate_rot6d(rot6d: Tensor) -> Tensor:
    """Where Gram-Schmidt cannot make a rotation of a rot6d vector.

    Degenerate: either 3-vector (nearly) zero, or the two (nearly) parallel (see
    :data:`ROT6D_MIN_NORM` and :data:`ROT6D_MIN_SINE`). Orthonormalizing such a vector gives
    NaN, zeros or a rotation set by rounding noise, never the one meant.

    Args:
        rot6d: (..., 6).
    Returns:
        (...,) bool, True where degenerate.
    """
    a1, a2 = rot6d[..., :3], rot6d[..., 3:]
    n1, n2 = a1.norm(dim=-1), a2.norm(dim=-1)
    # |a1 x a2| = |a1| |a2| sin(angle): scale-free, so tiny but well-formed vectors pass.
    sine_part = torch.linalg.cross(a1, a2).norm(dim=-1)
    return ~((n1 > ROT6D_MIN_NORM) & (n2 > ROT6D_MIN_NORM) & (sine_part > ROT6D_MIN_SINE * n1 * n2))


# ---------------------------------------------------------------------- numpy twins (MuJoCo code)
def matrix_to_rot6d_np(rot: np.ndarray) -> np.ndarray:
    """First two columns of rotation matrices, column-major.

    Args:
        rot: (..., 3, 3).
    Returns:
        (..., 6) ``(r11, r21, r31, r12, r22, r32)``.
    """
    rot = np.asarray(rot)
    return np.swapaxes(rot[..., :, :2], -1, -2).reshape(*rot.shape[:-2], 6)


def rot6d_to_matrix_np(rot6d: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Rotation matrices from (possibly non-orthonormal) rot6d vectors by Gram-Schmidt.

    The first 3-vector is normalized (x axis), the second loses its component along the
    first and is normalized (y axis), and z = x cross y (so det = +1).

    Args:
        rot6d: (..., 6).
    Returns:
        (..., 3, 3) with columns x, y, z.
    Raises:
        ValueError: non-finite input, or a vector too short / the two vectors parallel.
    """
    rot6d = np.asarray(rot6d, dtype=np.float64)
    if not np.isfinite(rot6d).all():
        raise ValueError("rot6d contains NaN or inf")
    a1, a2 = rot6d[..., 0:3], rot6d[..., 3:6]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    if (n1 < eps).any():
        raise ValueError("rot6d: first column has (near) zero length")
    b1 = a1 / n1
    a2 = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    n2 = np.linalg.norm(a2, axis=-1, keepdims=True)
    if (n2 < eps).any():
        raise ValueError("rot6d: second column is (nearly) parallel to the first or zero")
    b2 = a2 / n2
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def orthonormalize_rot6d_np(rot6d: np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 6) projected onto a valid rotation (Gram-Schmidt)."""
    return matrix_to_rot6d_np(rot6d_to_matrix_np(rot6d))


def random_rotation_np(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) rotation drawn uniformly from SO(3) (Haar measure: QR of a Gaussian matrix with the
    signs of R's diagonal moved into Q, then a reflection flipped to a rotation)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def rotation_angle_np(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad, in [0, pi]) of the rotation between two (3, 3) rotation matrices."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, float(cos))))


def rotation_toward_np(current: np.ndarray, target: np.ndarray, max_angle: float) -> np.ndarray:
    """(3, 3) ``current`` turned toward ``target`` (both (3, 3)) along the shortest geodesic by
    at most ``max_angle`` rad: ``current Exp(s Log(current^T target))``, s <= 1.

    Through roma's Log and Exp (stable next to angle pi) even when no limit applies: the
    scripted experts' recorded targets depend on this rounding bit for bit.
    """
    rotvec = roma.rotmat_to_rotvec(torch.from_numpy(current.T @ target))
    angle = float(rotvec.norm())
    if angle > max_angle:
        rotvec = rotvec * (max_angle / angle)
    return current @ roma.rotvec_to_rotmat(rotvec).numpy()
