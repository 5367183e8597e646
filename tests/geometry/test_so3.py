"""SO(3) maths: Exp/Log against SciPy (next to angle 0 and pi too), geodesics, IGSO(3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate, stats
from scipy.spatial.transform import Rotation

from lerobot_pointflowmatch.geometry import so3

# Angles within 1e-6 of 0 and of pi, where Rodrigues and the trace formula lose accuracy.
NEAR_ZERO = [0.0, 1e-12, 1e-9, 1e-7, 5e-7, 1e-6]
NEAR_PI = [math.pi - d for d in (1e-6, 5e-7, 1e-7, 1e-9)]


def random_axes(n: int, seed: int) -> np.ndarray:
    axes = np.random.default_rng(seed).normal(size=(n, 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def rotvecs_with_angles(angles, per_angle: int = 16, seed: int = 0) -> np.ndarray:
    """(len(angles) * per_angle, 3) rotation vectors of the given angles, random axes."""
    axes = random_axes(len(angles) * per_angle, seed)
    return axes * np.repeat(np.asarray(angles, dtype=np.float64), per_angle)[:, None]


def as_torch(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float64)


@pytest.mark.parametrize(
    "rotvec",
    [
        Rotation.random(500, random_state=0).as_rotvec(),
        rotvecs_with_angles(NEAR_ZERO, seed=1),
        rotvecs_with_angles(NEAR_PI, seed=2),
    ],
    ids=["random", "near_0", "near_pi"],
)
def test_exp_and_log_match_scipy(rotvec):
    matrix = so3.exp(as_torch(rotvec))
    torch.testing.assert_close(matrix, as_torch(Rotation.from_rotvec(rotvec).as_matrix()), atol=1e-12, rtol=0)
    # Log of SciPy's matrices returns the same rotation vectors (all angles here are < pi).
    back = so3.log(as_torch(Rotation.from_rotvec(rotvec).as_matrix()))
    torch.testing.assert_close(back, as_torch(rotvec), atol=1e-9, rtol=0)
    torch.testing.assert_close(so3.exp(back), matrix, atol=1e-12, rtol=0)


def test_log_at_exactly_pi_gives_a_half_turn_that_round_trips():
    rotvec = rotvecs_with_angles([math.pi], seed=3)
    matrix = as_torch(Rotation.from_rotvec(rotvec).as_matrix())
    back = so3.log(matrix)
    torch.testing.assert_close(back.norm(dim=-1), torch.full((len(rotvec),), math.pi, dtype=torch.float64))
    # The axis is defined up to sign at pi: the same rotation either way.
    torch.testing.assert_close(so3.exp(back), matrix, atol=1e-12, rtol=0)


@pytest.mark.parametrize("angles", [NEAR_ZERO, NEAR_PI], ids=["near_0", "near_pi"])
def test_float32_exp_log_stay_accurate_at_the_ends(angles):
    """In float32 a rotation within ~1e-7 of a half-turn cannot tell its axis from the
    opposite one, so the check is on rotations and angles: Log then Exp lands within 1e-6
    rad of the true rotation, and the angle is right to 1e-6."""
    rotvec = rotvecs_with_angles(angles, seed=4)
    matrix = Rotation.from_rotvec(rotvec).as_matrix()
    back = so3.log(torch.as_tensor(matrix, dtype=torch.float32)).double()
    torch.testing.assert_close(back.norm(dim=-1), as_torch(np.linalg.norm(rotvec, axis=1)), atol=1e-6, rtol=0)
    error = (Rotation.from_rotvec(back.numpy()) * Rotation.from_matrix(matrix).inv()).magnitude()
    assert error.max() < 1e-6, f"Log-Exp round trip off by {error.max():.2e} rad"
    again = so3.exp(torch.as_tensor(rotvec, dtype=torch.float32)).double()
    torch.testing.assert_close(again, as_torch(matrix), atol=1e-6, rtol=0)


def test_geodesic_starts_at_r0_ends_at_r1_at_constant_speed():
    r0 = as_torch(Rotation.random(64, random_state=5).as_matrix())
    # Random targets, targets next to r0 and targets almost a half-turn away.
    offsets = np.concatenate(
        [
            Rotation.random(32, random_state=6).as_rotvec(),
            rotvecs_with_angles([1e-7], per_angle=16, seed=7),
            rotvecs_with_angles([math.pi - 1e-6], per_angle=16, seed=8),
        ]
    )
    r1 = r0 @ so3.exp(as_torch(offsets))
    ones = torch.ones(64, dtype=torch.float64)
    torch.testing.assert_close(so3.geodesic(r0, r1, 0 * ones), r0, atol=1e-12, rtol=0)
    torch.testing.assert_close(so3.geodesic(r0, r1, ones), r1, atol=1e-9, rtol=0)
    # Halfway along, the rotation is half the angle from each end, on SO(3).
    mid = so3.geodesic(r0, r1, 0.5 * ones)
    torch.testing.assert_close(mid.transpose(-1, -2) @ mid, torch.eye(3, dtype=torch.float64).expand_as(mid))
    angle = torch.as_tensor(np.linalg.norm(offsets, axis=1))
    torch.testing.assert_close(so3.relative_rotvec(r0, mid).norm(dim=-1), angle / 2, atol=1e-9, rtol=0)
    torch.testing.assert_close(so3.relative_rotvec(mid, r1).norm(dim=-1), angle / 2, atol=1e-9, rtol=0)
    # The body-frame velocity is the constant Log(R0^T R1): R_t^T R_{t+h} = Exp(h w).
    w = so3.relative_rotvec(r0, r1)
    step = so3.geodesic(r0, r1, 0.3 * ones).transpose(-1, -2) @ so3.geodesic(r0, r1, 0.4 * ones)
    torch.testing.assert_close(so3.log(step), 0.1 * w, atol=1e-9, rtol=0)


# ---------------------------------------------------------------- IGSO(3)
def analytic_cdf(eps: float, num_terms: int = 400):
    """CDF of the IGSO(3) angle in closed form, independent of the sampler's tabulated grid.

    Termwise, (1 - cos w) / pi * sin((l + 1/2) w) / sin(w / 2) = (cos(l w) - cos((l + 1) w)) / pi,
    whose integral from 0 to x is (sin(l x) / l - sin((l + 1) x) / (l + 1)) / pi (x / pi for l = 0).
    """
    ell = np.arange(num_terms)[:, None]
    coeff = (2 * ell + 1) * np.exp(-ell * (ell + 1) * eps**2 / 2)

    def cdf(x):
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))[None, :]
        first = np.where(ell == 0, x, np.sin(ell * x) / np.maximum(ell, 1))
        return (coeff * (first - np.sin((ell + 1) * x) / (ell + 1))).sum(0) / np.pi

    return cdf


@pytest.mark.parametrize("eps", [0.25, 1.0])
def test_closed_form_cdf_is_the_integral_of_the_density(eps):
    def density(w: float) -> float:
        return float(so3.igso3_angle_density(torch.tensor([w]), eps)[0])

    points = np.array([0.1, 0.5, 1.0, 2.0, np.pi])
    quad = [integrate.quad(density, 0.0, x, limit=200)[0] for x in points]
    np.testing.assert_allclose(analytic_cdf(eps)(points), quad, atol=1e-8)
    assert abs(analytic_cdf(eps)(np.pi)[0] - 1) < 1e-10


def uniform_axis_normal_angle(n: int, eps: float, seed: int) -> np.ndarray:
    """The reference code's start rotations: uniform axis, angle ~ N(0, eps^2). Returns the
    rotation angles in [0, pi]."""
    rng = np.random.default_rng(seed)
    rotvec = random_axes(n, seed + 100) * rng.normal(0.0, eps, size=(n, 1))
    return Rotation.from_rotvec(rotvec).magnitude()


def flawed_angle_cdf(w: np.ndarray, eps: float) -> np.ndarray:
    """Analytic CDF of the rotation angle of :func:`uniform_axis_normal_angle`: the angle
    a ~ N(0, eps^2) folded onto [0, pi], so omega <= w iff a mod 2 pi lies in [-w, w]."""
    k = np.arange(-4, 5)[:, None]
    return (stats.norm.cdf((2 * np.pi * k + w) / eps) - stats.norm.cdf((2 * np.pi * k - w) / eps)).sum(0)


@pytest.mark.parametrize("eps", [0.05, 0.5, 1.0, 2.0, 4.0])
def test_igso3_density_integrates_to_one(eps):
    omega = torch.linspace(0, math.pi, 20001, dtype=torch.float64)
    density = so3.igso3_angle_density(omega, eps)
    assert float(density.min()) >= 0
    assert abs(float(torch.trapezoid(density, omega)) - 1) < 1e-6


def test_igso3_small_scale_is_a_gaussian_rotation_vector():
    """For small eps the rotation vector is ~N(0, eps^2 I): the angle is eps * chi(3)."""
    eps = 0.02
    omega = np.linspace(1e-4, 0.15, 50)
    ours = so3.igso3_angle_density(torch.as_tensor(omega), eps).numpy()
    np.testing.assert_allclose(ours, stats.chi(df=3, scale=eps).pdf(omega), rtol=2e-3, atol=1e-3)


N_KS = 2000


@pytest.mark.parametrize("eps", [0.25, 0.5, 1.0])
def test_igso3_sampler_matches_the_density_and_the_uniform_axis_normal_angle_one_does_not(eps):
    cdf = analytic_cdf(eps)
    sampler = so3.IGSO3(eps)
    rotations = sampler.sample((N_KS,), torch.Generator().manual_seed(0), dtype=torch.float64)
    angles = Rotation.from_matrix(rotations.numpy()).magnitude()
    result = stats.kstest(angles, cdf)
    assert result.pvalue > 0.01, f"IGSO(3) sampler fails KS against the density: {result}"

    # The flawed sampler is provably far from IGSO(3): the largest gap between the two
    # analytic CDFs is several times the KS test's 1% critical value at this sample size...
    grid = np.linspace(0, np.pi, 400)
    gap = np.abs(flawed_angle_cdf(grid, eps) - cdf(grid)).max()
    critical = stats.kstwo.ppf(0.99, N_KS)
    assert gap > 3 * critical, f"gap {gap:.3f} vs critical value {critical:.3f}"
    # ...and its samples fail the same test.
    flawed = stats.kstest(uniform_axis_normal_angle(N_KS, eps, seed=1), cdf)
    assert flawed.pvalue < 1e-6, f"uniform-axis/normal-angle sampler passed the KS test: {flawed}"


def test_igso3_axes_are_uniform_and_rotations_valid():
    rotations = so3.IGSO3(1.0).sample((N_KS,), torch.Generator().manual_seed(2), dtype=torch.float64)
    eye = torch.eye(3, dtype=torch.float64).expand_as(rotations)
    torch.testing.assert_close(rotations.transpose(-1, -2) @ rotations, eye, atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.linalg.det(rotations), torch.ones(N_KS, dtype=torch.float64))
    rotvec = so3.log(rotations)
    axes = (rotvec / rotvec.norm(dim=-1, keepdim=True)).numpy()
    for i in range(3):  # each coordinate of a uniform unit vector is uniform on [-1, 1]
        assert stats.kstest(axes[:, i], stats.uniform(-1, 2).cdf).pvalue > 0.01


def test_igso3_is_seeded_and_rejects_bad_scales():
    a = so3.IGSO3(0.5).sample((3, 4), torch.Generator().manual_seed(7))
    b = so3.IGSO3(0.5).sample((3, 4), torch.Generator().manual_seed(7))
    assert a.shape == (3, 4, 3, 3) and a.dtype == torch.float32
    torch.testing.assert_close(a, b, atol=0, rtol=0)
    with pytest.raises(ValueError, match="scale must be > 0"):
        so3.IGSO3(0.0)
