"""The RealSense D4xx-class depth noise model (envs/depth_noise.py): exact at ``none``; the error's
RMS follows Intel's z^2 formula; hole fractions per level; the stereo shadow on the left of near
objects; flying pixels only at depth edges; 1 mm quantization; determinism; contracts; speed."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from lerobot_pointflowmatch.envs.depth_noise import (
    LEVELS,
    MODELS,
    add_depth_noise,
    depth_noise_model,
    with_changes,
)


def intrinsics(h: int, w: int, hfov_deg: float = 90.0) -> np.ndarray:
    f = 0.5 * w / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])


def wall(h: int, w: int, z: float) -> np.ndarray:
    return np.full((h, w), z, dtype=np.float32)


def box_scene(h: int = 120, w: int = 160, near: float = 0.6, far: float = 1.0):
    """A wall at ``far`` with a box face at ``near`` in the middle; returns depth and the box's
    (top, bottom, left, right) pixel bounds (exclusive ends)."""
    depth = wall(h, w, far)
    bounds = (h // 4, 3 * h // 4, w // 4, 3 * w // 4)
    depth[bounds[0] : bounds[1], bounds[2] : bounds[3]] = near
    return depth, bounds


# Only the effect under test: no depth error, no random holes, no oblique holes.
QUIET = {"subpixel_rms_px": 0.0, "dropout": 0.0, "blob_dropout": 0.0, "oblique_dropout": 0.0}


def test_none_is_exact():
    rng = np.random.default_rng(0)
    depth, _ = box_scene()
    depth[0, 0] = 0.0
    K = intrinsics(*depth.shape)
    out = add_depth_noise(depth.astype(np.float64), K, "none", rng)
    assert out.dtype == np.float32 and np.array_equal(out, depth)
    assert np.array_equal(add_depth_noise(depth[..., None], K, "none", rng), depth[..., None])
    assert depth_noise_model("none").rms_m(1.0) == 0.0


@pytest.mark.parametrize("level", ["low", "medium", "high"])
def test_error_rms_follows_intels_z_squared_formula(level):
    """On a fronto-parallel wall (no edge, no oblique surface) the returned depths scatter with
    RMS^2 = (z^2 subpixel / (f_s B))^2 + (1 mm)^2 / 12, at two depths."""
    model = depth_noise_model(level)
    h, w = 240, 320
    K = intrinsics(h, w)
    for z in (0.5, 1.5):
        out = add_depth_noise(wall(h, w, z), K, level, np.random.default_rng(1))
        returned = out[out > 0].astype(np.float64)
        assert returned.size > 0.7 * h * w
        error = returned - z
        expected = math.sqrt(float(model.rms_m(z)) ** 2 + model.depth_unit_m**2 / 12)
        rms = math.sqrt(float(np.mean(error**2)))
        assert rms == pytest.approx(expected, rel=0.05), (level, z, rms, expected)
        assert abs(float(np.mean(error))) < 0.1 * expected  # no bias beyond the noise's
    # Intel's worked example: D435, 848 px at 90 deg (f_s = 424 px), 50 mm, subpixel 0.08.
    assert depth_noise_model("medium").rms_m(1.0) == pytest.approx(0.08 / (424 * 0.05))


def test_hole_fractions_per_level():
    """On a wall at 1 m the holes are the invalid band at the left edge (f B / z pixels wide) plus
    random and blob holes of the level's fractions."""
    h, w, z = 240, 320, 1.0
    K = intrinsics(h, w)
    band = K[0, 0] * 0.05 / z / w  # the fraction of columns the right imager does not see
    fractions = {}
    for level in ("low", "medium", "high"):
        model = MODELS[level]
        holes = np.mean(
            [
                np.mean(add_depth_noise(wall(h, w, z), K, level, np.random.default_rng(seed)) == 0)
                for seed in range(6)
            ]
        )
        random_holes = 1 - (1 - model.dropout) * (1 - model.blob_dropout)
        expected = band + (1 - band) * random_holes
        assert holes == pytest.approx(expected, rel=0.25, abs=0.002), (level, holes, expected)
        fractions[level] = holes
    assert fractions["low"] < fractions["medium"] < fractions["high"]
    out = add_depth_noise(wall(h, w, z), K, "low", np.random.default_rng(0))
    width = math.ceil(K[0, 0] * 0.05 / z - 0.5)
    assert (out[:, :width] == 0).all() and (out[:, width + 1 :] > 0).mean() > 0.99


def test_stereo_shadow_is_a_band_on_the_left_of_near_objects():
    depth, (top, bottom, left, right) = box_scene(near=0.6, far=1.0)
    K = intrinsics(*depth.shape)
    model = with_changes("medium", flying_prob=0.0, **QUIET)
    out = add_depth_noise(depth, K, model, np.random.default_rng(0))
    fb = K[0, 0] * model.baseline_m
    shadow = fb * (1 / 0.6 - 1 / 1.0)  # pixels: the box's left edge moves this much more
    rows = slice(top + 1, bottom - 1)
    hidden = np.flatnonzero((out[rows] == 0).all(axis=0))
    frame_band = math.ceil(fb / 1.0 - 0.5)
    band = hidden[hidden >= frame_band]
    assert band.size > 0 and band.max() == left - 1  # it ends at the box's left edge
    assert band.size == pytest.approx(shadow, abs=1)
    assert (out[rows, right : right + 4] > 0).all()  # none on the right side
    assert (out[top:bottom, left:right] == np.float32(0.6)).all()  # the box itself is seen
    assert (out[:, :frame_band] == 0).all()  # the invalid band at the image's left edge


