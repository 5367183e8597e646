"""The point-cloud processor steps: against independent ground truth, open3d, and bad inputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import open3d as o3d  # part of the test set-up (the package's `open3d` extra)
import pytest
import torch
from lerobot.processor import PolicyProcessorPipeline
from policy_helpers import run_cli, synthetic_train_flags

import lerobot_pointflowmatch  # noqa: F401  (registers the steps)
from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.geometry import pointcloud as pc
from lerobot_pointflowmatch.geometry.pointcloud import EmptyPointCloudError
from lerobot_pointflowmatch.processor import pointcloud_steps as pcs
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig, pointcloud_steps

KEY = "observation.pointcloud"
SIZE = 48  # depth image side
SPHERE_CENTRE, SPHERE_RADIUS, PLANE_HALF = np.array([0.05, -0.02, 0.12]), 0.1, 0.4


# --------------------------------------------------------------------------- a ray-traced scene


def look_at(eye, target) -> np.ndarray:
    """4x4 camera-to-world of an OpenCV camera (x right, y down, z forward) at ``eye``."""
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([right, down, forward], axis=1)
    pose[:3, 3] = eye
    return pose


def intrinsics(size: int = SIZE, fov_deg: float = 50.0) -> np.ndarray:
    f = size / 2 / np.tan(np.radians(fov_deg) / 2)
    return np.array([[f, 0, (size - 1) / 2], [0, f * 1.05, (size - 1) / 2], [0, 0, 1.0]])


def ray_traced_depth(k: np.ndarray, pose: np.ndarray, size: int = SIZE) -> np.ndarray:
    """(size, size) metric depth of a sphere on a bounded square plane z = 0; 0 where a ray hits nothing."""
    v, u = np.mgrid[0:size, 0:size].astype(float)
    rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)  # z = 1
    rays = rays_cam @ pose[:3, :3].T
    origin = pose[:3, 3]
    depth = np.full((size, size), np.inf)
    t_plane = -origin[2] / rays[..., 2]
    hit = origin + t_plane[..., None] * rays
    on_plane = (t_plane > 0) & (np.abs(hit[..., :2]) <= PLANE_HALF).all(-1)
    depth[on_plane] = t_plane[on_plane]
    oc = origin - SPHERE_CENTRE
    a, b, c = (rays**2).sum(-1), 2 * (rays * oc).sum(-1), (oc**2).sum() - SPHERE_RADIUS**2
    disc = b**2 - 4 * a * c
    t_sphere = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    on_sphere = (disc > 0) & (t_sphere > 0) & (t_sphere < depth)
    depth[on_sphere] = t_sphere[on_sphere]
    return np.where(np.isfinite(depth), depth, 0.0)  # depth = t because rays have z = 1


def distance_to_scene(points: np.ndarray) -> np.ndarray:
    plane = np.where((np.abs(points[:, :2]) <= PLANE_HALF + 1e-6).all(-1), np.abs(points[:, 2]), np.inf)
    sphere = np.abs(np.linalg.norm(points - SPHERE_CENTRE, axis=-1) - SPHERE_RADIUS)
    return np.minimum(plane, sphere)


CAMERA_POSES = [
    look_at(np.array([0.6, -0.5, 0.7]), [0, 0, 0.05]),
    look_at(np.array([-0.4, 0.6, 0.9]), [0, 0, 0]),
]


def depth_camera(i: int, **overrides) -> pcs.DepthCamera:
    fields = dict(
        depth_key=f"observation.depth.cam{i}",
        intrinsics=intrinsics().tolist(),
        cam_to_world=CAMERA_POSES[i].tolist(),
        color_key=f"observation.images.cam{i}",
    )
    return pcs.DepthCamera(**(fields | overrides))


def scene_observation(batch: tuple[int, ...] = (), unit: float = 1.0) -> dict[str, torch.Tensor]:
    """Depth (in metres / ``unit``) and a colour image per camera, repeated over ``batch`` dims."""
    obs = {}
    for i, pose in enumerate(CAMERA_POSES):
        depth = torch.as_tensor(ray_traced_depth(intrinsics(), pose) / unit)
        obs[f"observation.depth.cam{i}"] = depth.expand(*batch, SIZE, SIZE).clone()
        rgb = torch.randint(
            0, 256, (SIZE, SIZE, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(i)
        )
        obs[f"observation.images.cam{i}"] = rgb.expand(*batch, SIZE, SIZE, 3).clone()
    return obs


# --------------------------------------------------------------------------- depth to points


def test_depth_reprojects_onto_the_ray_traced_scene():
    step = pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)])
    obs = scene_observation()
    cloud = step.observation(dict(obs))[KEY]
    assert cloud.shape == (1, 2 * SIZE * SIZE, 3)
    points = cloud[0].numpy()
    valid = np.isfinite(points).all(-1)
    hits = sum(int((obs[f"observation.depth.cam{i}"] > 0).sum()) for i in range(2))
    assert valid.sum() == hits  # pixels without a return are missing points, the rest are kept
    assert 0.3 * len(points) < hits < len(points)  # the scene has both
    assert distance_to_scene(points[valid].astype(np.float64)).max() < 2e-5  # metres (float32 rounding)


def test_millimetre_depth_and_camera_parameters_from_the_observation():
    metres = pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)]).observation(
        scene_observation((2,))
    )
    obs = {k: v for k, v in scene_observation((2,), unit=1e-3).items()}
    for i in range(2):
        obs[f"observation.depth.cam{i}"] = (
            obs[f"observation.depth.cam{i}"].round().to(torch.int32)
        )  # uint16-like
        obs[f"observation.cam{i}.K"] = torch.as_tensor(intrinsics()).expand(2, 3, 3)
        obs[f"observation.cam{i}.pose"] = torch.as_tensor(CAMERA_POSES[i])
    cameras = [
        depth_camera(
            i,
            intrinsics=None,
            cam_to_world=None,
            intrinsics_key=f"observation.cam{i}.K",
            cam_to_world_key=f"observation.cam{i}.pose",
        )
        for i in range(2)
    ]
    mm = pcs.DepthToPointCloudStep(cameras=cameras, depth_scale=1e-3).observation(obs)[KEY]
    assert mm.shape == metres[KEY].shape == (2, 2 * SIZE * SIZE, 3)
    valid = torch.isfinite(mm).all(-1)
    assert torch.equal(valid, torch.isfinite(metres[KEY]).all(-1))
    # Rounding depth to 1 mm moves a point by at most 0.5 mm along its ray (rays are < 1.6 m per metre of z).
    assert float((mm[valid] - metres[KEY][valid]).norm(dim=-1).max()) < 0.5e-3 * 1.6


def test_max_depth_drops_far_returns():
    near = pcs.DepthToPointCloudStep(cameras=[depth_camera(0)], max_depth=0.9).observation(
        scene_observation()
    )[KEY]
    depth = scene_observation()["observation.depth.cam0"]
    assert int(torch.isfinite(near).all(-1).sum()) == int(((depth > 0) & (depth <= 0.9)).sum()) > 0


def test_min_depth_drops_near_returns_such_as_lerobot_videos_no_return_value():
    depth = scene_observation()["observation.depth.cam0"]
    obs = {"observation.depth.cam0": torch.where(depth > 0, depth, torch.full_like(depth, 0.01))}
    kept = pcs.DepthToPointCloudStep(cameras=[depth_camera(0)], min_depth=0.011).observation(obs)[KEY]
    assert int(torch.isfinite(kept).all(-1).sum()) == int((depth > 0).sum()) > 0
    clamped = pcs.DepthToPointCloudStep(cameras=[depth_camera(0)]).observation(dict(obs))[KEY]
    assert bool(torch.isfinite(clamped).all())  # without it, "no return" became points 1 cm away


def test_lerobot_depth_images_carry_a_channel_dim():
    """LeRobot 0.6+ give depth images as (..., 1, H, W): the same cloud as (..., H, W)."""
    plain = scene_observation((2, 3))
    with_channel = {k: v.unsqueeze(-3) for k, v in plain.items() if "depth" in k}
    cameras = [depth_camera(0, depth_channel=True), depth_camera(1, depth_channel=True)]
    got = pcs.DepthToPointCloudStep(cameras=cameras).observation(with_channel)[KEY]
    expected = pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)]).observation(plain)[KEY]
    assert got.shape == (2, 3, 2 * SIZE * SIZE, 3)
    torch.testing.assert_close(got, expected, equal_nan=True)
    with pytest.raises(ValueError, match=r"must be \(\.\.\., 1, H, W\) \(depth_channel\)"):
        pcs.DepthToPointCloudStep(cameras=cameras).observation(plain)


def test_the_config_reads_a_lerobot_depth_feature_as_channel_first():
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_pointflowmatch import PointFlowMatchConfig
    from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig

    config = PointFlowMatchConfig(
        cloud=PointCloudProcessingConfig(cameras=[depth_camera(0), depth_camera(1)], num_points=32)
    )
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.depth.cam0": PolicyFeature(FeatureType.VISUAL, (1, SIZE, SIZE)),  # LeRobot 0.6+
        "observation.depth.cam1": PolicyFeature(FeatureType.STATE, (SIZE, SIZE)),  # a numeric feature
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    config.validate_features()
    from lerobot_pointflowmatch.processor.config import pointcloud_steps

    # The pre-processor's depth step reads cam0 with its channel; the config itself is unchanged.
    depth_step = pointcloud_steps(config.cloud, KEY, False, config.input_features)[0]
    assert [c.depth_channel for c in depth_step.cameras] == [True, False]
    assert [c.depth_channel for c in config.cloud.cameras] == [False, False]


def test_colour_stays_with_its_pixel_channel_last_or_first():
    obs = scene_observation((3,))
    last = pcs.DepthToPointCloudStep(cameras=[depth_camera(0)], use_color=True).observation(dict(obs))[KEY]
    rgb = obs["observation.images.cam0"].reshape(3, -1, 3).float() / 255
    valid = torch.isfinite(last[..., 0])
    torch.testing.assert_close(last[..., 3:][valid], rgb[valid])
    obs["observation.images.cam0"] = (
        obs["observation.images.cam0"].permute(0, 3, 1, 2).float() / 255
    )  # LeRobot's
    first = pcs.DepthToPointCloudStep(cameras=[depth_camera(0)], use_color=True).observation(dict(obs))[KEY]
    torch.testing.assert_close(first, last, equal_nan=True)


def test_batch_and_time_dims_are_kept():
    step = pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)])
    cloud = step.observation(scene_observation((2, 3)))[KEY]
    single = step.observation(scene_observation())[KEY]
    assert cloud.shape == (2, 3, 2 * SIZE * SIZE, 3)
    torch.testing.assert_close(cloud[1, 2], single[0], equal_nan=True)


def test_cameras_of_mixed_sizes_merge_in_their_configured_order():
    """Cameras of one size back-project together; the merged cloud still lists the cameras in
    their configured order (a small camera between two of another size)."""
    small = SIZE // 2
    k_small = intrinsics(small).tolist()
    cameras = [depth_camera(0), depth_camera(1, intrinsics=k_small), depth_camera(0, depth_key="d2")]
    obs = scene_observation((2,))
    obs["observation.depth.cam1"] = obs["observation.depth.cam1"][:, ::2, ::2].contiguous()
    obs["d2"] = obs["observation.depth.cam0"].flip(-1).clone()
    merged = pcs.DepthToPointCloudStep(cameras=cameras).observation(dict(obs))[KEY]
    alone = [pcs.DepthToPointCloudStep(cameras=[c]).observation(dict(obs))[KEY] for c in cameras]
    assert merged.shape == (2, 2 * SIZE * SIZE + small * small, 3)
    torch.testing.assert_close(merged, torch.cat(alone, dim=1), equal_nan=True)


def test_depth_step_passes_a_ready_cloud_and_names_missing_cameras():
    step = pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)])
    ready = {KEY: torch.rand(1, 10, 3)}
    assert step.observation(dict(ready))[KEY] is ready[KEY]
    obs = scene_observation()
    del obs["observation.depth.cam1"]
    with pytest.raises(
        KeyError, match=r"2 cameras are configured but the observation lacks \['observation.depth.cam1'\]"
    ):
        step.observation(obs)


def test_mismatched_camera_inputs_are_named():
    obs = scene_observation((2,))
    obs["observation.depth.cam1"] = obs["observation.depth.cam1"][:1]
    with pytest.raises(ValueError, match="same batch/time layout"):
        pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)]).observation(obs)
    obs = scene_observation((2,)) | {"K": torch.as_tensor(intrinsics()).expand(3, 3, 3)}
    with pytest.raises(ValueError, match="3 matrices for 2 depth images"):
        pcs.DepthToPointCloudStep(cameras=[depth_camera(0, intrinsics=None, intrinsics_key="K")]).observation(
            obs
        )
    obs = scene_observation() | {"observation.images.cam0": torch.zeros(SIZE, SIZE + 1, 3)}
    with pytest.raises(ValueError, match="to match depth"):
        pcs.DepthToPointCloudStep(cameras=[depth_camera(0)], use_color=True).observation(obs)
    with pytest.raises(ValueError, match=r"intrinsics must be \(3, 3\)"):
        depth_camera(0, intrinsics=np.eye(4).tolist())
    with pytest.raises(ValueError, match="give cam_to_world or cam_to_world_key"):
        depth_camera(0, cam_to_world=None)
    with pytest.raises(ValueError, match=r"must be \(\.\.\., H, W\)"):
        pcs.DepthToPointCloudStep(cameras=[depth_camera(0)]).observation(
            {"observation.depth.cam0": torch.ones(5)}
        )


def test_no_valid_depth_names_the_step():
    obs = {k: torch.zeros_like(v) if "depth" in k else v for k, v in scene_observation().items()}
    with pytest.raises(EmptyPointCloudError, match="empty after depth to points"):
        pcs.DepthToPointCloudStep(cameras=[depth_camera(0), depth_camera(1)]).observation(obs)


# --------------------------------------------------------------------------- crop, voxel, outliers vs open3d


def random_clouds(sizes=(900, 1500), outliers: int = 0, seed: int = 0) -> torch.Tensor:
    """(B, max size, 3) float64 clouds padded with NaN rows: noisy blobs, plus far outliers."""
    rng = np.random.default_rng(seed)
    out = np.full((len(sizes), max(sizes), 3), np.nan)
    for b, n in enumerate(sizes):
        pts = rng.normal(0, 0.05, (n, 3)) + rng.uniform(-0.2, 0.2, (1, 3))
        pts[:outliers] += rng.normal(0, 0.5, (outliers, 3))
        out[b, :n] = pts
    return torch.from_numpy(out)


def o3d_cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[np.isfinite(points).all(-1)]))


def sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(a.T[::-1])]


def test_voxel_step_matches_open3d_one_point_per_voxel():
    voxel = 0.02
    clouds = random_clouds()
    # open3d's grid starts half a voxel below each cloud's minimum bound; shift every cloud so that
    # corner lands on a multiple of the voxel size, where our world-fixed grid has a corner.
    for b in range(len(clouds)):
        low = torch.nanquantile(clouds[b], 0.0, dim=0)  # NaN-aware minimum
        clouds[b] += voxel * 7 + voxel / 2 - low
    out = pcs.VoxelDownsampleStep(voxel_size=voxel).observation({KEY: clouds.clone()})[KEY]
    for b in range(len(clouds)):
        ours = out[b][torch.isfinite(out[b]).all(-1)].numpy()
        theirs = np.asarray(o3d_cloud(clouds[b].numpy()).voxel_down_sample(voxel).points)
        assert len(ours) == len(theirs)
        np.testing.assert_allclose(sorted_rows(ours), sorted_rows(theirs), atol=1e-12)
        cells = np.floor(ours / voxel)
        assert len(np.unique(cells, axis=0)) == len(ours)  # one point per occupied voxel
    counts = torch.isfinite(out).all(-1).sum(-1)
    assert counts[0] < counts[1] == out.shape[1]  # the smaller cloud is padded with missing points
    assert not torch.isfinite(out[0, counts[0] :]).any()


def test_outlier_step_matches_open3d():
    # Uniform points put many mean neighbour distances near the threshold, so the test tells
    # apart details of the rule (the point counted as its own neighbour, the sample std).
    rng = np.random.default_rng(1)
    sizes = (700, 1200)
    clouds = torch.full((2, max(sizes), 3), float("nan"), dtype=torch.float64)
    for b, n in enumerate(sizes):
        clouds[b, :n] = torch.from_numpy(rng.random((n, 3)))
        clouds[b, :10] += 3.0  # far outliers
    out = pcs.StatisticalOutlierRemovalStep(num_neighbors=4, std_ratio=1.0).observation(
        {KEY: clouds.clone()}
    )[KEY]
    for b, n in enumerate(sizes):
        kept = torch.isfinite(out[b, :n]).all(-1).nonzero().flatten().numpy()
        _, index = o3d_cloud(clouds[b].numpy()).remove_statistical_outlier(4, 1.0)
        np.testing.assert_array_equal(kept, np.asarray(index))
        assert 0 < n - len(kept) < n // 3  # it removed something, not everything
        torch.testing.assert_close(out[b, kept], clouds[b, kept])  # the kept points are unchanged


def test_crop_keeps_the_box_and_empty_crop_names_the_step():
    clouds = random_clouds()
    low, high = (-0.1, -0.1, -0.1), (0.2, 0.2, 0.2)
    out = pcs.PointCloudCropStep(low=low, high=high).observation({KEY: clouds.clone()})[KEY]
    inside = ((clouds >= torch.tensor(low)) & (clouds <= torch.tensor(high))).all(-1)
    # Each cloud's points inside, in their order, first; NaN rows after (the largest count sets the size).
    counts = inside.sum(-1)
    assert out.shape == (len(clouds), int(counts.max()), 3)
    for b in range(len(clouds)):
        assert torch.equal(out[b, : counts[b]], clouds[b][inside[b]])
        assert bool(out[b, counts[b] :].isnan().all())
    with pytest.raises(
        EmptyPointCloudError, match=r"empty after the workspace crop to low=\[5.0, 5.0, 5.0\]"
    ):
        pcs.PointCloudCropStep(low=(5, 5, 5), high=(6, 6, 6)).observation({KEY: clouds})
    with pytest.raises(ValueError, match="low < high"):
        pcs.PointCloudCropStep(low=(0, 0, 1), high=(1, 1, 0))


# --------------------------------------------------------------------------- the whole pipeline


def colour_of(xyz: torch.Tensor) -> torch.Tensor:
    """An affine colour of the position: a voxel centroid's colour is then the colour of the centroid."""
    return xyz @ torch.tensor([[0.5, 0.1, 0.2], [0.2, 0.6, 0.1], [0.1, 0.2, 0.7]], dtype=xyz.dtype) + 0.3


