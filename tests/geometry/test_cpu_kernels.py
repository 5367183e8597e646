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
