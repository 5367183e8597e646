"""The simulated Panda robot (``pfm_sim_panda``) and its scripted-expert teleoperator
(``pfm_sim_expert``): features, dtypes, depth in millimetres, episodes and success, the camera
calibration file against the env's cloud, and what LeRobot 0.7's rollout checks of a sim robot."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import torch

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.geometry.layout import EE_NAMES
from lerobot_pointflowmatch.robots.pfm_sim_panda import PfmSimCameraConfig, PfmSimPandaConfig
from lerobot_pointflowmatch.robots.pfm_sim_panda.config_pfm_sim_panda import SCENE_CAMERAS
from lerobot_pointflowmatch.teleoperators.pfm_sim_expert import PfmSimExpertConfig

pytestmark = pytest.mark.skipif(compat.LINE != "0.7", reason="LeRobot 0.7's sim-robot episode hooks")

SIZE = 32  # pixels: small renders keep these tests fast


def cameras(*names: str, depth: bool = True, size: int = SIZE) -> dict:
    return {name: PfmSimCameraConfig(width=size, height=size, use_depth=depth) for name in names}


@pytest.fixture
def make_robot():
    """Robots made through LeRobot's factory, disconnected after the test."""
    from lerobot.robots import make_robot_from_config

    made = []

    def make(**fields):
        fields.setdefault("cameras", cameras("front"))
        robot = make_robot_from_config(PfmSimPandaConfig(**fields))
        made.append(robot)
        return robot

    yield make
    for robot in made:
        robot.disconnect()


def expert(**fields):
    from lerobot.teleoperators import make_teleoperator_from_config

    teleop = make_teleoperator_from_config(PfmSimExpertConfig(**fields))
    teleop.connect()
    return teleop


def hold_action(robot) -> dict[str, float]:
    """The action that keeps the arm where it is."""
    observation = robot.get_observation()
    return {name: observation[name] for name in EE_NAMES}


# ---------------------------------------------------------------------- config


def test_types_are_registered_with_lerobot():
    from lerobot.cameras.configs import CameraConfig
    from lerobot.robots.config import RobotConfig
    from lerobot.teleoperators.config import TeleoperatorConfig

    assert RobotConfig.get_choice_class("pfm_sim_panda") is PfmSimPandaConfig
    assert CameraConfig.get_choice_class("pfm_sim_camera") is PfmSimCameraConfig
    assert TeleoperatorConfig.get_choice_class("pfm_sim_expert") is PfmSimExpertConfig


def test_default_cameras_are_the_four_cloud_cameras_with_depth():
    config = PfmSimPandaConfig()
    assert list(config.cameras) == ["front", "left_shoulder", "right_shoulder", "overhead"]
    for camera in config.cameras.values():
        assert (camera.width, camera.height, camera.fps) == (128, 128, 10)
        assert camera.use_rgb and camera.use_depth


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"task": "fly"}, "Unknown task"),
        ({"fps": 0}, "fps must be"),
        ({"episode_length": 0}, "episode_length"),
        ({"cameras": {"top": PfmSimCameraConfig()}}, "names no camera of the Panda scene"),
        ({"cameras": {"front": PfmSimCameraConfig(fps=30)}}, "render once per control tick"),
    ],
)
def test_config_errors_name_the_field(fields, message):
    with pytest.raises(ConfigError, match=message):
        PfmSimPandaConfig(**fields)


def test_a_real_camera_is_refused_with_the_sim_camera_named():
    from lerobot.cameras.realsense.configuration_realsense import RealSenseCameraConfig

    real = RealSenseCameraConfig("0123", fps=10, width=64, height=48, use_depth=True)
    with pytest.raises(ConfigError, match="pfm_sim_camera"):
        PfmSimPandaConfig(cameras={"front": real})