def pipeline(num_points=64, **cloud) -> PolicyProcessorPipeline:
    config = PointCloudProcessingConfig(num_points=num_points, **cloud)
    return PolicyProcessorPipeline(steps=pointcloud_steps(config, KEY, use_color=True), name="cloud")


def coloured(clouds: torch.Tensor) -> torch.Tensor:
    return torch.cat([clouds, colour_of(clouds)], -1).float()


def test_crop_voxel_sample_keep_colours_aligned_and_count_exact():
    pipe = pipeline(
        crop_low=(-0.3, -0.3, -0.3), crop_high=(0.3, 0.3, 0.1), voxel_size=0.02, outlier_neighbors=8
    )
    out = pipe({KEY: coloured(random_clouds((800, 1300, 500)))})[KEY]
    assert out.shape == (3, 64, 6) and bool(torch.isfinite(out).all())
    torch.testing.assert_close(out[..., 3:], colour_of(out[..., :3]), atol=1e-5, rtol=0)
    assert bool((out[..., 2] <= 0.1 + 1e-6).all())


def test_evaluation_sampling_is_deterministic_and_training_sampling_random():
    clouds = coloured(random_clouds((800, 1300)))
    for mode in ("fps", "seeded"):
        pipe = pipeline(voxel_size=0.02, eval_sampling=mode)
        first, second = pipe({KEY: clouds.clone()})[KEY], pipe({KEY: clouds.clone()})[KEY]
        assert torch.equal(first, second), mode
    pipe = pipeline(voxel_size=0.02)
    # A transition carrying an action is a training batch: random subsets, different each call.
    train = [pipe({KEY: clouds.clone(), "action": torch.zeros(2, 10)})[KEY] for _ in range(2)]
    assert not torch.equal(train[0], train[1])
    evaluation = pipe({KEY: clouds.clone()})[KEY]
    assert not torch.equal(train[0], evaluation)
    voxels = pcs.VoxelDownsampleStep(voxel_size=0.02).observation({KEY: clouds.clone()})[KEY]
    for sample in (*train, evaluation):  # every sample is a subset of the same voxels
        for b in range(2):
            pool = {tuple(r) for r in voxels[b][torch.isfinite(voxels[b]).all(-1)].tolist()}
            assert {tuple(r) for r in sample[b].tolist()} <= pool