def test_flying_pixels_only_at_depth_edges():
    depth, (top, bottom, left, right) = box_scene(near=0.6, far=1.0)
    K = intrinsics(*depth.shape)
    model = with_changes("high", flying_prob=1.0, shadow=False, **QUIET)
    out = add_depth_noise(depth, K, model, np.random.default_rng(0))
    changed = np.abs(out - depth) > 0.0015
    near_edge = np.zeros_like(changed)
    near_edge[top - 1 : bottom + 1, left - 1 : right + 1] = True
    near_edge[top + 1 : bottom - 1, left + 1 : right - 1] = False  # the ring one pixel each side
    assert changed.any() and not (changed & ~near_edge).any()
    flown = out[changed]
    assert ((flown > 0.6) & (flown < 1.0)).mean() > 0.9  # between the two surfaces
    # At a realistic level, errors far beyond the noise's are at edges only too.
    out = add_depth_noise(depth, K, "medium", np.random.default_rng(0))
    sigma = MODELS["medium"].rms_m(depth) + 0.001
    wild = (out > 0) & (np.abs(out - depth) > 8 * sigma)
    assert not (wild & ~near_edge).any()


def test_oblique_surfaces_lose_returns():
    """A plane seen at grazing incidence (72 degrees at the image centre) has many holes; a wall
    facing the camera none."""
    h, w = 120, 160
    K = intrinsics(h, w, hfov_deg=40.0)
    y = ((np.arange(h) - K[1, 2]) / K[1, 1])[:, None]
    plane = np.broadcast_to(1 / (1 - math.tan(math.radians(72)) * y), (h, w)).astype(np.float32)
    assert (plane > 0).all()
    model = with_changes("high", dropout=0.0, blob_dropout=0.0, shadow=False, flying_prob=0.0)
    plane_holes = np.mean(add_depth_noise(plane, K, model, np.random.default_rng(0)) == 0)
    wall_holes = np.mean(add_depth_noise(wall(h, w, 1.0), K, model, np.random.default_rng(0)) == 0)
    assert wall_holes == 0 and plane_holes > 0.2


def test_quantized_to_millimetres_and_min_range():
    depth, _ = box_scene()
    depth[:5, :] = 0.05  # nearer than the D435's minimum range
    out = add_depth_noise(depth, intrinsics(*depth.shape), "medium", np.random.default_rng(3))
    millimetres = out.astype(np.float64) * 1000
    assert np.abs(millimetres - np.rint(millimetres)).max() < 1e-3
    assert (out[:5] == 0).all()
    assert np.array_equal(np.rint(millimetres).astype(np.uint16) == 0, out == 0)


def test_deterministic_given_the_generator():
    depth, _ = box_scene()
    K = intrinsics(*depth.shape)
    first = add_depth_noise(depth, K, "high", np.random.default_rng(7))
    again = add_depth_noise(depth, K, "high", np.random.default_rng(7))
    other = add_depth_noise(depth, K, "high", np.random.default_rng(8))
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    assert np.array_equal(depth, box_scene()[0])  # the input is left alone


def test_dtype_and_shape_contracts():
    rng = np.random.default_rng(0)
    depth, _ = box_scene()
    K = intrinsics(*depth.shape)
    out = add_depth_noise(depth.astype(np.float64), K, "low", rng)
    assert out.shape == depth.shape and out.dtype == np.float32
    assert add_depth_noise(depth[..., None], K, "low", rng).shape == (*depth.shape, 1)
    bad = depth.copy()
    bad[0, :3] = [np.nan, np.inf, -1.0]
    assert (add_depth_noise(bad, K, "low", rng)[0, :3] == 0).all()  # no return
    with pytest.raises(TypeError, match="float metres"):
        add_depth_noise((depth * 1000).astype(np.uint16), K, "low", rng)
    with pytest.raises(ValueError, match=r"\(H, W\) or \(H, W, 1\)"):
        add_depth_noise(np.zeros((2, 3, 4), np.float32), K, "low", rng)
    with pytest.raises(ValueError, match="3x3 pinhole"):
        add_depth_noise(depth, np.eye(4), "low", rng)
    with pytest.raises(ValueError, match="dropout=1.5 must be a probability"):
        with_changes("low", dropout=1.5)


def test_unknown_level_is_refused_with_the_known_names():
    with pytest.raises(ValueError, match=r"'loud'.*\['none', 'low', 'medium', 'high'\]"):
        add_depth_noise(wall(4, 4, 1.0), intrinsics(4, 4), "loud", np.random.default_rng(0))
    assert tuple(MODELS) == LEVELS


def test_fast_enough_for_every_control_tick():
    """Budgets far above the few milliseconds measured, to hold on a loaded CI machine."""
    for (h, w), budget in (((128, 128), 0.02), ((480, 640), 0.1)):
        depth, _ = box_scene(h, w)
        K = intrinsics(h, w)
        rng = np.random.default_rng(0)
        add_depth_noise(depth, K, "high", rng)  # the normal table is built once
        start = time.process_time()
        for _ in range(10):
            add_depth_noise(depth, K, "high", rng)
        assert (time.process_time() - start) / 10 < budget
