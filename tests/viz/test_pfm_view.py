"""``pfm-view`` writes a rerun recording of what the policy sees and plans: a tiny dataset episode
recorded through the simulated robot's Python API (with its calibration file), and a live rollout
of the simulated robot with a tiny policy checkpoint; each .rrd is read back with rerun's chunk
reader and its entity tree, archetypes and per-frame counts checked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lerobot_pointflowmatch import compat

rr = pytest.importorskip("rerun", reason="pfm-view needs the viz extra (rerun-sdk)")
pytest.importorskip("rerun.chunk", reason="reading a .rrd back needs rerun-sdk's chunk reader (0.45)")

pytestmark = pytest.mark.skipif(compat.LINE != "0.7", reason="the simulated robot needs LeRobot 0.7")

TASK = "close_door"
SIZE = 32
FRAMES = 5
DEPTH = "observation.images.front_depth"


@pytest.fixture(scope="module")
def episode(tmp_path_factory) -> dict[str, Path]:
    """A 5-frame expert episode of the front camera (RGB + depth) as lerobot-record stores one,
    and the robot's true calibration file."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.robots import make_robot_from_config
    from lerobot.teleoperators import make_teleoperator_from_config
    from lerobot.utils.feature_utils import build_dataset_frame, hw_to_dataset_features

    from lerobot_pointflowmatch.robots.pfm_sim_panda import PfmSimCameraConfig, PfmSimPandaConfig
    from lerobot_pointflowmatch.teleoperators.pfm_sim_expert import PfmSimExpertConfig

    tmp = tmp_path_factory.mktemp("view")
    paths = {"root": tmp / "data", "calibration": tmp / "calibration.json"}
    cameras = {"front": PfmSimCameraConfig(width=SIZE, height=SIZE, use_depth=True)}
    robot = make_robot_from_config(
        PfmSimPandaConfig(task=TASK, cameras=cameras, camera_calibration_path=paths["calibration"])
    )
    teleop = make_teleoperator_from_config(PfmSimExpertConfig())
    robot.connect()
    teleop.connect()
    features = hw_to_dataset_features(robot.observation_features, "observation", use_video=False)
    features |= hw_to_dataset_features(robot.action_features, "action", use_video=False)
    dataset = LeRobotDataset.create(
        "local/view",
        fps=10,
        features=features,
        root=paths["root"],
        robot_type="pfm_sim_panda",
        use_videos=False,
    )
    try:
        for _ in range(FRAMES):
            observation, action = robot.get_observation(), teleop.get_action()
            frame = build_dataset_frame(dataset.features, observation, "observation")
            dataset.add_frame(frame | build_dataset_frame(dataset.features, action, "action") | {"task": "x"})
            robot.send_action(action)
        dataset.save_episode()
    finally:
        dataset.finalize()
        teleop.disconnect()
        robot.disconnect()
    return paths


def column(path: Path, entity: str, name: str) -> list:
    """Every row's values of one column (e.g. ``Points3D:positions``) of an entity in a .rrd."""
    from rerun.chunk import RrdReader

    rows = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path.strip("/") == entity:
            batch = chunk.to_record_batch()
            if name in batch.schema.names:
                rows += batch.column(name).to_pylist()
    return rows


def test_a_dataset_episode_with_its_calibration(episode, tmp_path):
    from lerobot_pointflowmatch.calibration.calibration_file import load_calibration
    from lerobot_pointflowmatch.viz.cli import main
    from lerobot_pointflowmatch.viz.recording import read_rrd

    out = tmp_path / "episode.rrd"
    main(["--dataset.root", str(episode["root"]), "--dataset.repo_id", "local/view", "--episode", "0",
          "--calibration", str(episode["calibration"]), "--save", str(out)])  # fmt: skip
    entities = read_rrd(out)
    expected = {
        "world": ("ViewCoordinates", True),
        "world/crop_box": ("Boxes3D", True),
        "world/cameras/front": ("Transform3D", True),
        "world/cameras/front/image": ("Pinhole", True),
        "world/cameras/front/image/depth": ("DepthImage", False),
        "world/cameras/front/image/rgb": ("Image", False),
        "world/cloud": ("Points3D", False),
        "world/end_effector": ("Points3D", False),
        "world/recorded_actions/xyz": ("LineStrips3D", True),
    }
    for entity, (archetype, static) in expected.items():
        assert entity in entities, f"{entity} missing; the recording has {sorted(entities)}"
        summary = entities[entity]
        assert archetype in summary.archetypes, (entity, summary.archetypes)
        assert (summary.static_rows >= 1) if static else (summary.rows == FRAMES), (entity, summary)
    # The camera's pose is the calibration's, and the cloud lies in the crop box, in the world frame.
    front = load_calibration(episode["calibration"]).cameras["front"]
    ((translation,),) = column(out, "world/cameras/front", "Transform3D:translation")
    np.testing.assert_allclose(translation, front.cam_to_frame[:3, 3], atol=1e-5)
    ((centers,),) = column(out, "world/crop_box", "Boxes3D:centers")
    ((half,),) = column(out, "world/crop_box", "Boxes3D:half_sizes")
    low, high = np.array(centers) - np.array(half), np.array(centers) + np.array(half)
    clouds = [np.array(points) for points in column(out, "world/cloud", "Points3D:positions")]
    assert len(clouds) == FRAMES and all(len(c) > 20 for c in clouds)
    for cloud in clouds:
        assert ((cloud >= low - 1e-4) & (cloud <= high + 1e-4)).all()