def test_too_few_points_are_repeated_never_zero_padded():
    clouds = coloured(random_clouds((300,)))
    out = pipeline(num_points=50, crop_low=(-1, -1, -1), crop_high=(1, 1, 1))({KEY: clouds})[KEY]  # all kept
    few = coloured(random_clouds((5,)))
    out = pipeline(num_points=16)({KEY: few})[KEY]
    rows, counts = torch.unique(out[0], dim=0, return_counts=True)
    assert len(rows) == 5 and counts.max() - counts.min() <= 1
    assert {tuple(r) for r in rows.tolist()} == {tuple(r) for r in few[0].tolist()}


def test_missing_points_are_dropped_with_sampling_and_refused_without():
    clouds = coloured(random_clouds((200,)))
    clouds[0, :40, 0] = float("nan")  # an organized cloud's pixels without a return
    clouds[0, 40:60, 1] = float("inf")
    out = pipeline(num_points=100, eval_sampling="seeded")({KEY: clouds.clone()})[KEY]
    assert bool(torch.isfinite(out).all())
    assert {tuple(r) for r in out[0].tolist()} <= {tuple(r) for r in clouds[0, 60:].tolist()}
    no_sampling = PolicyProcessorPipeline(steps=pointcloud_steps(PointCloudProcessingConfig(), KEY, True))
    with pytest.raises(ValueError, match="60 points with NaN or infinite coordinates.*cloud.num_points"):
        no_sampling({KEY: clouds.clone()})
    bad_colour = coloured(random_clouds((200,)))
    bad_colour[0, 7, 4] = float("nan")
    with pytest.raises(ValueError, match="NaN or infinite colours"):
        pipeline()({KEY: bad_colour})


