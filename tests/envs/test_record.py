"""pfm-record: expert demos to a LeRobotDataset, only successful episodes, no overwrite."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_pointflowmatch.data import record
from lerobot_pointflowmatch.scripts import record as record_cli

ENV = {"cameras": ("front",), "num_points": 32}


def test_record_writes_successful_expert_episodes(tmp_path):
    root = tmp_path / "close_door"
    summary = record.record_dataset(root, "close_door", 2, env_kwargs=ENV, progress=False)
    assert summary.episodes_kept == 2 and summary.episodes_tried == 2 and summary.frames > 20
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 2 and info["total_frames"] == summary.frames
    assert info["features"]["observation.pointcloud"]["shape"] == [32, 3]
    assert info["features"]["action"]["shape"] == [10]

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/pfm_close_door", root=root)
    frame = dataset[0]
    assert frame["observation.pointcloud"].shape == (32, 3) and frame["observation.state"].shape == (10,)
    assert frame["task"] == "close the door"


def test_failed_attempts_are_dropped_and_the_next_seed_tried(tmp_path, monkeypatch):
    real = record.rollout_expert
    seeds = []

    def flaky(env, seed):
        seeds.append(seed)
        frames, success = real(env, seed)
        return frames, success and seed != 10  # the first attempt "fails"

    monkeypatch.setattr(record, "rollout_expert", flaky)
    summary = record.record_dataset(tmp_path / "d", "close_door", 2, seed=10, env_kwargs=ENV, progress=False)
    assert seeds == [10, 11, 12] and summary.episodes_kept == 2 and summary.episodes_tried == 3


def test_record_refuses_to_overwrite(tmp_path):
    root = tmp_path / "mine"
    root.mkdir()
    (root / "keep.txt").write_text("recorded by hand")
    with pytest.raises(SystemExit, match="already exists"):
        record_cli.main(["--task", "close_door", "--num-episodes", "1", "--root", str(root)])
    with pytest.raises(FileExistsError, match="already exists"):
        record.record_dataset(root, "close_door", 1, env_kwargs=ENV, progress=False)
    assert (root / "keep.txt").read_text() == "recorded by hand"


def test_rollout_frames_pair_each_observation_with_the_action_taken(tmp_path):
    from lerobot_pointflowmatch.envs.panda_env import PandaPointCloudEnv

    env = PandaPointCloudEnv("close_door", **ENV)
    try:
        frames, success = record.rollout_expert(env, 0)
        first, _ = env.reset(seed=0)
        np.testing.assert_array_equal(frames[0]["observation.state"], first["agent_pos"])
        np.testing.assert_array_equal(frames[0]["observation.pointcloud"], first["environment_state"])
        assert success and all(f["action"].shape == (10,) for f in frames)
    finally:
        env.close()


def test_record_with_images_and_colour(tmp_path):
    root = tmp_path / "with_images"
    env = {"cameras": ("front",), "num_points": 16, "use_color": True, "image_cameras": ("front", "wrist")}
    record.record_dataset(root, "close_door", 1, env_kwargs=env, progress=False)
    features = json.loads((root / "meta" / "info.json").read_text())["features"]
    assert features["observation.pointcloud"]["shape"] == [16, 6]
    for camera in ("front", "wrist"):
        assert features[f"observation.images.{camera}"]["shape"] == [128, 128, 3]

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    frame = LeRobotDataset("local/pfm_close_door", root=root)[0]
    assert frame["observation.images.wrist"].shape == (3, 128, 128)  # LeRobot's channel-first
    assert frame["observation.images.front"].float().std() > 0.01  # a real image, not a blank
