"""pfm-record --suite metaworld: the scripted expert's demos through the env as a LeRobotDataset,
named so that the policy reads its layout, and a recording file that rebuilds the same env in
lerobot-eval."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")

from _env_flags import parse_env_flags  # noqa: E402

from lerobot_pointflowmatch.data.recording_settings import (  # noqa: E402
    eval_env_flags,
    read_recording_settings,
    resolve_env_settings,
)
from lerobot_pointflowmatch.envs.metaworld import defaults  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.configs import MetaWorldPointCloudEnvConfig  # noqa: E402
from lerobot_pointflowmatch.geometry.layout import ActionLayout  # noqa: E402
from lerobot_pointflowmatch.scripts import record as record_cli  # noqa: E402


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("mw") / "drawer"
    record_cli.main(
        ["--suite", "metaworld", "--task", "drawer-open", "--num-episodes", "2", "--root", str(root),
         "--points", "128", "--images", "corner2", "--image-size", "48", "64", "--seed", "5"]
    )  # fmt: skip
    return root


def test_pfm_record_writes_the_experts_successful_episodes_with_dp3s_observations(recorded, capsys):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    info = json.loads((recorded / "meta" / "info.json").read_text())
    features = info["features"]
    assert info["total_episodes"] == 2 and info["fps"] == defaults.FPS
    assert features["observation.state"]["names"] == list(defaults.STATE_NAMES)
    assert features["action"]["names"] == list(defaults.ACTION_NAMES)
    assert tuple(features["observation.pointcloud"]["shape"]) == (128, 3)
    assert tuple(features["observation.images.corner2"]["shape"]) == (48, 64, 3)
    # The names declare Meta-World's 4 action dims Euclidean to the policy (no rotation, no
    # gripper opening: its gripper is an effort in [-1, 1]).
    assert ActionLayout.from_names(features["action"]["names"]) == ActionLayout.euclidean(4)

    dataset = LeRobotDataset("local/drawer", root=recorded)
    actions = np.stack([dataset[i]["action"].numpy() for i in range(0, len(dataset), 7)])
    assert np.isfinite(actions).all() and np.abs(actions).max() <= 1.0
    assert actions[:, :3].std(0).min() > 0  # the hand moves (drawer-open keeps its gripper still)
    frame = dataset[0]
    cloud = frame["observation.pointcloud"].numpy()
    low, high = np.min([b[0] for b in defaults.CROP_BOXES], 0), np.max([b[1] for b in defaults.CROP_BOXES], 0)
    assert ((cloud >= low - 1e-6) & (cloud <= high + 1e-6)).all()
    assert frame["observation.images.corner2"].shape == (3, 48, 64)  # LeRobot's channel-first
    assert frame["task"] == "Pull the drawer open."

    saved = read_recording_settings(recorded)
    assert saved["env"]["suite"] == "metaworld" and saved["env"]["task"] == "drawer-open-v3"
    assert (saved["seed"], saved["episodes"]) == (5, 2) and saved["attempts"] >= 2


def test_the_recording_rebuilds_the_same_env_in_lerobot_eval(recorded):
    saved = read_recording_settings(recorded)["env"]
    for images in (True, False):
        rebuilt = parse_env_flags(eval_env_flags(saved, images=images))
        assert isinstance(rebuilt, MetaWorldPointCloudEnvConfig) and rebuilt.task == "drawer-open-v3"
        assert rebuilt.cloud.to_dict() == saved["cloud"] and rebuilt.cloud.num_points == 128
        kwargs = {k: list(v) if isinstance(v, tuple) else v for k, v in rebuilt.gym_kwargs.items()}
        assert kwargs["image_cameras"] == (["corner2"] if images else [])
        if images:
            assert kwargs["image_size"] == saved["image_size"] == [48, 64]


def test_settings_with_no_lerobot_eval_flag_must_keep_their_defaults():
    # camera_pos, crop_boxes and draw_sites are recorded; lerobot-eval can only rebuild defaults.
    assert eval_env_flags(resolve_env_settings("push", {}, suite="metaworld"))[0] == (
        "--env.type=metaworld_pointcloud"
    )
    moved = resolve_env_settings("push", {"camera_pos": (0.0, 0.5, 1.0)}, suite="metaworld")
    assert moved["camera_pos"] == [0.0, 0.5, 1.0]
    with pytest.raises(ValueError, match="camera_pos"):
        eval_env_flags(moved)
    with pytest.raises(TypeError, match="camera_size"):  # a typo is not recorded
        resolve_env_settings("push", {"camera_size": 64}, suite="metaworld")


def test_pfm_record_names_a_task_the_suite_lacks(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        record_cli.main(
            [
                "--suite",
                "metaworld",
                "--task",
                "open_drawer",
                "--num-episodes",
                "1",
                "--root",
                str(tmp_path / "x"),
            ]
        )
    assert exit_info.value.code == 2
    assert "Unknown Meta-World task 'open_drawer'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
