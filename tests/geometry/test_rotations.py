"""The numpy twins of the rotation maps (the MuJoCo code's) against the torch ones (the policy's)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from geometry_helpers import random_rotations

from lerobot_pointflowmatch.geometry import rotations
from lerobot_pointflowmatch.geometry.rotations import (
    matrix_to_rot6d_np,
    orthonormalize_rot6d_np,
    random_rotation_np,
    rot6d_to_matrix_np,
)


def test_rot6d_layout_is_first_two_columns():
    rot = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(matrix_to_rot6d_np(rot), [0, 3, 6, 1, 4, 7])  # r11 r21 r31 r12 r22 r32
    rots = random_rotations(16)
    ours = matrix_to_rot6d_np(rots)
    theirs = rotations.matrix_to_rot6d(torch.as_tensor(rots)).numpy()  # the policy's convention
    np.testing.assert_allclose(ours, theirs)
    np.testing.assert_allclose(rot6d_to_matrix_np(ours), rots, atol=1e-12)


def test_gram_schmidt_orthonormalizes():
    rng = np.random.default_rng(1)
    rots = random_rotations(32, seed=2)
    noisy = matrix_to_rot6d_np(rots) * rng.uniform(0.5, 2.0, (32, 1)) + rng.normal(0, 0.05, (32, 6))
    out = rot6d_to_matrix_np(noisy)
    np.testing.assert_allclose(
        out @ np.swapaxes(out, -1, -2), np.broadcast_to(np.eye(3), out.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(out), 1.0, atol=1e-12)
    first = noisy[:, :3] / np.linalg.norm(noisy[:, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(out[:, :, 0], first, atol=1e-12)  # x keeps its direction
    np.testing.assert_allclose(orthonormalize_rot6d_np(noisy), matrix_to_rot6d_np(out))
    torch_out = rotations.rot6d_to_matrix(torch.as_tensor(noisy)).numpy()
    np.testing.assert_allclose(out, torch_out, atol=1e-9)
    with pytest.raises(ValueError, match="parallel"):
        rot6d_to_matrix_np(np.array([1.0, 0, 0, 2.0, 0, 0]))


def test_random_rotation_is_a_rotation_and_seeded():
    draws = [random_rotation_np(np.random.default_rng(s)) for s in range(20)]
    for rot in draws:
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_array_equal(random_rotation_np(np.random.default_rng(3)), draws[3])
    # Not concentrated: the mean of the drawn x axes is far from unit length.
    assert np.linalg.norm(np.mean([rot[:, 0] for rot in draws], axis=0)) < 0.6