def test_camera_config_errors():
    with pytest.raises(ConfigError, match="use_rgb and use_depth"):
        PfmSimCameraConfig(use_rgb=False)
    with pytest.raises(ConfigError, match="scene_camera"):
        PfmSimCameraConfig(scene_camera="ceiling")
    assert PfmSimPandaConfig(cameras={"top": PfmSimCameraConfig(scene_camera="overhead")}).cameras["top"]


def test_scene_camera_names_match_the_scene(make_robot):
    robot = make_robot()
    assert set(SCENE_CAMERAS) == set(robot.sim.scene.camera_names)


# ---------------------------------------------------------------------- observation and action


def test_features_and_observation_dtypes(make_robot):
    config_cameras = cameras("front", "overhead") | {"wrist": PfmSimCameraConfig(width=24, height=16)}
    robot = make_robot(cameras=config_cameras)
    features = robot.observation_features
    assert list(features)[:10] == list(EE_NAMES) and all(features[n] is float for n in EE_NAMES)
    assert features["front"] == (SIZE, SIZE, 3) and features["front_depth"] == (SIZE, SIZE, 1)
    assert features["wrist"] == (16, 24, 3) and "wrist_depth" not in features
    assert robot.action_features == dict.fromkeys(EE_NAMES, float)
    assert len(robot.cameras) == 3
    assert not any("cloud" in key or "intrinsic" in key or "pose" in key for key in features)

    robot.connect()
    observation = robot.get_observation()
    assert set(observation) == set(features)
    assert all(isinstance(observation[n], float) for n in EE_NAMES)
    assert observation["front"].dtype == np.uint8 and observation["front"].shape == (SIZE, SIZE, 3)
    assert observation["front_depth"].dtype == np.uint16 and observation["front_depth"].shape == (
        SIZE,
        SIZE,
        1,
    )
    assert observation["wrist"].shape == (16, 24, 3)
    state = np.array([observation[n] for n in EE_NAMES])
    np.testing.assert_allclose(state, robot.sim.agent_pos(), atol=1e-6)


def test_depth_is_the_renderers_metric_depth_in_millimetres(make_robot):
    from lerobot_pointflowmatch.envs.rendering import MultiCameraRenderer

    robot = make_robot(cameras=cameras("front", "overhead"))
    robot.connect()
    robot.send_action(hold_action(robot))
    observation = robot.get_observation()
    with MultiCameraRenderer(robot.sim.model, ("front", "overhead"), SIZE, SIZE) as renderer:
        frames = renderer.render(robot.sim.data)
    for name in ("front", "overhead"):
        metres = frames[name].depth
        millimetres = observation[f"{name}_depth"][..., 0].astype(np.float64)
        assert np.array_equal(millimetres == 0, metres == 0)  # no return stays 0
        assert np.abs(millimetres / 1000 - metres).max() <= 0.0005 + 1e-6  # rounding to 1 mm
        assert np.array_equal(observation[name], frames[name].rgb)


def test_send_action_refuses_wrong_names_and_non_finite_values(make_robot):
    robot = make_robot()
    robot.connect()
    action = hold_action(robot)
    with pytest.raises(ValueError, match=r"missing \['gripper_open'\]"):
        robot.send_action({k: v for k, v in action.items() if k != "gripper_open"})
    with pytest.raises(ValueError, match=r"unknown \['joint_1.pos'\]"):
        robot.send_action(action | {"joint_1.pos": 0.0})
    with pytest.raises(ValueError, match="non-finite action for"):
        robot.send_action(action | {"x": float("nan")})


def test_observing_before_connect_is_refused(make_robot):
    from lerobot.utils.errors import DeviceNotConnectedError

    robot = make_robot()
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()


# ---------------------------------------------------------------------- episodes and success


