"""The gymnasium environment: spaces, determinism, the cloud, registration, bad actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from geometry_helpers import depth_to_world_points
from gymnasium.utils.env_checker import check_env

import lerobot_pointflowmatch  # noqa: F401  (registers the gym ids and the EnvConfig)
from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs.cloud_settings import TABLE_CLEARANCE
from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv
from lerobot_pointflowmatch.envs.panda.registration import gym_id
from lerobot_pointflowmatch.envs.panda.tasks import TASKS, make_task
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.geometry import pointcloud as pc

TASK = "close_door"


@pytest.fixture(scope="module")
def env():
    env = PandaPointCloudEnv(TASK, num_points=256)
    yield env
    env.close()


def test_every_task_is_registered_under_its_name():
    for name in TASKS:
        assert make_task(name).info.name == name
        assert gym_id(name) in gym.registry


def test_gymnasium_env_checker_passes(env):
    check_env(env, skip_render_check=False)


def test_observation_layout_and_workspace(env):
    obs, info = env.reset(seed=0)
    assert info["is_success"] is False
    assert obs["agent_pos"].shape == (10,) and obs["agent_pos"].dtype == np.float32
    cloud = obs["pointcloud"]
    assert cloud.shape == (256, 3) and cloud.dtype == np.float32 and np.isfinite(cloud).all()
    ws = env.sim.task.info.workspace
    assert (cloud >= np.array(ws.low) - 1e-6).all() and (cloud <= np.array(ws.high) + 1e-6).all()
    assert len(np.unique(cloud, axis=0)) > 200  # a real sample, not repeated rows


def scene_state(env) -> np.ndarray:
    """Joint state and the (randomized) poses of every body, flattened."""
    model, data = env.sim.model, env.sim.data
    return np.concatenate([data.qpos, model.body_pos.ravel(), model.body_quat.ravel()])


def test_same_seed_same_scene_and_first_observation(env):
    first, _ = env.reset(seed=7)
    state = scene_state(env)
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(scene_state(env), state)
    np.testing.assert_array_equal(first["pointcloud"], again["pointcloud"])
    np.testing.assert_array_equal(first["agent_pos"], again["agent_pos"])
    other, _ = env.reset(seed=8)
    assert not np.array_equal(scene_state(env), state)
    assert not np.array_equal(other["pointcloud"], first["pointcloud"])


def test_torch_cloud_matches_the_reference_reprojection(env):
    """The batched torch back-projection agrees with the numpy reference that the rendering
    tests check against the scene's exact geometry."""
    env.reset(seed=1)
    frames = env._depth_renderer.render(env.sim.data)
    depth = torch.from_numpy(np.stack([frames[c].depth for c in env.cameras]))[None]
    ext = torch.from_numpy(np.stack([frames[c].T_world_cam for c in env.cameras])).float()
    points, valid = pc.depth_to_points(depth, env._intrinsics, ext)
    reference = np.concatenate(
        [depth_to_world_points(frames[c].depth, frames[c].K, frames[c].T_world_cam) for c in env.cameras]
    )
    ours = points[0][valid[0]].numpy()
    assert ours.shape == reference.shape
    np.testing.assert_allclose(ours, reference, atol=2e-5)


def test_the_cloud_leaves_out_the_table(env):
    """By default no point lies on the table top; with ``table_clearance=None`` most do (the
    table fills the cameras' views), and a bad clearance is refused by name."""
    top = env.sim.scene.table_top_z
    obs, _ = env.reset(seed=0)
    assert obs["pointcloud"][:, 2].min() > top + TABLE_CLEARANCE - 1e-6
    assert env.observation_space["pointcloud"].low[:, 2].min() >= top + TABLE_CLEARANCE - 1e-6
    with_table = PandaPointCloudEnv(TASK, num_points=256, table_clearance=None)
    try:
        cloud = with_table.reset(seed=0)[0]["pointcloud"]
        assert (cloud[:, 2] < top + TABLE_CLEARANCE).mean() > 0.5
    finally:
        with_table.close()
    with pytest.raises(ConfigError, match="table_clearance"):
        PandaPointCloudEnv(TASK, num_points=16, table_clearance=-0.01)


def test_colour_channels(env):
    color_env = PandaPointCloudEnv(TASK, num_points=128, use_color=True)
    try:
        obs, _ = color_env.reset(seed=0)
        cloud = obs["pointcloud"]
        assert cloud.shape == (128, 6)
        assert (cloud[:, 3:] >= 0).all() and (cloud[:, 3:] <= 1).all() and cloud[:, 3:].std() > 0.01
    finally:
        color_env.close()


