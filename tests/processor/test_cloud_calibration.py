"""``--policy.cloud.calibration=<file>``: the calibration file's cameras become the cloud's depth
cameras (LeRobot's key for each robot camera, the file's intrinsics, pose and depth unit), kept in
the saved config so that a checkpoint does not need the file; a bad file is a config error."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lerobot_pointflowmatch.calibration.calibration_file import Calibration, CameraCalibration
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig, pointcloud_steps

TABLE_Z = 0.75
HEIGHT = 0.6  # metres between the looking-down camera and the table


def looking_down(x: float) -> CameraCalibration:
    """A 32 x 24 camera HEIGHT above the table at (x, 0), looking straight down (camera z = -world z)."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [x, 0.0, TABLE_Z + HEIGHT]
    intrinsics = np.array([[30.0, 0.0, 16.0], [0.0, 30.0, 12.0], [0.0, 0.0, 1.0]])
    return CameraCalibration(32, 24, intrinsics, pose)


@pytest.fixture
def calibration_file(tmp_path):
    calibration = Calibration(cameras={"front": looking_down(0.2), "side": looking_down(0.5)})
    return calibration.save(tmp_path / "calibration.json")


def test_the_files_cameras_become_the_clouds(calibration_file):
    cloud = PointCloudProcessingConfig(calibration=str(calibration_file), num_points=64)
    assert [c.depth_key for c in cloud.cameras] == [
        "observation.images.front_depth",
        "observation.images.side_depth",
    ]
    assert [c.color_key for c in cloud.cameras] == ["observation.images.front", "observation.images.side"]
    assert cloud.depth_scale == 0.001
    np.testing.assert_array_equal(cloud.cameras[1].cam_to_world, looking_down(0.5).cam_to_frame)

    # The table, 600 mm below both cameras, back-projects onto the table plane under each.
    (depth_step, *_) = pointcloud_steps(cloud, "observation.pointcloud", use_color=False)
    depth = torch.full((24, 32), 600, dtype=torch.int32)
    observation = {"observation.images.front_depth": depth, "observation.images.side_depth": depth}
    points = depth_step.observation(observation)["observation.pointcloud"].reshape(-1, 3)
    assert points.shape == (2 * 24 * 32, 3)
    np.testing.assert_allclose(points[:, 2], TABLE_Z, atol=1e-6)
    front, side = points[: 24 * 32], points[24 * 32 :]
    np.testing.assert_allclose([front[:, 0].mean(), side[:, 0].mean()], [0.2 - 0.01, 0.5 - 0.01], atol=1e-6)


def test_a_saved_config_keeps_the_cameras_without_the_file(calibration_file, tmp_path):
    config = PointFlowMatchConfig(
        cloud=PointCloudProcessingConfig(calibration=str(calibration_file), num_points=64)
    )
    (tmp_path / "checkpoint").mkdir()
    config._save_pretrained(tmp_path / "checkpoint")
    calibration_file.unlink()
    from lerobot.configs.policies import PreTrainedConfig

    again = PreTrainedConfig.from_pretrained(tmp_path / "checkpoint")  # as lerobot-eval loads it
    assert isinstance(again, PointFlowMatchConfig)
    assert again.cloud.cameras == config.cloud.cameras and again.cloud.depth_scale == 0.001


def test_given_cameras_win_over_the_file(calibration_file):
    mine = {
        "depth_key": "observation.images.mine",
        "intrinsics": np.eye(3).tolist(),
        "cam_to_world": np.eye(4).tolist(),
    }
    cloud = PointCloudProcessingConfig(cameras=[mine], calibration=str(calibration_file), num_points=64)
    assert [c.depth_key for c in cloud.cameras] == ["observation.images.mine"]


@pytest.mark.parametrize(
    ("write", "message"),
    [
        (None, r"cloud.calibration: calibration file .*missing.json does not exist"),
        (
            {"format": "something else"},
            r"cloud.calibration: .* is not a pointflowmatch-camera-calibration file",
        ),
    ],
)
def test_a_bad_file_is_a_config_error_naming_the_setting(tmp_path, write, message):
    path = tmp_path / "missing.json"
    if write is not None:
        path.write_text(json.dumps(write))
    with pytest.raises(ConfigError, match=message):
        PointFlowMatchConfig(cloud=PointCloudProcessingConfig(calibration=str(path), num_points=64))


def test_a_depth_scale_against_the_files_unit_is_refused(calibration_file):
    with pytest.raises(ConfigError, match=r"units of 0.001 m but cloud.depth_scale=0.0001"):
        PointFlowMatchConfig(
            cloud=PointCloudProcessingConfig(
                calibration=str(calibration_file), depth_scale=1e-4, num_points=64
            )
        )


def test_cameras_with_different_depth_units_are_refused(tmp_path):
    side = CameraCalibration(**{**looking_down(0.5).__dict__, "depth_unit_m": 1e-4})
    path = Calibration(cameras={"front": looking_down(0.2), "side": side}).save(tmp_path / "c.json")
    with pytest.raises(ConfigError, match=r"depth units differ"):
        PointFlowMatchConfig(cloud=PointCloudProcessingConfig(calibration=str(path), num_points=64))