def test_the_expert_succeeds_and_the_episode_ends_on_success(make_robot, tmp_path):
    from lerobot.robots.utils import episode_ended, start_episode

    outcomes = tmp_path / "outcomes.jsonl"
    robot = make_robot(task="open_drawer", outcomes_path=outcomes)
    teleop = expert()
    robot.connect()
    start_episode(robot)  # as lerobot-record does after connect(): the same scene, not counted
    steps = 0
    while not episode_ended(robot):
        robot.send_action(teleop.get_action())
        steps += 1
    assert robot.latest.is_success.tolist() == [True] and robot.latest.terminated.tolist() == [True]
    assert steps < robot.episode_length
    outcome = robot.episode_outcome
    assert (outcome.episode, outcome.seed, outcome.success, outcome.steps, outcome.end) == (
        0,
        0,
        True,
        steps,
        "success",
    )
    # The ended episode ignores actions until the next one starts.
    state = robot.sim.agent_pos().copy()
    robot.send_action(teleop.get_action())
    np.testing.assert_array_equal(robot.sim.agent_pos(), state)

    start_episode(robot)
    assert robot.episode_index == 1 and not episode_ended(robot)
    robot.send_action(teleop.get_action())  # the teleoperator made a new expert for this episode
    robot.disconnect()  # the episode in progress is reported as interrupted
    lines = [json.loads(line) for line in outcomes.read_text().splitlines()]
    assert [(o["episode"], o["seed"], o["end"]) for o in lines] == [(0, 0, "success"), (1, 1, "interrupted")]
    from lerobot_pointflowmatch.robots.pfm_sim_panda.outcomes import summarize

    assert summarize(outcomes) == {"episodes": 2, "successes": 1, "success_rate": 0.5}
    teleop.disconnect()


def test_the_time_limit_ends_an_episode(make_robot):
    robot = make_robot(episode_length=3)
    robot.connect()
    for _ in range(3):
        assert not robot.episode_ended
        robot.send_action(hold_action(robot))
    assert robot.episode_ended and robot.latest.truncated.tolist() == [True]
    assert robot.episode_outcome.end == "time_limit" and not robot.episode_outcome.success


def test_episode_seeds_show_the_envs_scenes(make_robot):
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv

    robot = make_robot(task="close_door", seed=5)
    robot.connect()
    env = PandaPointCloudEnv("close_door", cameras=("front",), num_points=16, render_mode=None)
    env.reset(seed=5)
    np.testing.assert_array_equal(robot.sim.data.qpos, env.sim.data.qpos)
    np.testing.assert_array_equal(robot.sim.model.body_pos, env.sim.model.body_pos)
    env.close()


def test_the_envs_depth_images_are_the_robots(make_robot):
    """``--env.depth_images`` gives lerobot-eval what the robot gives lerobot-rollout: the same
    uint16 millimetres of the same scene, channel first as LeRobot hands a robot's depth to a policy."""
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv

    robot = make_robot(task="close_door", seed=5, cameras=cameras("front", "overhead"))
    robot.connect()
    observed = robot.get_observation()
    env = PandaPointCloudEnv(
        "close_door", cameras=("front", "overhead"), camera_height=SIZE, camera_width=SIZE, num_points=16,
        render_mode=None, depth_images=True,
    )  # fmt: skip
    obs, _ = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    for camera in ("front", "overhead"):
        depth = obs[f"images.{camera}_depth"]
        assert depth.shape == (1, SIZE, SIZE) and depth.dtype == np.uint16 and depth.max() > 500
        np.testing.assert_array_equal(depth[0], observed[f"{camera}_depth"][..., 0])
    env.close()


