"""The compiled CPU loops give exactly what the torch reference gives: same rows, same order,
same bits (geometry/cpu_kernels.py against geometry/pointcloud.py)."""

import numpy as np
import pytest
import torch

from lerobot_pointflowmatch.geometry import cpu_kernels
from lerobot_pointflowmatch.geometry import pointcloud as pc
from lerobot_pointflowmatch.processor.pointcloud_steps import (
    PointCloudCropStep,
    VoxelDownsampleStep,
    join_missing,
)

LOW, HIGH = (-0.3, -0.2, 0.05), (0.4, 0.25, 0.6)


def reference_crop(cloud: torch.Tensor, low=LOW, high=HIGH) -> torch.Tensor:
    points, valid = pc.compact(
        cloud, pc.crop(cloud, pc.finite_points(cloud), torch.tensor(low), torch.tensor(high))
    )
    return join_missing(points, valid, (len(cloud),))


def reference_voxel(cloud: torch.Tensor, voxel: float) -> torch.Tensor:
    points, valid = pc.voxel_downsample(cloud, pc.finite_points(cloud), voxel)
    return join_missing(points, valid, (len(cloud),))


def kernel_crop(cloud: torch.Tensor, low=LOW, high=HIGH) -> tuple[torch.Tensor, np.ndarray]:
    bounds = [torch.tensor(b).numpy().astype(cloud.numpy().dtype) for b in (low, high)]
    out, counts = cpu_kernels.crop(cloud.numpy(), *bounds)
    return torch.from_numpy(out), counts


def kernel_voxel(cloud: torch.Tensor, voxel: float) -> tuple[torch.Tensor, np.ndarray]:
    out, counts = cpu_kernels.voxel_downsample(cloud.numpy(), voxel, np.zeros(3, cloud.numpy().dtype))
    return torch.from_numpy(out), counts


