"""pfm-record: expert demos to a LeRobotDataset, only successful episodes, no overwrite."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _env_flags import parse_env_flags

from lerobot_pointflowmatch.data import record
from lerobot_pointflowmatch.data.recording_settings import (
    RECORDING_FILE,
    eval_env_flags,
    read_recording_settings,
    resolve_env_settings,
)
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings, cloud_argv
from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv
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
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv

    env = PandaPointCloudEnv("close_door", **ENV)
    try:
        frames, success = record.rollout_expert(env, 0)
        first, _ = env.reset(seed=0)
        np.testing.assert_array_equal(frames[0]["observation.state"], first["agent_pos"])
        np.testing.assert_array_equal(frames[0]["observation.pointcloud"], first["pointcloud"])
        assert success and all(f["action"].shape == (10,) for f in frames)
    finally:
        env.close()


def test_record_with_images_and_colour(tmp_path):
    root = tmp_path / "with_images"
    env = {
        "cameras": ("front",),
        "num_points": 16,
        "use_color": True,
        "image_cameras": ("front", "wrist"),
        "table_clearance": None,
        "sampling": "fps",
    }
    record.record_dataset(root, "close_door", 1, seed=3, env_kwargs=env, progress=False)
    features = json.loads((root / "meta" / "info.json").read_text())["features"]
    assert features["observation.pointcloud"]["shape"] == [16, 6]
    for camera in ("front", "wrist"):
        assert features[f"observation.images.{camera}"]["shape"] == [128, 128, 3]

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    frame = LeRobotDataset("local/pfm_close_door", root=root)[0]
    assert frame["observation.images.wrist"].shape == (3, 128, 128)  # LeRobot's channel-first
    assert frame["observation.images.front"].float().std() > 0.01  # a real image, not a blank
    saved = read_recording_settings(root)["env"]
    cloud = saved["cloud"]
    assert cloud["use_color"] and saved["image_cameras"] == ["front", "wrist"]
    assert cloud["table_clearance"] is None and cloud["sampling"] == "fps" and cloud["num_points"] == 16


def test_the_recording_settings_rebuild_the_same_env_in_lerobot_eval(tmp_path):
    """meta/pfm_recording.json -> --env.* flags -> the env config lerobot-eval builds: same clouds."""
    cloud = CloudSettings(
        cameras=("front",), num_points=16, voxel_size=0.01, camera_height=64, camera_width=48
    )
    env = {"cloud": cloud}
    record.record_dataset(tmp_path / "d", "close_door", 1, seed=3, env_kwargs=env, progress=False)
    saved = read_recording_settings(tmp_path / "d")
    assert (saved["seed"], saved["episodes"], saved["attempts"]) == (3, 1, 1)
    assert saved["env"] == resolve_env_settings("close_door", env) and saved["env"]["task"] == "close_door"
    assert saved["env"]["suite"] == "panda"
    assert CloudSettings.from_dict(saved["env"]["cloud"]) == cloud and cloud.table_clearance > 0

    for images in (True, False):
        rebuilt = parse_env_flags(eval_env_flags(saved["env"], images=images))
        assert type(rebuilt).__name__ == "PandaPointCloudEnvConfig"
        assert rebuilt.task == "close_door" and rebuilt.cloud == cloud
        expected = {k: v for k, v in saved["env"].items() if k not in ("task", "suite")}
        if not images:
            expected["image_cameras"] = []
        kwargs = {k: list(v) if isinstance(v, tuple) else v for k, v in rebuilt.gym_kwargs.items()}
        assert {k: kwargs[k] for k in expected} == expected

    # Non-defaults survive too: no table, fps sampling, colour, images, another control rate.
    other = resolve_env_settings(
        "open_box",
        {
            "cloud": {"table_clearance": None, "sampling": "fps", "use_color": True},
            "image_cameras": ("wrist",),
            "control_hz": 5,
            "depth_noise": "medium",
        },
    )
    rebuilt = parse_env_flags(eval_env_flags(other)).gym_kwargs
    assert rebuilt["cloud"]["table_clearance"] is None and rebuilt["cloud"]["sampling"] == "fps"
    assert rebuilt["cloud"]["use_color"]
    assert rebuilt["image_cameras"] == ("wrist",) and rebuilt["control_hz"] == 5.0
    assert rebuilt["depth_noise"] == "medium"


def test_every_cloud_setting_reaches_each_place_with_no_mapping():
    """Each CloudSettings field, set to a non-default value, survives the whole round trip that
    an evaluation of recorded demos takes: pfm-record's flags -> the env's arguments -> the
    recording file's entry -> lerobot-eval's --env.cloud.* flags -> the EnvConfig -> the gym
    kwargs -> the env. The fields are read from the type, so a new field is checked too."""
    others = {
        "cameras": ("front", "wrist"),
        "camera_height": 64,
        "camera_width": 48,
        "num_points": 12,
        "voxel_size": 0.02,
        "table_clearance": None,
        "use_color": True,
        "sampling": "fps",
    }
    assert set(others) == {f.name for f in dataclasses.fields(CloudSettings)}, "give the new field a value"
    for name, value in others.items():
        cloud = CloudSettings(**{name: value})
        assert getattr(cloud, name) != getattr(CloudSettings(), name)
        args = record_cli.build_parser().parse_args(
            ["--task", "close_door", "--num-episodes", "1", "--root", "x", *cloud_argv(cloud)]
        )
        kwargs = record_cli.env_kwargs(args)
        assert kwargs["cloud"] == cloud
        settings = json.loads(json.dumps(resolve_env_settings("close_door", kwargs)))  # as the file holds it
        rebuilt = parse_env_flags(eval_env_flags(settings))
        assert rebuilt.cloud == cloud, name
        env = PandaPointCloudEnv(
            "close_door", **{k: v for k, v in rebuilt.gym_kwargs.items() if k != "episode_steps"}
        )
        assert env.cloud == cloud, name
        env.close()


def test_recording_files_written_before_the_cloud_had_its_own_type_still_load(tmp_path):
    """Datasets recorded by older pfm-record keep their flat settings; they are read as today's."""
    (tmp_path / "meta").mkdir()
    flat = {
        "task": "close_door",
        "cameras": ["front"],
        "camera_size": [96, 64],
        "num_points": 16,
        "voxel_size": None,
        "table_clearance": None,
        "use_color": False,
        "sampling": "fps",
        "image_cameras": [],
        "image_size": [128, 128],
        "control_hz": 10.0,
    }
    (tmp_path / RECORDING_FILE).write_text(json.dumps({"env": flat, "seed": 0}))
    env = read_recording_settings(tmp_path)["env"]
    cloud = CloudSettings(
        cameras=("front",),
        camera_height=96,
        camera_width=64,
        num_points=16,
        table_clearance=None,
        sampling="fps",
    )
    assert CloudSettings.from_dict(env["cloud"]) == cloud
    assert parse_env_flags(eval_env_flags(flat)).cloud == cloud