def test_wrong_shapes_are_named():
    with pytest.raises(ValueError, match=r"has 4 channels per point"):
        pipeline()({KEY: torch.rand(2, 100, 4)})
    with pytest.raises(ValueError, match="must be \\(\\.\\.\\., N, 3\\) or \\(\\.\\.\\., N, 6\\)"):
        pcs.VoxelDownsampleStep().observation({KEY: torch.rand(100)})
    with pytest.raises(KeyError, match="no point cloud at 'observation.pointcloud'"):
        pipeline()({"observation.state": torch.zeros(1, 10)})
    with pytest.raises(ValueError, match="unknown; choose one of"):
        pcs.PointCloudSampleStep(eval_sampling="nearest")


def test_config_problems_say_what_to_change():
    assert "set cloud.num_points" in " ".join(PointCloudProcessingConfig(voxel_size=0.01).problems())
    assert "give both or neither" in " ".join(
        PointCloudProcessingConfig(crop_low=(0, 0, 0), num_points=8).problems()
    )
    assert not PointCloudProcessingConfig(voxel_size=0.01, num_points=8).problems()
    assert "needs depth cameras" in " ".join(PointCloudProcessingConfig(edge_jump=0.03).problems())


def test_the_edge_filter_drops_the_depth_steps_outline_and_is_saved():
    # The ray-traced scene's depth edges (object outlines) are dropped, the rest kept as it was.
    config = PointCloudProcessingConfig(cameras=[depth_camera(0)], edge_jump=0.03, num_points=64)
    with_edges, without = (
        pointcloud_steps(c, KEY, use_color=False)[0] for c in (config, replace(config, edge_jump=None))
    )
    assert with_edges.get_config()["edge_jump"] == 0.03 and without.get_config()["edge_jump"] is None
    observation = scene_observation()
    kept = with_edges.observation(dict(observation))[KEY].isfinite().all(-1)
    everything = without.observation(dict(observation))[KEY].isfinite().all(-1)
    depth = observation["observation.depth.cam0"].double()
    edges = pc.depth_edges(depth.masked_fill(depth <= 0, float("nan")), 0.03).flatten()
    assert 0 < int(edges.sum()) < SIZE * SIZE // 4  # the scene has edges, not only edges
    assert torch.equal(kept.flatten(), everything.flatten() & ~edges)


