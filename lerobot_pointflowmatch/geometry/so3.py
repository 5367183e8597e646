"""SO(3) maths for flow matching on rotations: Exp/Log, geodesics and the isotropic Gaussian.

All functions are batched over leading dimensions. Rotation vectors ("rotvec", elements of
so(3) in the basis of the hat map) have norm in [0, pi] when they come out of :func:`log`.
Exp and Log are roma's (Rodrigues one way, via unit quaternions the other), which stay
accurate next to angle 0 and angle pi (``tests/geometry/test_so3.py`` checks both against SciPy).
"""

from __future__ import annotations

import math

import roma
import torch
from torch import Tensor


def exp(rotvec: Tensor) -> Tensor:
    """Exponential map so(3) -> SO(3).

    Args:
        rotvec: (..., 3) rotation vectors (axis times angle).
    Returns:
        (..., 3, 3) rotation matrices.
    """
    return roma.rotvec_to_rotmat(rotvec)


def log(matrix: Tensor) -> Tensor:
    """Logarithm map SO(3) -> so(3), the shortest arc.

    Args:
        matrix: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3) rotation vectors of norm in [0, pi].
    """
    return roma.rotmat_to_rotvec(matrix)


def relative_rotvec(r0: Tensor, r1: Tensor) -> Tensor:
    """Body-frame tangent ``Log(R0^T R1)``: the constant body angular velocity of the
    unit-time geodesic from ``r0`` to ``r1``.

    Args:
        r0, r1: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3) rotation vectors.
    """
    return log(r0.transpose(-1, -2) @ r1)


def geodesic(r0: Tensor, r1: Tensor, t: Tensor) -> Tensor:
    """Point at time ``t`` on the shortest geodesic ``R_t = R0 Exp(t Log(R0^T R1))``.

    Args:
        r0, r1: (..., 3, 3) rotation matrices.
        t: times broadcastable to the leading dimensions (...), in [0, 1].
    Returns:
        (..., 3, 3) rotation matrices, ``r0`` at t = 0 and ``r1`` at t = 1.
    """
    return r0 @ exp(t[..., None] * relative_rotvec(r0, r1))


# ----------------------------------------------------------------- IGSO(3)
def igso3_angle_density(omega: Tensor, eps: float, num_terms: int | None = None) -> Tensor:
    """Density of the rotation angle of IGSO(3) with scale ``eps`` on [0, pi].

    ``f(w) = (1 - cos w) / pi * sum_l (2l + 1) exp(-l (l + 1) eps^2 / 2) sin((l + 1/2) w) / sin(w / 2)``:
    the Haar measure of the angle times the heat kernel on SO(3). For small ``eps`` the
    rotation vector is approximately N(0, eps^2 I_3), so the angle is about eps times a
    chi variable with 3 degrees of freedom.

    Args:
        omega: (...,) angles in [0, pi].
        eps: scale > 0.
        num_terms: terms of the series; by default enough for exp(-l (l + 1) eps^2 / 2) to
            fall below ~1e-22.
    Returns:
        (...,) density values (float64), integrating to 1 over [0, pi].
    """
    if eps <= 0:
        raise ValueError(f"IGSO(3) scale must be > 0, got {eps}")
    if num_terms is None:
        num_terms = max(32, math.ceil(10.0 / eps) + 1)
    omega = torch.as_tensor(omega, dtype=torch.float64)
    ell = torch.arange(num_terms, dtype=torch.float64)
    coeff = (2 * ell + 1) * torch.exp(-ell * (ell + 1) * eps**2 / 2)  # (L,)
    half = omega[..., None] / 2
    sin_half = torch.sin(half)
    # sin((2l + 1) w / 2) / sin(w / 2) -> 2l + 1 as w -> 0 (the character of SO(3)).
    small = sin_half.abs() < 1e-8
    ratio = torch.where(
        small, 2 * ell + 1, torch.sin((2 * ell + 1) * half) / torch.where(small, 1.0, sin_half)
    )
    series = (coeff * ratio).sum(-1)
    return ((1 - torch.cos(omega)) / math.pi * series).clamp(min=0)


class IGSO3:
    """Sampler of the isotropic Gaussian on SO(3) centred at the identity.

    Axis uniform on the sphere; angle drawn by inverse CDF of :func:`igso3_angle_density`,
    tabulated on a fine grid once per instance. (Drawing a normal angle with a uniform
    axis, as the paper's reference code does, gives a different distribution: it puts far
    too much mass near angle 0.)

    Args:
        eps: scale > 0. Larger is closer to uniform on SO(3); ~2 is nearly uniform.
        grid_size: points of the tabulated CDF on [0, pi].
    """

    def __init__(self, eps: float, grid_size: int = 8192) -> None:
        if eps <= 0:
            raise ValueError(f"IGSO(3) scale must be > 0, got {eps}")
        self.eps = eps
        self.omega = torch.linspace(0, math.pi, grid_size, dtype=torch.float64)
        density = igso3_angle_density(self.omega, eps)
        # Trapezoidal cumulative integral, renormalized against truncation and grid error.
        cdf = torch.cat(
            [torch.zeros(1, dtype=torch.float64), torch.cumsum((density[1:] + density[:-1]) / 2, 0)]
        )
        self.cdf = cdf / cdf[-1]

    def sample_angle(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        """(n,) float64 angles in [0, pi] by linear interpolation of the inverse CDF, on the
        generator's device (the CPU without one)."""
        device = generator.device if generator is not None else torch.device("cpu")
        cdf, omega = self.cdf.to(device), self.omega.to(device)
        u = torch.rand(n, generator=generator, dtype=torch.float64, device=device)
        idx = torch.searchsorted(cdf, u).clamp(1, len(cdf) - 1)
        c0, c1 = cdf[idx - 1], cdf[idx]
        w0, w1 = omega[idx - 1], omega[idx]
        frac = ((u - c0) / (c1 - c0).clamp(min=1e-300)).clamp(0, 1)
        return w0 + frac * (w1 - w0)

    def sample(
        self,
        shape: tuple[int, ...],
        generator: torch.Generator | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> Tensor:
        """Rotation matrices of shape (*shape, 3, 3).

        Drawn on the generator's device (the CPU without one) and moved to ``device``.
        """
        n = math.prod(shape)
        draw_device = generator.device if generator is not None else torch.device("cpu")
        axis = torch.randn(n, 3, generator=generator, dtype=torch.float64, device=draw_device)
        axis = axis / axis.norm(dim=-1, keepdim=True).clamp(min=1e-12)
        rotvec = axis * self.sample_angle(n, generator)[:, None]
        return exp(rotvec).reshape(*shape, 3, 3).to(device=device, dtype=dtype)
