"""Batched point-cloud geometry: back-projection, crop, voxel grid, fixed-size sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_pointflowmatch.geometry import pointcloud as pc


def coloured_cloud(batch: int = 3, n: int = 4000, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Random points whose rgb is a known function of xyz, so alignment can be checked."""
    g = torch.Generator().manual_seed(seed)
    xyz = torch.rand(batch, n, 3, generator=g, dtype=torch.float64)
    rgb = colour_of(xyz)
    valid = torch.rand(batch, n, generator=g) > 0.25
    return torch.cat([xyz, rgb], dim=-1), valid


def colour_of(xyz: torch.Tensor) -> torch.Tensor:
    return torch.stack([xyz[..., 0], xyz[..., 1] * 0.5 + xyz[..., 2] * 0.5, 1 - xyz[..., 0]], dim=-1)


def test_depth_to_points_inverts_a_pinhole_projection():
    g = torch.Generator().manual_seed(1)
    h, w, f = 6, 8, 5.0
    K = torch.tensor([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]], dtype=torch.float64)
    angle = 0.4
    T = torch.eye(4, dtype=torch.float64)
    T[:3, :3] = torch.tensor(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    T[:3, 3] = torch.tensor([0.1, -0.2, 0.5])
    depth = 0.5 + torch.rand(1, 1, h, w, generator=g, dtype=torch.float64)
    depth[0, 0, 0, 0] = 0.0
    depth[0, 0, 1, 1] = float("nan")
    points, valid = pc.depth_to_points(depth, K[None], T[None], max_depth=10.0)
    assert valid.sum() == h * w - 2 and not valid[0, 0] and not valid[0, w + 1]
    # Project back: world -> camera -> pixel, and compare with the pixel grid and depth.
    cam = (points[0] - T[:3, 3]) @ T[:3, :3]
    uv = cam @ K.T
    u, v = uv[:, 0] / uv[:, 2], uv[:, 1] / uv[:, 2]
    rows, cols = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    m = valid[0]
    torch.testing.assert_close(u[m], cols.flatten()[m].double())
    torch.testing.assert_close(v[m], rows.flatten()[m].double())
    torch.testing.assert_close(cam[m, 2], depth.flatten()[m])


def test_depth_to_points_takes_per_image_or_shared_cameras_alike():
    """Matrices per image (a moving camera) or one per camera (fixed, given once or expanded
    over the batch) give each image the points of its own camera; no return is a NaN row."""
    g = torch.Generator().manual_seed(2)
    depth = 0.5 + torch.rand(3, 2, 5, 7, generator=g)
    depth[1, 0, 2, 3] = 0.0
    K = torch.tensor([[6.0, 0, 3], [0, 6.0, 2], [0, 0, 1]]).expand(3, 2, 3, 3).clone()
    K[2, 1, 0, 0] = 9.0
    T = torch.eye(4).expand(3, 2, 4, 4).clone()
    T[1, :, :3, 3] = torch.tensor([0.3, -0.1, 0.2])
    T[2, 0, :3, :3] = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    points, valid = pc.depth_to_points(depth, K, T)
    for b in range(3):
        alone, alone_valid = pc.depth_to_points(depth[b : b + 1], K[b], T[b])
        torch.testing.assert_close(points[b : b + 1], alone, equal_nan=True)
        assert torch.equal(valid[b : b + 1], alone_valid)
    assert int((~valid).sum()) == 1 and bool(points[~valid].isnan().all())
    shared, _ = pc.depth_to_points(depth, K[0].expand(3, 2, 3, 3), T[0].expand(3, 2, 4, 4))
    once, _ = pc.depth_to_points(depth, K[0], T[0])
    torch.testing.assert_close(shared, once, equal_nan=True)
    torch.testing.assert_close(shared[0], points[0], equal_nan=True)


def test_compact_moves_the_valid_points_first_in_their_order():
    points, valid = coloured_cloud(batch=3, n=50)
    out, kept = pc.compact(points, valid)
    counts = valid.sum(-1)
    assert out.shape == (3, int(counts.max()), 6) and torch.equal(kept.sum(-1), counts)
    for b in range(3):
        assert torch.equal(out[b, : counts[b]], points[b][valid[b]]) and bool(
            out[b, counts[b] :].isnan().all()
        )
    valid[1] = True
    same, same_valid = pc.compact(points, valid)
    assert same is points and same_valid is valid


def test_depth_edges_drop_both_sides_of_a_jump_and_what_flies_between():
    # A near plane (1 m) left of a far one (2 m), a flying pixel at 1.5 m on the edge, a slope
    # of 1 mm per pixel and a hole: only the pixels beside a jump of more than 3 % go.
    depth = torch.full((1, 1, 5, 8), 2.0, dtype=torch.float64)
    depth[..., :3] = 1.0
    depth[..., 2, 3] = 1.5  # flies between the two
    depth[..., 4, :] = 2.0 + 0.001 * torch.arange(8)  # a gentle slope: no edge
    depth[..., 4, :3] = 1.0
    depth[..., 0, 6] = float("nan")  # no return: no edge around it
    edges = pc.depth_edges(depth, 0.03)[0, 0]
    expected = torch.zeros(5, 8, dtype=torch.bool)
    expected[:, 2:4] = True  # the near plane's outline, the far plane's first column, the flyer
    expected[2, 4] = True  # the far pixel right of the flying one
    assert torch.equal(edges, expected)
    points, valid = pc.depth_to_points(
        depth,
        torch.eye(3, dtype=torch.float64)[None],
        torch.eye(4, dtype=torch.float64)[None],
        edge_jump=0.03,
    )
    assert torch.equal(valid.reshape(5, 8), ~edges & depth[0, 0].isfinite())
    assert points[~valid].isnan().all() and points[valid].isfinite().all()
    with pytest.raises(ValueError, match="edge_jump must be > 0"):
        pc.depth_edges(depth, 0.0)


def test_depth_to_points_rejects_mismatched_cameras():
    with pytest.raises(ValueError, match="2 depth images but 3 intrinsics"):
        pc.depth_to_points(torch.ones(1, 2, 4, 4), torch.eye(3).expand(3, 3, 3), torch.eye(4).expand(2, 4, 4))
    with pytest.raises(ValueError, match="intrinsics has 3 batch entries for 2 depth images"):
        pc.depth_to_points(torch.ones(2, 1, 4, 4), torch.eye(3).expand(3, 1, 3, 3), torch.eye(4)[None])
    # Per-image intrinsics with fixed extrinsics, more cameras than images.
    per_image = torch.eye(3).expand(2, 3, 3, 3).clone()
    points, _ = pc.depth_to_points(torch.ones(2, 3, 4, 4), per_image, torch.eye(4).expand(3, 4, 4))
    assert points.shape == (2, 48, 3)
    with pytest.raises(ValueError, match=r"\(B, V, H, W\)"):
        pc.depth_to_points(torch.ones(4, 4), torch.eye(3)[None], torch.eye(4)[None])


def test_crop_keeps_points_inside_the_box():
    points, valid = coloured_cloud()
    low, high = torch.tensor([0.2, 0.1, 0.0]), torch.tensor([0.7, 0.9, 0.5])
    kept = pc.crop(points, valid, low, high)
    xyz = points[..., :3]
    inside = ((xyz >= low.double()) & (xyz <= high.double())).all(-1)
    assert torch.equal(kept, valid & inside)


def test_voxel_downsample_matches_a_reference_and_keeps_colour_aligned():
    points, valid = coloured_cloud()
    voxel = 0.1
    out, out_valid = pc.voxel_downsample(points, valid, voxel)
    for b in range(points.shape[0]):
        pts = points[b][valid[b]].numpy()
        keys = np.floor(pts[:, :3] / voxel).astype(np.int64)
        unique, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        expected = np.stack([pts[inverse == i].mean(axis=0) for i in range(len(unique))])
        got = out[b][out_valid[b]].numpy()
        assert len(got) == len(unique)  # one point per occupied voxel
        order = np.lexsort(got.T[::-1])
        np.testing.assert_allclose(got[order], expected[np.lexsort(expected.T[::-1])], atol=1e-12)
        # Each centroid lies in its own voxel and colours stay the centroid of their points.
        assert len(np.unique(np.floor(got[:, :3] / voxel), axis=0)) == len(got)


def test_sampling_takes_a_subset_or_repeats_every_point_cyclically():
    points, valid = coloured_cloud(batch=2, n=50)
    valid[1] = False
    valid[1, :7] = True  # 7 valid points, 20 asked
    for mode in ("random", "fps"):
        out = pc.sample_points(points, valid, 20, mode, generator=torch.Generator().manual_seed(0))
        assert out.shape == (2, 20, 6)
        torch.testing.assert_close(out[..., 3:], colour_of(out[..., :3]))  # colours aligned
        rows = {tuple(r) for r in out[1].tolist()}
        assert rows == {tuple(r) for r in points[1, :7].tolist()}  # all 7, nothing else
        counts = torch.unique(out[1], dim=0, return_counts=True)[1]
        assert counts.max() - counts.min() <= 1  # cyclic: repeated evenly
        # Enough points: 20 distinct valid ones.
        first = {tuple(r) for r in out[0].tolist()}
        assert len(first) == 20 and first <= {tuple(r) for r in points[0][valid[0]].tolist()}


def test_seeded_and_fps_sampling_are_deterministic():
    points, valid = coloured_cloud()
    a = pc.sample_points(points, valid, 64, "seeded", generator=torch.Generator().manual_seed(3))
    b = pc.sample_points(points, valid, 64, "seeded", generator=torch.Generator().manual_seed(3))
    c = pc.sample_points(points, valid, 64, "seeded", generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert torch.equal(pc.sample_points(points, valid, 64, "fps"), pc.sample_points(points, valid, 64, "fps"))


def test_fps_on_the_cpu_picks_what_the_batched_torch_path_picks():
    # The CPU path (NumPy, per cloud) and the batched one (torch, any device) must agree index
    # for index, ties included (the grid cloud is full of equal distances).
    generator = torch.Generator().manual_seed(0)
    grid = torch.stack(torch.meshgrid(*[torch.arange(6.0)] * 3, indexing="ij"), -1).reshape(1, -1, 3)
    clouds = [
        (torch.randn(3, 2000, 3, generator=generator), torch.rand(3, 2000, generator=generator) > 0.3),
        (grid, torch.ones(1, grid.shape[1], dtype=torch.bool)),
        (
            torch.randn(2, 40, 3, generator=generator),
            torch.arange(40)[None].expand(2, -1) < torch.tensor([[5], [40]]),
        ),
    ]
    for xyz, valid in clouds:
        cpu = pc._farthest_point_order_numpy(xyz, valid, 64)
        batched = pc._farthest_point_order_batched(xyz, valid, 64)
        count = valid.sum(-1).clamp(max=64)
        for row in range(len(xyz)):  # picks past a cloud's valid points are arbitrary
            assert torch.equal(cpu[row, : count[row]], batched[row, : count[row]])
            assert valid[row, cpu[row]].all()


def mask_threshold(mean_dist: torch.Tensor, valid: torch.Tensor, std_ratio: float = 2.0) -> torch.Tensor:
    """Each cloud's mean + std_ratio * std of its valid points' mean distances, (B, 1)."""
    rows = [mean_dist[b][valid[b]] for b in range(len(valid))]
    return torch.stack([r.mean() + std_ratio * (r.std() if len(r) > 1 else 0) for r in rows])[:, None]


def test_outlier_removal_on_the_cpu_finds_what_brute_force_on_a_gpu_finds():
    # The CPU's grid search and the brute force that other devices run must give the same mean
    # neighbour distances and so the same mask: invalid rows, a cloud smaller than k included.
    generator = torch.Generator().manual_seed(0)
    xyz = torch.randn(3, 1500, 3, generator=generator, dtype=torch.float64)
    xyz[:, :20] *= 8.0  # a few far points to remove
    valid = torch.rand(3, 1500, generator=generator) > 0.3
    valid[2] = torch.arange(1500) < 5  # 5 valid points for 16 neighbours
    for k in (1, 16):
        tree = pc._mean_neighbour_distance_grid(xyz, valid, k)
        brute = pc._mean_neighbour_distance_brute_force(xyz, valid, k, chunk_size=256)
        # cdist's matrix-product formula is exact to about 1e-7 (a point's distance to itself
        # among them); the grid's distances are exact.
        torch.testing.assert_close(tree, brute, rtol=0, atol=1e-6)
    # k = 1 is a point's distance to itself, 0 for all: compare the masks at k = 16.
    brute_mask = valid & (brute < mask_threshold(brute, valid))
    assert torch.equal(valid & (tree < mask_threshold(tree, valid)), brute_mask)
    mask = pc.statistical_outlier_mask(xyz.float(), valid, 16, 2.0)
    assert mask.dtype == torch.bool and (mask <= valid).all()
    assert 0 < int((valid[:2] & ~mask[:2]).sum()) < 200  # it removed something, not everything
    assert not mask[:2, :20][valid[:2, :20]].all()  # some of the far points among them


def test_fps_spreads_points_more_evenly_than_random():
    points, valid = coloured_cloud(batch=1, n=3000)

    def min_gap(cloud):
        d = torch.cdist(cloud[0, :, :3], cloud[0, :, :3])
        return d.masked_fill(torch.eye(len(d), dtype=torch.bool), 9).min()

    fps = pc.sample_points(points, valid, 64, "fps")
    rand = pc.sample_points(points, valid, 64, "random", generator=torch.Generator().manual_seed(0))
    assert min_gap(fps) > 2 * min_gap(rand)


def test_empty_cloud_names_the_step():
    points, valid = coloured_cloud()
    empty = pc.crop(points, valid, torch.tensor([5.0, 5, 5]), torch.tensor([6.0, 6, 6]))
    with pytest.raises(pc.EmptyPointCloudError, match="empty after cropping"):
        pc.sample_points(points, empty, 16)
    with pytest.raises(ValueError, match="Unknown sampling mode"):
        pc.sample_points(points, valid, 16, "nearest")