def test_the_envs_depth_noise_is_the_robots(make_robot):
    """``--env.depth_noise`` gives lerobot-eval the noisy depth the robot gives lerobot-rollout
    under ``--robot.depth_noise``, draw for draw, for the same seed; other seeds, other noise."""
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv

    robot = make_robot(task="close_door", seed=5, cameras=cameras("front", "overhead"), depth_noise="medium")
    robot.connect()
    observed = robot.get_observation()

    def env_depth(noise: str, seed: int) -> dict[str, np.ndarray]:
        env = PandaPointCloudEnv(
            "close_door", cameras=("front", "overhead"), camera_height=SIZE, camera_width=SIZE,
            num_points=16, render_mode=None, depth_images=True, depth_noise=noise,
        )  # fmt: skip
        obs, _ = env.reset(seed=seed)
        env.close()
        return {camera: obs[f"images.{camera}_depth"][0] for camera in ("front", "overhead")}

    noisy, exact, other = env_depth("medium", 5), env_depth("none", 5), env_depth("medium", 6)
    for camera in ("front", "overhead"):
        np.testing.assert_array_equal(noisy[camera], observed[f"{camera}_depth"][..., 0])
        assert (noisy[camera] != exact[camera]).mean() > 0.5  # the noise reached the env's depth
        assert not np.array_equal(noisy[camera], other[camera])
    with pytest.raises(ValueError, match=r"Unknown depth noise level 'loud'.*'medium'"):
        PandaPointCloudEnv("close_door", cameras=("front",), num_points=16, depth_noise="loud")


# ---------------------------------------------------------------------- calibration


def test_true_calibration_rebuilds_the_envs_world_frame_cloud(make_robot, tmp_path):
    from lerobot_pointflowmatch.calibration.calibration_file import load_calibration
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv
    from lerobot_pointflowmatch.geometry.pointcloud import depth_to_points

    names = ("front", "left_shoulder", "right_shoulder", "overhead")
    path = tmp_path / "calibration.json"
    robot = make_robot(
        task="open_drawer", cameras=cameras(*names, size=48) | cameras("wrist"), camera_calibration_path=path
    )
    robot.connect()
    calibration = load_calibration(path)
    assert calibration.frame == "base" and list(calibration.cameras) == list(
        names
    )  # the moving wrist is left out
    assert calibration.method["left_out"] == ["wrist"]
    observation = robot.get_observation()
    clouds = []
    for name in names:
        camera = calibration.cameras[name]
        depth = torch.from_numpy(
            observation[f"{name}_depth"][..., 0].astype(np.float32) * camera.depth_unit_m
        )
        points, valid = depth_to_points(
            depth[None, None],
            torch.tensor(camera.intrinsics, dtype=torch.float32)[None],
            torch.tensor(camera.cam_to_frame, dtype=torch.float32)[None],
        )
        clouds.append(points[valid])
    ours = torch.cat(clouds)

    env = PandaPointCloudEnv(
        "open_drawer", cameras=names, camera_height=48, camera_width=48, num_points=512, render_mode=None
    )
    env.reset(seed=0)
    theirs = torch.from_numpy(env.point_cloud())
    env.close()
    gaps = torch.cdist(theirs, ours).amin(-1)  # each env point's nearest back-projected pixel
    assert float(gaps.max()) < 0.001, f"{float(gaps.max()) * 1000:.2f} mm"


# ---------------------------------------------------------------------- teleoperator


def test_the_teleoperator_finds_the_connected_robot_by_id(make_robot):
    teleop = expert()
    with pytest.raises(LookupError, match="No simulated robot is connected"):
        teleop.get_action()
    first, second = make_robot(id="a"), make_robot(id="b")
    first.connect()
    assert set(teleop.get_action()) == set(EE_NAMES)
    second.connect()
    with pytest.raises(LookupError, match="--teleop.robot_id"):
        teleop.get_action()
    assert set(expert(robot_id="b").get_action()) == set(EE_NAMES)
    with pytest.raises(LookupError, match="'c'"):
        expert(robot_id="c").get_action()
    twin = make_robot(id="a")
    with pytest.raises(ValueError, match="already connected"):
        twin.connect()