# --------------------------------------------------------------------------- inside the policy


def depth_policy_config(**overrides):
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_pointflowmatch import PointFlowMatchConfig

    cloud = PointCloudProcessingConfig(
        cameras=[depth_camera(0), depth_camera(1)],
        crop_low=(-0.45, -0.45, -0.05),
        crop_high=(0.45, 0.45, 0.4),
        voxel_size=0.02,
        num_points=96,
        eval_sampling="fps",
    )
    config = PointFlowMatchConfig(
        device="cpu", horizon=8, down_dims=(16, 32, 64), n_groups=8, use_color=True, cloud=cloud, **overrides
    )
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.depth.cam0": PolicyFeature(FeatureType.STATE, (SIZE, SIZE)),
        "observation.depth.cam1": PolicyFeature(FeatureType.STATE, (SIZE, SIZE)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    config.validate_features()
    return config


def stats_for(config):
    """A depth dataset's statistics: none of the cloud, which is in no dataset."""
    return {
        "observation.state": {"min": np.full(10, -1.0), "max": np.full(10, 1.0)},
        "action": {"min": np.full(10, -1.0), "max": np.full(10, 1.0)},
    }


def test_a_depth_dataset_trains_the_policy_through_the_preprocessor():
    from lerobot_pointflowmatch import PointFlowMatchPolicy, make_pointflowmatch_pre_post_processors
    from lerobot_pointflowmatch.policy.features import model_input_features

    config = depth_policy_config()
    # The policy reads depth images; its model sees the cloud the pre-processor makes of them.
    assert KEY not in config.input_features and model_input_features(config)[KEY].shape == (96, 6)
    policy = PointFlowMatchPolicy(config)
    pre, _ = make_pointflowmatch_pre_post_processors(config, stats_for(config))
    batch = scene_observation((4, config.n_obs_steps)) | {
        "observation.state": torch.zeros(4, config.n_obs_steps, 10),
        "action": torch.zeros(4, config.horizon, 10),
        "action_is_pad": torch.zeros(4, config.horizon, dtype=torch.bool),
    }
    processed = pre(batch)
    assert processed[KEY].shape == (4, config.n_obs_steps, 96, 6)
    # Min-max normalized with the crop box (the dataset has no statistics of the cloud), as a
    # recorded cloud is with its own: spread over [-1, 1] on every coordinate, not left in metres.
    cloud = processed[KEY].reshape(-1, 6)
    assert float(cloud.abs().max()) <= 1.0 + 1e-5
    assert bool((cloud[:, :3].amax(0) - cloud[:, :3].amin(0) > 0.5).all())
    loss, _ = policy.forward(processed)
    loss.backward()
    assert bool(torch.isfinite(loss))


def test_the_cloud_is_normalized_with_the_crop_box_only_without_dataset_statistics(caplog):
    from lerobot_pointflowmatch.policy.processor_pointflowmatch import cloud_stats_from_crop

    config = depth_policy_config()
    entry = cloud_stats_from_crop(config, stats_for(config))[KEY]
    np.testing.assert_allclose(entry["min"], [-0.45, -0.45, -0.05, 0, 0, 0])
    np.testing.assert_allclose(entry["max"], [0.45, 0.45, 0.4, 1, 1, 1])
    recorded = {"min": np.zeros(6), "max": np.ones(6)}  # a recorded cloud's statistics win
    assert cloud_stats_from_crop(config, stats_for(config) | {KEY: recorded})[KEY] is recorded
    config.cloud.crop_low = config.cloud.crop_high = None
    assert KEY not in cloud_stats_from_crop(config, stats_for(config))
    assert "enters the model unnormalized" in caplog.text


@pytest.mark.skipif(
    compat.LINE != "0.7", reason="LeRobot 0.7 loads saved pipelines through the policy's hook"
)
def test_fine_tuning_statistics_get_the_same_adaptations_as_a_new_pipeline(tmp_path: Path):
    """lerobot-train --policy.path=... hands the new dataset's raw statistics to the saved
    normalizers; the cloud made from depth must still be normalized with the crop box."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import make_pointflowmatch_pre_post_processors

    config = depth_policy_config()
    pre, post = make_pointflowmatch_pre_post_processors(config, stats_for(config))
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    new_stats = stats_for(config)
    new_stats["action"] = {"min": np.full(10, -2.0), "max": np.full(10, 2.0)}
    features = {**config.input_features, **config.output_features}
    norm = {"features": features, "norm_map": config.normalization_mapping, "stats": new_stats}
    pre, post = make_pre_post_processors(
        config,
        pretrained_path=str(tmp_path),
        dataset_stats=new_stats,
        preprocessor_overrides={"normalizer_processor": dict(norm)},
        postprocessor_overrides={"unnormalizer_processor": dict(norm, features=config.output_features)},
    )
    obs = scene_observation((1,)) | {"observation.state": torch.zeros(1, 10)}
    cloud = pre(obs)[KEY].reshape(-1, 6)
    assert float(cloud.abs().max()) <= 1.0 + 1e-5
    assert bool((cloud[:, :3].amax(0) - cloud[:, :3].amin(0) > 0.5).all())  # not left in metres
    # The new action range reaches the unnormalizer and the gripper clip.
    action = post(torch.ones(1, 10))
    assert float(action[0, 0]) == pytest.approx(2.0) and float(action[0, -1]) == pytest.approx(2.0)


def test_saved_pipeline_gives_identical_clouds_in_a_fresh_process(tmp_path: Path):
    from lerobot_pointflowmatch import PointFlowMatchPolicy, make_pointflowmatch_pre_post_processors

    config = depth_policy_config()
    policy = PointFlowMatchPolicy(config)
    pre, post = make_pointflowmatch_pre_post_processors(config, stats_for(config))
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "policy_preprocessor.json").read_text())
    names = [s.get("registry_name") for s in saved["steps"]]
    # After LeRobot's rename step, our state and action checks, its batch and device steps.
    assert names[1:3] == ["pointflowmatch_state_input", "pointflowmatch_action_check"]
    assert names[5:] == [
        "pointflowmatch_depth_to_pointcloud",
        "pointflowmatch_pointcloud_input",
        "pointflowmatch_pointcloud_crop",
        "pointflowmatch_voxel_downsample",
        "pointflowmatch_pointcloud_sample",
        "normalizer_processor",
    ]
    obs = scene_observation((1,)) | {"observation.state": torch.zeros(1, 10)}
    torch.save(obs, tmp_path / "obs.pt")
    here = pre(dict(obs))[KEY]
    script = (
        "import sys, torch\n"
        "import lerobot_pointflowmatch\n"
        "from lerobot.processor import PolicyProcessorPipeline\n"
        "name = 'policy_preprocessor.json'\n"
        "pre = PolicyProcessorPipeline.from_pretrained(sys.argv[1], config_filename=name)\n"
        "obs = torch.load(sys.argv[1] + '/obs.pt')\n"
        "torch.save(pre(obs)['observation.pointcloud'], sys.argv[1] + '/cloud.pt')\n"
    )
    env = os.environ | {"HF_HUB_OFFLINE": "1"}
    result = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, env=env
    )
    assert result.returncode == 0, result.stderr[-3000:]
    there = torch.load(tmp_path / "cloud.pt")
    assert here.shape == (1, 96, 6)
    assert torch.equal(here, there)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_pipeline_runs_on_the_gpu_and_matches_the_cpu():
    pipe = pipeline(
        crop_low=(-0.3, -0.3, -0.3), crop_high=(0.3, 0.3, 0.3), voxel_size=0.02, eval_sampling="fps"
    )
    clouds = coloured(random_clouds((800, 1300)))
    cpu = pipe({KEY: clouds.clone()})[KEY]
    gpu = pipe({KEY: clouds.cuda()})[KEY]
    assert gpu.is_cuda
    torch.testing.assert_close(gpu.cpu(), cpu, atol=1e-5, rtol=0)


@pytest.mark.slow
def test_lerobot_train_takes_the_processing_flags_and_saves_them(tmp_path: Path):
    from lerobot_pointflowmatch.data.synthetic import write_synthetic_dataset

    root = tmp_path / "reach"
    write_synthetic_dataset(root, num_episodes=2, n_points=64, seed=0)
    out = tmp_path / "run"
    args = [
        *synthetic_train_flags(root),
        "--policy.cloud.crop_low=[-2,-2,-2]",
        "--policy.cloud.crop_high=[2,2,2]",
        "--policy.cloud.voxel_size=0.005",
        "--policy.cloud.num_points=48",
        "--policy.cloud.eval_sampling=seeded",
        "--steps=4",
        "--batch_size=4",
        "--save_freq=4",
        "--num_workers=0",
        *compat.train_cli_flags(),
        f"--output_dir={out}",
    ]
    run_cli(["lerobot-train", *args], tmp_path)
    model = out / "checkpoints" / "000004" / "pretrained_model"
    config = json.loads((model / "config.json").read_text())
    assert config["cloud"]["num_points"] == 48 and config["cloud"]["voxel_size"] == 0.005
    steps = {
        s["registry_name"]: s["config"]
        for s in json.loads((model / "policy_preprocessor.json").read_text())["steps"]
        if "registry_name" in s
    }
    assert steps["pointflowmatch_pointcloud_sample"]["eval_sampling"] == "seeded"
    assert steps["pointflowmatch_pointcloud_crop"]["low"] == [-2, -2, -2]

    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import PointFlowMatchPolicy

    policy = PointFlowMatchPolicy.from_pretrained(model).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model))
    obs = {"observation.state": torch.zeros(10), "observation.environment_state": torch.rand(64, 3) * 0.3}
    processed = pre(dict(obs))
    assert processed[KEY].shape == (1, 48, 3)
    assert bool(torch.isfinite(post(policy.select_action(processed))).all())


def test_chunked_cpu_processing_matches_one_pass(monkeypatch):
    import lerobot_pointflowmatch.processor.pointcloud_steps as steps

    clouds = coloured(random_clouds((900, 1500, 400, 1200, 700)))
    voxel = pcs.VoxelDownsampleStep(voxel_size=0.02)
    crop = pcs.PointCloudCropStep(low=(-0.2, -0.2, -0.2), high=(0.2, 0.2, 0.2))
    whole = voxel.observation(crop.observation({KEY: clouds}))[KEY]
    monkeypatch.setattr(steps, "CPU_CHUNK_POINTS", 2 * clouds.shape[1])  # two clouds per chunk
    chunked = voxel.observation(crop.observation({KEY: clouds}))[KEY]
    assert chunked.shape == whole.shape
    torch.testing.assert_close(chunked, whole, equal_nan=True)
    clouds[3] = 5.0  # outside the box: the error names batch item 3, in the second chunk
    with pytest.raises(EmptyPointCloudError, match=r"batch items \[3\]"):
        crop.observation({KEY: clouds})
