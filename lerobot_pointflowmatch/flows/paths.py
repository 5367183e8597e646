"""Probability paths: how a sample of the source distribution is carried to a data point.

A path knows three things and nothing about networks or time grids: how to draw the source
(:meth:`source`), where a point sits at time t on its way to the data together with the
velocity it moves with (:meth:`interpolate`), and how a point moves along a velocity for a
step dt (:meth:`advance`, the manifold's exponential map, used by the solver).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_pointflowmatch.geometry import so3


class StraightPath:
    """Straight lines in Euclidean space from Gaussian noise: ``z_t = t z1 + (1 - t) z0``, with
    the constant velocity ``z1 - z0`` (conditional flow matching, Lipman et al., 2023)."""

    @staticmethod
    def source(shape: tuple[int, ...], like: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """(*shape) standard Gaussian noise on ``like``'s device and dtype."""
        return torch.randn(shape, generator=generator, device=like.device, dtype=like.dtype)

    @staticmethod
    def interpolate(z0: Tensor, z1: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
        """The point at ``t`` and its velocity.

        Args:
            z0, z1: (B, ...) source and data points; t: (B,) times in [0, 1].
        Returns:
            z_t (B, ...) and the velocity z1 - z0 (B, ...).
        """
        t = t.reshape(-1, *([1] * (z1.dim() - 1)))
        return t * z1 + (1 - t) * z0, z1 - z0

    @staticmethod
    def advance(z: Tensor, velocity: Tensor, dt: float) -> Tensor:
        """One Euler step: z + dt v."""
        return z + dt * velocity


class SO3GeodesicPath:
    """Geodesics of SO(3) from an isotropic Gaussian on SO(3): ``R_t = R0 Exp(t w)`` with
    ``w = Log(R0^T R1)``, moving with the constant body-frame angular velocity ``w``.

    Args:
        noise_scale: eps of the IGSO(3) source centred at the identity
            (:class:`~lerobot_pointflowmatch.geometry.so3.IGSO3`).
    """

    def __init__(self, noise_scale: float):
        self.igso3 = so3.IGSO3(noise_scale)

    def source(
        self, shape: tuple[int, ...], like: Tensor, generator: torch.Generator | None = None
    ) -> Tensor:
        """(*shape, 3, 3) rotations drawn from IGSO(3)."""
        return self.igso3.sample(shape, generator, device=like.device, dtype=like.dtype)

    @staticmethod
    def interpolate(r0: Tensor, r1: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
        """The rotation at ``t`` and its body angular velocity.

        Args:
            r0, r1: (B, ..., 3, 3) source and data rotations; t: (B,) times in [0, 1].
        Returns:
            R_t (B, ..., 3, 3) and w (B, ..., 3).
        """
        w = so3.relative_rotvec(r0, r1)
        t = t.reshape(-1, *([1] * (w.dim() - 1)))
        return r0 @ so3.exp(t * w), w

    @staticmethod
    def advance(r: Tensor, omega: Tensor, dt: float) -> Tensor:
        """One step along the body angular velocity: R Exp(dt omega)."""
        return r @ so3.exp(dt * omega)