def test_the_expert_follows_pfm_records_expert(make_robot):
    """The teleoperator's actions are the env's ``expert_action()`` on the same scene."""
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv

    robot = make_robot(task="unplug_charger")
    robot.connect()
    teleop = expert()
    env = PandaPointCloudEnv("unplug_charger", cameras=("front",), num_points=16, render_mode=None)
    env.reset(seed=0)
    for _ in range(5):
        ours = teleop.get_action()
        theirs = env.expert_action()
        np.testing.assert_allclose([ours[n] for n in EE_NAMES], theirs, atol=1e-6)
        robot.send_action(ours)
        env.step(theirs)
    env.close()


# ---------------------------------------------------------------------- LeRobot's sim-robot checks


def test_lerobot_admits_a_depth_checkpoint_and_refuses_a_cloud_one(make_robot):
    """``lerobot-rollout``'s checks of a sim robot: the control rate, and the checkpoint against
    the descriptor through the env processors of ``robot.config.env``."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.envs import make_env_pre_post_processors, validate_checkpoint
    from lerobot.robots.utils import check_control_rate
    from policy_helpers import tiny_config

    robot = make_robot(cameras=cameras("front"))
    check_control_rate(robot, 10, "--fps")
    with pytest.raises(ValueError, match="--fps=10"):
        check_control_rate(robot, 30, "--fps")

    config = tiny_config()
    pre, post = make_env_pre_post_processors(robot.config.env, config)
    depth_policy = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.images.front_depth": PolicyFeature(FeatureType.VISUAL, (1, SIZE, SIZE)),
    }
    config.input_features = depth_policy
    validate_checkpoint(robot.descriptor, config, {}, env_preprocessor=pre, env_postprocessor=post)
    config.input_features = {
        **depth_policy,
        "observation.pointcloud": PolicyFeature(FeatureType.STATE, (64, 3)),
    }
    with pytest.raises(ValueError, match="observation.pointcloud"):
        validate_checkpoint(robot.descriptor, config, {}, env_preprocessor=pre, env_postprocessor=post)


def test_lerobots_sim_robot_on_the_panda_env_is_refused_naming_ours(monkeypatch):
    from lerobot_pointflowmatch.envs.panda.configs import PandaPointCloudEnvConfig

    monkeypatch.setattr(
        sys, "argv", ["lerobot-rollout", "--robot.type=sim", "--robot.env.type=panda_pointcloud"]
    )
    with pytest.raises(ConfigError, match="--robot.type=pfm_sim_panda"):
        PandaPointCloudEnvConfig()
    monkeypatch.setattr(sys, "argv", ["lerobot-eval", "--env.type=panda_pointcloud"])
    PandaPointCloudEnvConfig()


def test_lerobots_remote_rollout_cannot_declare_the_depth_images_yet(make_robot):
    """Why ``lerobot-rollout --inference.type=remote`` does not run a depth-camera policy: the
    remote client declares each observation it sends from the robot's dataset features
    (``build_remote_rollout_context``), and LeRobot 0.7.1 makes every camera feature an RGB
    ``FeatureSpec`` (uint8, 3 channels), while its protocol has no uint16 at all. This fails when a
    LeRobot release lifts that: then the remote path (docs/real_robot.md, "Inference modes")
    can be supported and this test replaced by a rollout."""
    from lerobot.rollout.context import _feature_spec
    from lerobot.utils.feature_spec import FeatureSpec
    from lerobot.utils.feature_utils import hw_to_dataset_features

    robot = make_robot(cameras=cameras("front"))
    features = hw_to_dataset_features(robot.observation_features, "observation")
    depth = features["observation.images.front_depth"]
    robot.connect()
    assert robot.get_observation()["front_depth"].dtype == np.uint16
    with pytest.raises(ValueError, match="RGB features need HWC uint8 with three channels"):
        _feature_spec("observation.images.front_depth", depth, "depth")
    with pytest.raises(ValueError, match="unsupported dtype 'uint16'"):
        FeatureSpec("observation.images.front_depth", (SIZE, SIZE, 1), "uint16", semantics="depth")