def test_recording_settings_errors_name_the_problem(tmp_path):
    assert read_recording_settings(tmp_path) is None  # not recorded by pfm-record: nothing to match
    (tmp_path / "meta").mkdir()
    (tmp_path / RECORDING_FILE).write_text("{not json")
    with pytest.raises(ValueError, match="pfm_recording.json is not valid JSON"):
        read_recording_settings(tmp_path)
    (tmp_path / RECORDING_FILE).write_text('{"seed": 0}')
    with pytest.raises(ValueError, match="no 'env' settings"):
        read_recording_settings(tmp_path)
    settings = resolve_env_settings("close_door")
    with pytest.raises(ValueError, match=r"no --env.\* flag for the recording setting\(s\) \['new_knob'\]"):
        eval_env_flags(settings | {"new_knob": 1})
    with pytest.raises(ValueError, match="control_hz 7.5"):
        eval_env_flags(settings | {"control_hz": 7.5})
    with pytest.raises(TypeError):  # a typo in an env argument is not silently recorded
        resolve_env_settings("close_door", {"num_point": 16})


def test_pfm_record_prints_the_matching_lerobot_eval_flags(tmp_path, capsys):
    root = tmp_path / "cli"
    args = ["--task", "close_door", "--num-episodes", "1", "--root", str(root), "--points", "16"]
    record_cli.main([*args, "--cameras", "front", "--keep-table", "--sampling", "fps"])
    out = capsys.readouterr().out
    assert "kept 1/1" in out
    line = next(line for line in out.splitlines() if "lerobot-eval" in line)
    flags = [f for f in line.split() if f.startswith("--env.")]
    rebuilt = parse_env_flags(flags).gym_kwargs["cloud"]
    assert rebuilt["num_points"] == 16 and rebuilt["cameras"] == ["front"]
    assert rebuilt["table_clearance"] is None and rebuilt["sampling"] == "fps"
    assert read_recording_settings(root)["env"]["cloud"]["table_clearance"] is None
