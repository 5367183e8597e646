"""Rotation representations of the action layouts' rot6d blocks (:mod:`.layout`).

All functions are batched over any leading dimensions. The 6-D representation
("rot6d") is the first two columns of the rotation matrix, column-major:
``[R00, R10, R20, R01, R11, R21]`` (Zhou et al., 2019), as in the paper.
"""

from __future__ import annotations

import roma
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