def same(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Bit for bit, NaN rows where the other has NaN rows."""
    return a.shape == b.shape and a.dtype == b.dtype and torch.equal(a.nan_to_num(123.0), b.nan_to_num(123.0))


def scene(batch: int, n: int, channels: int = 3, dtype=torch.float32, seed: int = 0) -> torch.Tensor:
    """Clouds with missing rows, points outside the box, on the box's faces and on voxel borders."""
    g = torch.Generator().manual_seed(seed)
    cloud = torch.rand(batch, n, channels, generator=g, dtype=torch.float64) * 1.2 - 0.4
    cloud[:, : n // 8, :3] = torch.round(cloud[:, : n // 8, :3] * 100) / 100  # on 1 cm voxel borders
    cloud[:, n // 8 : n // 8 + 3, :3] = torch.tensor([LOW, HIGH, (LOW[0], HIGH[1], 0.3)])  # on the box
    cloud = cloud.to(dtype)
    missing = torch.rand(batch, n, generator=g) < 0.2
    cloud[missing] = float("nan")
    cloud[0, 5, 1] = float("inf")  # one bad coordinate makes the row missing
    return cloud


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("channels", [3, 6])
def test_crop_kernel_is_the_torch_crop(dtype, channels):
    cloud = scene(5, 2000, channels, dtype)
    out, counts = kernel_crop(cloud)
    assert same(out, reference_crop(cloud))
    assert counts.tolist() == pc.finite_points(reference_crop(cloud)).sum(-1).tolist()


def test_crop_kernel_moves_nothing_when_a_cloud_keeps_every_point():
    cloud = scene(3, 500)
    cloud[1] = torch.rand(500, 3) * 0.1 + 0.1  # all inside the box
    out, counts = kernel_crop(cloud)
    assert out.shape[1] == 500 and counts[1] == 500
    assert same(out, reference_crop(cloud))


def test_crop_kernel_reports_an_empty_cloud_as_a_zero_count():
    cloud = scene(3, 300)
    cloud[2] = 5.0  # every point outside
    out, counts = kernel_crop(cloud)
    assert counts[2] == 0 and bool(out[2].isnan().all())
    assert same(out, reference_crop(cloud))


@pytest.mark.parametrize("voxel", [0.01, 0.037])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("channels", [3, 6])
def test_voxel_kernel_is_the_torch_voxel_grid(voxel, dtype, channels):
    cloud = reference_crop(scene(4, 3000, channels, dtype))
    out, counts = kernel_voxel(cloud, voxel)
    expected = reference_voxel(cloud, voxel)
    assert same(out, expected)
    assert counts.tolist() == pc.finite_points(expected).sum(-1).tolist()


def test_voxel_kernel_sorts_when_the_cloud_spans_more_cells_than_its_table():
    cloud = scene(2, 4000)
    cloud[:, 0, :3] = torch.tensor([-30.0, -40.0, -20.0])  # far away: ~10**10 cells of 1 cm
    assert 1e10 > cpu_kernels.DENSE_VOXEL_CELLS
    out, _ = kernel_voxel(cloud, 0.01)
    assert same(out, reference_voxel(cloud, 0.01))


def test_voxel_kernel_keeps_an_empty_cloud_empty_and_refuses_an_unbounded_one():
    cloud = scene(3, 300)
    cloud[1] = float("nan")
    out, counts = kernel_voxel(cloud, 0.02)
    assert counts[1] == 0 and same(out, reference_voxel(cloud, 0.02))
    cloud[0, 0, :3] = 1e30
    with pytest.raises(ValueError, match="crop it to the workspace"):
        kernel_voxel(cloud, 0.02)


def test_the_steps_give_on_the_cpu_what_their_torch_code_gives(monkeypatch):
    cloud = scene(6, 4000, 6).reshape(2, 3, 4000, 6)  # leading dims are kept
    steps = [PointCloudCropStep(low=LOW, high=HIGH), VoxelDownsampleStep(voxel_size=0.02)]
    compiled = cloud
    for step in steps:
        compiled = step.observation({step.key: compiled})[step.key]
    for cls in (PointCloudCropStep, VoxelDownsampleStep):
        monkeypatch.setattr(cls, "process_cpu", lambda self, cloud: None)
    eager = cloud
    for step in steps:
        eager = step.observation({step.key: eager})[step.key]
    assert compiled.shape[:2] == (2, 3) and same(compiled, eager)


@pytest.mark.parametrize("num_points", [40, 100])  # fewer than every cloud has, more than one
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_random_sampling_on_the_cpu_takes_the_subset_the_torch_code_takes(monkeypatch, num_points, dtype):
    cloud = reference_crop(scene(4, 2500, 6, dtype))
    cloud[0, 50:] = float("nan")
    valid = pc.finite_points(cloud)
    assert valid.sum(-1).min() == 50 and valid.sum(-1).max() > 100
    compiled = pc.sample_points(cloud, valid, num_points, "seeded", torch.Generator().manual_seed(3))
    monkeypatch.setattr(pc, "compiled_on_cpu", lambda points: False)
    eager = pc.sample_points(cloud, valid, num_points, "seeded", torch.Generator().manual_seed(3))
    assert same(compiled, eager)
    torch.manual_seed(5)
    eager_global = pc.sample_points(cloud, valid, num_points)  # torch's global generator alike
    monkeypatch.undo()
    torch.manual_seed(5)
    assert same(pc.sample_points(cloud, valid, num_points), eager_global)


def test_finite_rows_on_the_cpu_are_the_torch_test():
    cloud = scene(3, 1000, 6, torch.float64)
    cloud[1, 7, 2] = float("-inf")
    row = int(torch.isfinite(cloud[2, :, 0]).nonzero()[0])
    cloud[2, row, 3] = float("nan")  # a colour channel does not make a row missing
    expected = torch.isfinite(cloud[..., 0] + cloud[..., 1] + cloud[..., 2])
    assert torch.equal(pc.finite_points(cloud), expected) and bool(expected[2, row]) and not expected[1, 7]


@pytest.mark.parametrize("edge_jump", [None, 0.03])
@pytest.mark.parametrize("per_image_cameras", [False, True])
def test_depth_to_points_on_the_cpu_is_the_torch_back_projection(monkeypatch, edge_jump, per_image_cameras):
    g = torch.Generator().manual_seed(1)
    b, v, h, w = 3, 2, 24, 32
    depth = torch.rand(b, v, h, w, generator=g) * 1.5 + 0.2
    depth[:, :, :, 20:] += 0.5  # a depth edge
    depth[0, 0, :4] = 0.0  # no return
    depth[1, 1, 5, 5] = float("nan")
    depth[2, 0, 6, 6] = 0.005  # nearer than min_depth
    depth[2, 1, 7, 7] = 3.0  # beyond max_depth
    intrinsics = torch.tensor([[30.0, 0, 16], [0, 30.0, 12], [0, 0, 1]]).expand(v, 3, 3)
    pose = torch.eye(4).repeat(v, 1, 1)
    pose[:, :3, 3] = torch.tensor([[0.1, -0.2, 1.3], [0.5, 0.4, 1.1]])
    pose[1, :3, :3] = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    if per_image_cameras:  # a moving camera: a pose per image
        pose = pose.expand(b, v, 4, 4).clone()
        pose[1, :, :3, 3] += 0.05
    args = (depth, intrinsics, pose, 2.0, 0.011, edge_jump)
    compiled = pc.depth_to_points(*args)
    monkeypatch.setattr(pc, "_compiled_depth_on_cpu", lambda depth: False)
    eager = pc.depth_to_points(*args)
    assert torch.equal(compiled[1], eager[1]) and 0 < int(eager[1].sum()) < eager[1].numel()
    assert bool(compiled[0][~compiled[1]].isnan().all())
    # The same points to float32 rounding: torch's addcmul fuses the multiply-add or not by CPU.
    torch.testing.assert_close(compiled[0][compiled[1]], eager[0][eager[1]], rtol=2e-7, atol=1e-7)


def knn_clouds() -> dict[str, np.ndarray]:
    """Clouds a grid search can get wrong: even, flat, a line beside a dense blob (density 1000x
    apart), duplicated points (ties), collinear on an axis, a handful of points, one point."""
    rng = np.random.default_rng(0)
    return {
        "cube": rng.random((3000, 3)),
        "plane": np.c_[rng.random((2000, 2)), np.full(2000, 0.3)],
        "line and blob": np.r_[
            np.c_[np.linspace(0, 1, 1000), np.zeros((1000, 2))], rng.normal(0.5, 0.005, (1000, 3))
        ],
        "duplicates": np.repeat(rng.random((200, 3)), 6, axis=0),
        "axis": np.c_[np.zeros(500), np.zeros(500), rng.random(500)],
        "few": rng.random((7, 3)) * 1e-4,
        "one": rng.random((1, 3)),
    }


@pytest.mark.parametrize("name", list(knn_clouds()))
def test_knn_distances_are_scipys_k_d_tree_bit_for_bit(name):
    from scipy.spatial import cKDTree

    xyz = knn_clouds()[name]
    for k in sorted({1, min(5, len(xyz)), min(16, len(xyz)), len(xyz) if len(xyz) < 20 else 16}):
        expected, _ = cKDTree(xyz).query(xyz, k=k)
        got = cpu_kernels.knn_distances(np.ascontiguousarray(xyz), k)
        assert got.shape == (len(xyz), k)
        np.testing.assert_array_equal(
            got, np.asarray(expected).reshape(len(xyz), k), err_msg=f"{name}, k={k}"
        )