def tiny_checkpoint(path: Path, calibration_path: Path) -> Path:
    """An untrained PointFlowMatch checkpoint whose pre-processor makes its cloud from the front
    camera's depth with the calibration (as one trained on a lerobot-record dataset does)."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from policy_helpers import tiny_config

    from lerobot_pointflowmatch import PointFlowMatchPolicy, make_pointflowmatch_pre_post_processors
    from lerobot_pointflowmatch.calibration.calibration_file import load_calibration
    from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig
    from lerobot_pointflowmatch.processor.pointcloud_steps import DepthCamera
    from lerobot_pointflowmatch.viz.cli import task_crop_box

    calibration = load_calibration(calibration_path)
    front = calibration.cameras["front"]
    low, high = task_crop_box(calibration)
    cloud = PointCloudProcessingConfig(
        cameras=[DepthCamera(DEPTH, front.intrinsics.tolist(), front.cam_to_frame.tolist())],
        depth_scale=0.001,
        min_depth=0.011,
        crop_low=tuple(low),
        crop_high=tuple(high),
        num_points=32,
    )
    config = tiny_config(n_points=32, cloud=cloud, n_action_steps=2, num_inference_steps=2)
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        DEPTH: PolicyFeature(FeatureType.VISUAL, (1, SIZE, SIZE)),
    }
    policy = PointFlowMatchPolicy(config)
    box = {"min": np.array(low), "max": np.array(high)}
    pose = {"min": np.array([0.2, -0.4, 0.8, *[-1] * 6, 0]), "max": np.array([0.7, 0.4, 1.4, *[1] * 6, 1])}
    stats = {"observation.pointcloud": box, "observation.state": pose, "action": pose}
    pre, post = make_pointflowmatch_pre_post_processors(config, stats)
    for part in (policy, pre, post):
        part.save_pretrained(path)
    return path


@pytest.fixture
def one_torch_thread():
    """The tiny network runs fastest on one thread (more only contend on a busy machine)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_a_live_rollout_with_a_policy_checkpoint(episode, tmp_path, one_torch_thread):
    from lerobot_pointflowmatch.viz.cli import main
    from lerobot_pointflowmatch.viz.recording import read_rrd

    checkpoint = tiny_checkpoint(tmp_path / "policy", episode["calibration"])
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "pointflowmatch"
    out = tmp_path / "rollout.rrd"
    main(["--rollout", "--robot.task", TASK, "--policy.path", str(checkpoint),
          "--robot.camera_size", str(SIZE), "--robot.depth_noise", "medium", "--steps", "4",
          "--save", str(out)])  # fmt: skip
    entities = read_rrd(out)
    assert entities["world/cameras/front/image/depth"].rows == 4
    assert entities["world/cloud"].rows == 4 and "Points3D" in entities["world/cloud"].archetypes
    chunks = entities["world/action_chunk/xyz"]
    assert "LineStrips3D" in chunks.archetypes and chunks.rows == 2  # a chunk every 2 ticks
    strips = column(out, "world/action_chunk/xyz", "LineStrips3D:strips")
    assert [len(strip) for (strip,) in strips] == [8, 8]  # the horizon's 8 xyz points each
    clouds = column(out, "world/cloud", "Points3D:positions")
    assert all(len(points) == 32 for points in clouds)  # the policy's sampled cloud


def test_refuses_an_ambiguous_source():
    from lerobot_pointflowmatch.viz.cli import main

    with pytest.raises(SystemExit):
        main(["--rollout", "--robot.task", TASK, "--save", "x.rrd"])  # neither a policy nor --expert
    with pytest.raises(SystemExit):
        main(["--save", "x.rrd"])  # neither a dataset nor --rollout
