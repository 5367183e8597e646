import math

import pytest
import torch

from lerobot_pointflowmatch.geometry.rotations import matrix_to_rot6d, orthonormalize_rot6d, rot6d_to_matrix


def random_rotations(n: int, seed: int = 0) -> torch.Tensor:
    q = torch.randn(n, 4, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(n, 3, 3)  # fmt: skip


def test_rot6d_round_trip_and_layout():
    rotations = random_rotations(64)
    rot6d = matrix_to_rot6d(rotations)
    # Column-major: the first three entries are the first column.
    torch.testing.assert_close(rot6d[:, :3], rotations[:, :, 0])
    torch.testing.assert_close(rot6d[:, 3:], rotations[:, :, 1])
    torch.testing.assert_close(rot6d_to_matrix(rot6d), rotations)


def test_gram_schmidt_gives_rotations_for_random_vectors():
    rot6d = torch.randn(2, 7, 6, generator=torch.Generator().manual_seed(1))
    matrix = rot6d_to_matrix(rot6d)
    eye = torch.eye(3).expand_as(matrix)
    torch.testing.assert_close(matrix.transpose(-1, -2) @ matrix, eye, atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.linalg.det(matrix), torch.ones(2, 7), atol=1e-5, rtol=0)
    # The first column keeps the direction of the first input vector.
    first = rot6d[..., :3] / rot6d[..., :3].norm(dim=-1, keepdim=True)
    torch.testing.assert_close(matrix[..., :, 0], first, atol=1e-6, rtol=0)


@pytest.mark.parametrize("angle", [0.0, math.pi / 3, math.pi - 1e-6])
def test_orthonormalize_keeps_valid_rot6d(angle):
    c, s = math.cos(angle), math.sin(angle)
    rotation = torch.tensor([[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    rot6d = matrix_to_rot6d(rotation)
    torch.testing.assert_close(orthonormalize_rot6d(rot6d), rot6d)