def test_bad_actions_raise(env):
    env.reset(seed=0)
    action = env.sim.agent_pos().copy()
    action[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(action)
    for shape in ((7,), (2, 5), (10, 1, 1)):  # (2, 5) has 10 values, but is no action
        with pytest.raises(ValueError, match=r"action must be \(10,\).*got shape"):
            env.step(np.zeros(shape))


def test_holding_the_start_pose_keeps_the_robot_still(env):
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs2, reward, terminated, truncated, info = env.step(obs["agent_pos"])
    assert np.abs(obs2["agent_pos"][:3] - obs["agent_pos"][:3]).max() < 2e-3
    assert reward == 0.0 and not terminated and info["is_success"] is False


def test_registered_id_makes_a_time_limited_env():
    env = gym.make(gym_id(TASK), num_points=64, episode_steps=3)
    try:
        obs, _ = env.reset(seed=0)
        truncated = False
        for _ in range(3):
            obs, _, terminated, truncated, _ = env.step(obs["agent_pos"])
        assert truncated and not terminated
        frame = env.render()  # the video camera's view, at the video size
        assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
        assert env.metadata["render_fps"] == 10 and isinstance(env.metadata["render_fps"], int)
    finally:
        env.close()


def test_video_frames_in_the_observation_come_first():
    """LeRobot 0.7 records its videos from the first RGB observation: the video camera's."""
    env = PandaPointCloudEnv(
        TASK, cameras=("front",), num_points=32, image_cameras=("front",), image_size=(32, 32),
        video_size=(48, 64), video_in_observation=True, cloud_key="environment_state",
    )  # fmt: skip
    try:
        obs, _ = env.reset(seed=0)
        assert list(obs["pixels"]) == [env.video_camera, "front"]
        assert obs["pixels"][env.video_camera].shape == (48, 64, 3)
        np.testing.assert_array_equal(obs["pixels"][env.video_camera], env.render())
        assert obs["environment_state"].shape == (32, 3) and "pointcloud" not in obs
        assert env.observation_space.contains(obs)
    finally:
        env.close()
    with pytest.raises(ValueError, match="also an image camera"):
        PandaPointCloudEnv(TASK, image_cameras=("overview",), video_in_observation=True)
    with pytest.raises(ValueError, match="whole number"):
        PandaPointCloudEnv(TASK, control_hz=7.5)


def test_video_frames_past_video_episodes_are_black():
    env = PandaPointCloudEnv(
        TASK, cameras=("front",), num_points=32, video_size=(48, 64), video_in_observation=True,
        video_episodes=1,
    )  # fmt: skip
    try:
        first, _ = env.reset(seed=0)
        assert first["pixels"][env.video_camera].max() > 0  # episode 1 is rendered
        for _ in range(2):  # episodes 2 and 3: black, same keys, shape and dtype
            obs, _ = env.reset(seed=0)
            frame = obs["pixels"][env.video_camera]
            assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and not frame.any()
            assert not env.render().any() and env.observation_space.contains(obs)
            np.testing.assert_array_equal(obs["pointcloud"], first["pointcloud"])  # the rest is as before
    finally:
        env.close()
    for bad in (-1, True):
        with pytest.raises(ValueError, match="video_episodes"):
            PandaPointCloudEnv(TASK, video_episodes=bad)


def test_unknown_task_names_the_choices():
    with pytest.raises(ValueError, match="open_drawer"):
        PandaPointCloudEnv("fold_laundry")


def test_unreachable_target_moves_toward_it_without_crashing(env):
    obs, _ = env.reset(seed=0)
    start = obs["agent_pos"][:3].copy()
    far = obs["agent_pos"].copy()
    far[:3] = [2.5, 0.0, 0.9]  # 2.5 m away: beyond the Panda's 0.85 m reach
    for _ in range(10):
        obs, *_ = env.step(far)
    moved = obs["agent_pos"][:3]
    assert np.isfinite(obs["agent_pos"]).all() and np.isfinite(obs["pointcloud"]).all()
    assert moved[0] > start[0] + 0.1  # went as far as it could in that direction


def test_importing_the_plugin_and_pfm_records_parser_does_not_load_mujoco():
    """The package docstring's promise: MuJoCo loads only when an env is made (a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys, lerobot_policy_pointflowmatch\n"
        "from lerobot_pointflowmatch.envs.panda.configs import PandaPointCloudEnvConfig\n"
        "from lerobot_pointflowmatch.scripts import record\n"
        "record.build_parser(); PandaPointCloudEnvConfig()\n"
        "print('mujoco' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip().splitlines()[-1] == "False"


def test_depth_images_are_declared_on_lerobot_07_and_refused_before():
    from lerobot_pointflowmatch.envs.panda.configs import PandaPointCloudEnvConfig

    if compat.LINE != "0.7":
        with pytest.raises(ConfigError, match=r"env.depth_images needs LeRobot 0.7"):
            PandaPointCloudEnvConfig(depth_images=True)
        return
    config = PandaPointCloudEnvConfig(depth_images=True)
    assert config.features["images.front_depth"].shape == (1, 128, 128)
    assert config.features_map["images.overhead_depth"] == "observation.images.overhead_depth"
    assert config.gym_kwargs["depth_images"] is True
    assert "images.front_depth" not in PandaPointCloudEnvConfig().features


def test_env_depth_noise_reaches_the_env_and_an_unknown_level_is_refused():
    from lerobot_pointflowmatch.envs.panda.configs import PandaPointCloudEnvConfig

    assert PandaPointCloudEnvConfig(depth_noise="low").gym_kwargs["depth_noise"] == "low"
    with pytest.raises(
        ConfigError, match=r"env.depth_noise='loud' is unknown; choose one of \['none', 'low'"
    ):
        PandaPointCloudEnvConfig(depth_noise="loud")
