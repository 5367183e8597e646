"""The 10-D end-effector layout (agent_pos / action)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _sim import Sim

from lerobot_pointflowmatch.envs.controller import PandaController
from lerobot_pointflowmatch.envs.ee import (
    agent_pos,
    decode_action,
    make_ee_vector,
    matrix_to_rot6d,
    orthonormalize_rot6d,
    rot6d_to_matrix,
)
from lerobot_pointflowmatch.envs.panda import FINGER_MAX
from lerobot_pointflowmatch.geometry import rotations


def _random_rotations(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def test_rot6d_layout_is_first_two_columns():
    rot = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(matrix_to_rot6d(rot), [0, 3, 6, 1, 4, 7])  # r11 r21 r31 r12 r22 r32
    rots = _random_rotations(16)
    ours = matrix_to_rot6d(rots)
    theirs = rotations.matrix_to_rot6d(torch.as_tensor(rots)).numpy()  # the policy's convention
    np.testing.assert_allclose(ours, theirs)
    np.testing.assert_allclose(rot6d_to_matrix(ours), rots, atol=1e-12)


def test_gram_schmidt_orthonormalizes():
    rng = np.random.default_rng(1)
    rots = _random_rotations(32, seed=2)
    noisy = matrix_to_rot6d(rots) * rng.uniform(0.5, 2.0, (32, 1)) + rng.normal(0, 0.05, (32, 6))
    out = rot6d_to_matrix(noisy)
    np.testing.assert_allclose(
        out @ np.swapaxes(out, -1, -2), np.broadcast_to(np.eye(3), out.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(out), 1.0, atol=1e-12)
    first = noisy[:, :3] / np.linalg.norm(noisy[:, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(out[:, :, 0], first, atol=1e-12)  # x keeps its direction
    np.testing.assert_allclose(orthonormalize_rot6d(noisy), matrix_to_rot6d(out))
    torch_out = rotations.rot6d_to_matrix(torch.as_tensor(noisy)).numpy()
    np.testing.assert_allclose(out, torch_out, atol=1e-9)
    with pytest.raises(ValueError, match="parallel"):
        rot6d_to_matrix(np.array([1.0, 0, 0, 2.0, 0, 0]))


def test_agent_pos_at_home(empty_sim: Sim):
    state = agent_pos(empty_sim.data, empty_sim.handles)
    assert state.shape == (10,) and state.dtype == np.float32
    base = empty_sim.scene.robot_base
    np.testing.assert_allclose(state[:3], base + [0.30689, 0.0, 0.48688], atol=1e-4)
    np.testing.assert_allclose(state[3:9], [1, 0, 0, 0, -1, 0], atol=1e-6)
    assert state[9] == pytest.approx(1.0)


def test_decode_action():
    rot = _random_rotations(1, seed=3)[0]
    target = decode_action(make_ee_vector([0.1, 0.2, 0.3], rot, 1.7))
    np.testing.assert_allclose(target.pos, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(target.rot, rot, atol=1e-12)
    assert target.open_fraction == 1.0 and target.finger_opening == FINGER_MAX
    assert decode_action(make_ee_vector([0, 0, 0], rot, 0.25)).finger_opening == pytest.approx(0.01)
    with pytest.raises(ValueError, match="NaN"):
        decode_action(np.r_[np.nan, np.zeros(9)])
    with pytest.raises(ValueError, match="shape"):
        decode_action(np.zeros(9))


def test_commanding_the_current_state_keeps_still(empty_sim: Sim):
    m, d, h = empty_sim.model, empty_sim.data, empty_sim.handles
    controller = PandaController(m, d, h)
    start = controller.agent_pos().astype(np.float64)
    for _ in range(10):
        controller.step(start)
    assert np.abs(controller.agent_pos() - start).max() < 1e-4
