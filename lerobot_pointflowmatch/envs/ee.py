"""The 10-D end effector of observations (``agent_pos``) and actions, in the simulator.

Layout (world frame, metres), :data:`~lerobot_pointflowmatch.geometry.layout.EE_LAYOUT`:

- ``[0:3]``  TCP position xyz;
- ``[3:9]``  rot6d: the first two COLUMNS of the TCP rotation matrix, column-major,
  ``(r11, r21, r31, r12, r22, r32)``, i.e. the TCP x axis then its y axis in world
  coordinates (the z axis, the approach direction, is their cross product);
- ``[9]``    gripper open fraction in [0, 1]: 1 fully open (0.04 m per finger), 0 closed.

The layout's indices come from :mod:`lerobot_pointflowmatch.geometry.layout`, its one home.
The rotation maps here are numpy twins of :mod:`lerobot_pointflowmatch.geometry.rotations`
(float64, for MuJoCo); the recorded demos depend on them bit for bit, which roma's float64
Gram-Schmidt does not reproduce (it differs by up to 8e-15). They are batched over leading
dimensions where noted.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_pointflowmatch.envs.panda import FINGER_MAX, PandaHandles
from lerobot_pointflowmatch.geometry.layout import EE_DIM, EE_GRIPPER, EE_ROT6D, EE_XYZ


def matrix_to_rot6d(rot: np.ndarray) -> np.ndarray:
    """First two columns of rotation matrices, column-major.

    Args:
        rot: (..., 3, 3).
    Returns:
        (..., 6) ``(r11, r21, r31, r12, r22, r32)``.
    """
    rot = np.asarray(rot)
    return np.swapaxes(rot[..., :, :2], -1, -2).reshape(*rot.shape[:-2], 6)


def rot6d_to_matrix(rot6d: np.ndarray, eps: float = 1e-9) -> np.ndarray:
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


def orthonormalize_rot6d(rot6d: np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 6) projected onto a valid rotation (Gram-Schmidt)."""
    return matrix_to_rot6d(rot6d_to_matrix(rot6d))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) rotation drawn uniformly from SO(3) (Haar measure: QR of a Gaussian matrix with the
    signs of R's diagonal moved into Q, then a reflection flipped to a rotation)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def make_ee_vector(pos: np.ndarray, rot: np.ndarray, open_fraction: np.ndarray | float) -> np.ndarray:
    """Assemble 10-D vectors.

    Args:
        pos: (..., 3) TCP positions; rot: (..., 3, 3) TCP rotations;
        open_fraction: (...) or scalar gripper open fraction.
    Returns:
        (..., 10) float64.
    """
    pos = np.asarray(pos, dtype=np.float64)
    grip = np.broadcast_to(np.asarray(open_fraction, dtype=np.float64), pos.shape[:-1])[..., None]
    return np.concatenate([pos, matrix_to_rot6d(rot), grip], axis=-1)


def gripper_open_fraction(data: mujoco.MjData, handles: PandaHandles) -> float:
    """Measured mean finger opening / 0.04 m, clipped to [0, 1]."""
    return float(np.clip(handles.finger_opening(data) / FINGER_MAX, 0.0, 1.0))


def agent_pos(data: mujoco.MjData, handles: PandaHandles, dtype=np.float32) -> np.ndarray:
    """The robot's 10-D end-effector state from a simulation state.

    Uses ``data.site_xpos/xmat`` as left by the last ``mj_forward`` (after a bare
    ``mj_step`` they describe the state at the *start* of that step, one step old;
    :meth:`PandaController.step` ends with ``mj_forward``).

    Returns:
        (10,) TCP xyz, rot6d, gripper open fraction.
    """
    pos, rot = handles.tcp_pose(data)
    return make_ee_vector(pos, rot, gripper_open_fraction(data, handles)).astype(dtype)


@dataclass(frozen=True)
class EETarget:
    """A decoded 10-D action.

    Attributes:
        pos: (3,) TCP target position (world).
        rot: (3, 3) TCP target rotation (orthonormalized).
        open_fraction: gripper command in [0, 1] (clipped).
        finger_opening: per-finger target opening in metres (``open_fraction * 0.04``),
            the value for the gripper actuator's ``ctrl``.
    """

    pos: np.ndarray
    rot: np.ndarray
    open_fraction: float
    finger_opening: float


def decode_action(action: np.ndarray) -> EETarget:
    """Turn a 10-D action (xyz, rot6d, gripper) into a TCP target pose and finger command.

    Args:
        action: (10,) array-like.
    Raises:
        ValueError: wrong shape or non-finite values.
    """
    action = np.asarray(action, dtype=np.float64)
    if action.shape != (EE_DIM,):
        raise ValueError(f"action must have shape ({EE_DIM},), got {action.shape}")
    if not np.isfinite(action).all():
        raise ValueError(f"action contains NaN or inf: {action}")
    frac = float(np.clip(action[EE_GRIPPER][0], 0.0, 1.0))
    return EETarget(
        pos=action[EE_XYZ].copy(),
        rot=rot6d_to_matrix(action[EE_ROT6D]),
        open_fraction=frac,
        finger_opening=frac * FINGER_MAX,
    )
