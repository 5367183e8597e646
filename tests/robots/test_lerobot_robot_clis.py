"""LeRobot's own robot CLIs with the simulated Panda: ``lerobot-record`` records expert demos
(``pfm_sim_expert``) with depth as LeRobot's depth video, one dataset episode per sim episode;
``lerobot-train`` trains a tiny policy on them whose cloud comes from the depth through the
robot's true calibration; ``lerobot-rollout`` (episodic) runs it episode after episode, the robot
logging each episode's outcome."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from policy_helpers import run_cli

from lerobot_pointflowmatch import compat

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(compat.LINE != "0.7", reason="LeRobot 0.7's sim-robot episodes and lerobot-rollout"),
]

TASK = "close_door"
SIZE = 64
EPISODE_LENGTH = 8  # control ticks: the expert does not finish, every episode ends on the time limit
CAMERAS = f"{{front: {{type: pfm_sim_camera, width: {SIZE}, height: {SIZE}, use_depth: true}}}}"
ROBOT_FLAGS = [
    "--robot.type=pfm_sim_panda",
    f"--robot.task={TASK}",
    f"--robot.episode_length={EPISODE_LENGTH}",
    f"--robot.cameras={CAMERAS}",
]
DEPTH_KEY = "observation.images.front_depth"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> dict[str, Path]:
    """Two demos recorded by lerobot-record, the outcomes file and the true calibration."""
    tmp = tmp_path_factory.mktemp("record")
    paths = {
        "root": tmp / "data",
        "outcomes": tmp / "outcomes.jsonl",
        "calibration": tmp / "calibration.json",
    }
    run_cli(
        ["lerobot-record", *ROBOT_FLAGS, f"--robot.outcomes_path={paths['outcomes']}",
         f"--robot.camera_calibration_path={paths['calibration']}", "--teleop.type=pfm_sim_expert",
         "--dataset.repo_id=local/pfm_sim_demos", f"--dataset.root={paths['root']}",
         "--dataset.num_episodes=2", "--dataset.single_task=close the door", "--dataset.fps=10",
         "--dataset.episode_time_s=60", "--dataset.reset_time_s=0", "--dataset.push_to_hub=false",
         "--play_sounds=false"],
        tmp,
        timeout=600,
    )  # fmt: skip
    return paths


def test_lerobot_record_records_one_demo_per_sim_episode_with_depth(recorded):
    info = json.loads((recorded["root"] / "meta" / "info.json").read_text())
    assert info["robot_type"] == "pfm_sim_panda"
    assert info["total_episodes"] == 2 and info["total_frames"] == 2 * EPISODE_LENGTH
    depth = info["features"][DEPTH_KEY]
    assert depth["dtype"] == "video" and depth["shape"] == [SIZE, SIZE, 1] and depth["info"]["is_depth_map"]
    assert info["features"]["observation.images.front"]["shape"] == [SIZE, SIZE, 3]
    assert info["features"]["action"]["names"] == info["features"]["observation.state"]["names"]
    assert "observation.pointcloud" not in info["features"]
    outcomes = [json.loads(line) for line in recorded["outcomes"].read_text().splitlines()]
    assert [(o["episode"], o["seed"], o["steps"], o["end"]) for o in outcomes] == [
        (0, 0, EPISODE_LENGTH, "time_limit"),
        (1, 1, EPISODE_LENGTH, "time_limit"),
    ]

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    frame = LeRobotDataset("local/pfm_sim_demos", root=recorded["root"])[0]
    assert frame[DEPTH_KEY].shape == (1, SIZE, SIZE) and float(frame[DEPTH_KEY].max()) > 500  # millimetres


def test_lerobot_rollout_runs_a_depth_policy_episode_after_episode(recorded, tmp_path):
    """Trained with the cameras of ``--policy.cloud.calibration``, the checkpoint keeps them: the
    rollout runs after the calibration file is gone."""
    from lerobot_pointflowmatch.calibration.calibration_file import load_calibration
    from lerobot_pointflowmatch.envs.panda.tasks import make_task
    from lerobot_pointflowmatch.robots.pfm_sim_panda.outcomes import summarize

    calibration_file = tmp_path / "calibration.json"
    calibration_file.write_text(recorded["calibration"].read_text())
    workspace = make_task(TASK).info.workspace
    cloud = {
        "min_depth": 0.011,  # no return comes back from LeRobot's depth video as its depth_min, 10 mm
        "crop_low": [workspace.low[0], workspace.low[1], 0.755],
        "crop_high": list(workspace.high),
        "num_points": 64,
    }
    config_file = tmp_path / "policy.json"
    config_file.write_text(
        json.dumps({"policy": {"type": "pointflowmatch", "horizon": 8, "cloud": cloud}, "batch_size": 4})
    )
    train = tmp_path / "train"
    run_cli(
        ["lerobot-train", f"--config_path={config_file}", "--dataset.repo_id=local/pfm_sim_demos",
         f"--dataset.root={recorded['root']}", f"--policy.cloud.calibration={calibration_file}",
         "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=2", "--save_freq=2", "--num_workers=0",
         *compat.train_cli_flags(), f"--output_dir={train}"],
        tmp_path,
        timeout=600,
    )  # fmt: skip
    checkpoint = train / "checkpoints" / "last" / "pretrained_model"
    saved = json.loads((checkpoint / "config.json").read_text())["cloud"]
    ((name, camera),) = load_calibration(calibration_file).cameras.items()
    assert saved["depth_scale"] == camera.depth_unit_m
    assert [(c["depth_key"], c["intrinsics"], c["cam_to_world"]) for c in saved["cameras"]] == [
        (f"observation.images.{name}_depth", camera.intrinsics.tolist(), camera.cam_to_frame.tolist())
    ]
    calibration_file.unlink()

    outcomes = tmp_path / "rollout_outcomes.jsonl"
    run_cli(
        ["lerobot-rollout", *ROBOT_FLAGS, "--robot.seed=10", f"--robot.outcomes_path={outcomes}",
         f"--policy.path={checkpoint}", "--device=cpu", "--fps=10",
         "--strategy.type=episodic", "--strategy.reset_to_initial_position=false",
         "--dataset.repo_id=local/rollout_pfm_sim", f"--dataset.root={tmp_path / 'rollout'}",
         "--dataset.num_episodes=2", "--dataset.fps=10", "--dataset.episode_time_s=60",
         "--dataset.reset_time_s=0", "--dataset.single_task=close the door", "--dataset.push_to_hub=false",
         "--play_sounds=false", "--return_to_initial_position=false"],
        tmp_path,
        timeout=600,
    )  # fmt: skip
    lines = [json.loads(line) for line in outcomes.read_text().splitlines()]
    assert [(o["episode"], o["seed"], o["steps"]) for o in lines] == [
        (0, 10, EPISODE_LENGTH),
        (1, 11, EPISODE_LENGTH),
    ]
    assert summarize(outcomes)["episodes"] == 2
    info = json.loads((tmp_path / "rollout" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 2 and info["total_frames"] == 2 * EPISODE_LENGTH
