"""``--env.type=metaworld_pointcloud``: the EnvConfig, the task names and the gym ids, which the
plugin registers without Meta-World installed (these tests run on every LeRobot line; the
one that makes an env skips where Meta-World is missing)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass

import draccus
import gymnasium as gym
import numpy as np
import pytest
from draccus.utils import DecodingError
from lerobot.envs.configs import EnvConfig

import lerobot_pointflowmatch  # noqa: F401  (registers the env configs and gym ids)
from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs.metaworld import defaults
from lerobot_pointflowmatch.envs.metaworld.compat import metaworld_installed
from lerobot_pointflowmatch.envs.metaworld.configs import MetaWorldPointCloudEnvConfig
from lerobot_pointflowmatch.envs.metaworld.defaults import MetaWorldCloudSettings
from lerobot_pointflowmatch.envs.metaworld.registration import gym_id
from lerobot_pointflowmatch.envs.metaworld.tasks import TASKS, canonical_task, expert_class_name
from lerobot_pointflowmatch.errors import ConfigError

HAS_METAWORLD = metaworld_installed()


@dataclass
class _Cli:
    env: EnvConfig


def parse(*args: str) -> EnvConfig:
    """The env config as lerobot-eval / lerobot-train parse ``--env.*`` flags."""
    return draccus.parse(_Cli, args=["--env.type=metaworld_pointcloud", *args]).env


def test_fifty_tasks_with_or_without_the_version():
    assert len(TASKS) == len(set(TASKS)) == 50 and all(t.endswith("-v3") for t in TASKS)
    assert canonical_task("drawer-open") == canonical_task("drawer-open-v3") == "drawer-open-v3"
    assert expert_class_name("peg-insert-side") == "SawyerPegInsertionSideV3Policy"
    assert expert_class_name("button-press-topdown-v3") == "SawyerButtonPressTopdownV3Policy"
    for bad in ("fold-laundry", "drawer-open-v2", "drawer_open"):
        with pytest.raises(ValueError, match="Unknown Meta-World task.*'assembly-v3'"):
            canonical_task(bad)


def test_every_task_has_a_gym_id():
    for task in TASKS:
        assert gym_id(task) == f"lerobot_pointflowmatch/MetaWorld-{task}" and gym_id(task) in gym.registry
    assert gym_id("push") == gym_id("push-v3")


def test_flags_parse_into_the_config_with_dp3s_defaults():
    """``--env.cloud.num_points=256`` changes that field only: the other cloud fields keep the
    Meta-World defaults (a plain CloudSettings would bring back the Panda's four cameras)."""
    config = parse("--env.task=push", "--env.cloud.num_points=256")
    assert isinstance(config, MetaWorldPointCloudEnvConfig) and config.type == "metaworld_pointcloud"
    assert config.task == "push-v3" and config.episode_length == 200 and config.fps == 80
    assert config.cloud == MetaWorldCloudSettings(num_points=256)
    assert config.cloud.cameras == ("corner2",) and config.cloud.sampling == "fps"
    assert config.cloud.table_clearance is None and config.cloud.camera_size == (128, 128)
    assert parse().cloud.num_points == 512
    features = config.features
    assert features["action"].shape == (4,) and features["agent_pos"].shape == (9,)
    assert features[compat.ENV_CLOUD_KEY].shape == (256, 3)
    assert config.features_map == {
        "action": "action",
        "agent_pos": "observation.state",
        compat.ENV_CLOUD_KEY: "observation.pointcloud",
    }
    kwargs = config.gym_kwargs
    assert kwargs["cloud"]["num_points"] == 256 and kwargs["episode_steps"] == 200
    assert kwargs["cloud_key"] == compat.ENV_CLOUD_KEY
    assert kwargs["video_in_observation"] is compat.VIDEO_FROM_OBSERVATION
    colour = parse("--env.cloud.use_color=true", "--env.cloud.cameras=[corner2,corner3]")
    assert colour.features[compat.ENV_CLOUD_KEY].shape == (512, 6)
    assert colour.cloud.cameras == ("corner2", "corner3")


def test_the_cloud_flags_of_the_settings_rebuild_them():
    """What a recorder prints for lerobot-eval (CloudSettings.cli_flags) parses back."""
    cloud = MetaWorldCloudSettings(num_points=128, voxel_size=0.01, table_clearance=0.02, sampling="random")
    assert parse(*cloud.cli_flags()).cloud == cloud


@pytest.mark.parametrize(
    "flag, message",
    [
        ("--env.task=fold-laundry", "Unknown Meta-World task 'fold-laundry'"),
        ("--env.episode_length=0", "episode_length must be >= 1"),
        ("--env.cloud.num_points=0", "num_points must be >= 1"),
    ],
)
def test_bad_flags_are_refused_by_name(flag, message):
    """The config's own ConfigError is quoted in draccus' parsing error, whose message LeRobot's
    CLIs print (a ValueError's would be replaced by "Couldn't instantiate class ...")."""
    with pytest.raises(DecodingError) as caught:
        parse(flag)
    assert message in str(caught.value).splitlines()[-1], str(caught.value)
    with pytest.raises(ConfigError, match="Unknown Meta-World task"):
        MetaWorldPointCloudEnvConfig(task="drawer")


def test_the_config_describes_the_simulator_for_lerobot_0_7():
    config = parse("--env.task=drawer-open", "--env.cloud.num_points=64")
    settings = config.sim_settings()
    assert settings["type"] == "gym" and settings["control_mode"] == "delta"
    assert settings["state_names"] == defaults.STATE_NAMES and len(settings["state_names"]) == 9
    assert settings["action_names"] == ("dx", "dy", "dz", "gripper")
    assert settings["kwargs"]["gym_id"] == "lerobot_pointflowmatch/MetaWorld-drawer-open-v3"
    assert settings["robot_type"] == "sawyer"
    if compat.LINE == "0.7":  # LeRobot's own check of the settings
        from lerobot.sim import SimSettings
        from lerobot.sim.config import SimConfig

        resolved = SimConfig.resolve(SimSettings(**settings), config.task)
        assert resolved.semantics == "metaworld_pointcloud-delta-v1"


def test_the_config_and_gym_ids_load_no_metaworld_and_a_missing_one_is_named():
    """The plugin registers both on import; only making an env loads Meta-World, and without it
    that names the install extra (a fresh interpreter, so nothing else has imported them)."""
    code = (
        "import sys, lerobot_policy_pointflowmatch\n"
        "import gymnasium as gym\n"
        "from lerobot_pointflowmatch.envs.metaworld.configs import MetaWorldPointCloudEnvConfig\n"
        "MetaWorldPointCloudEnvConfig(task='push').gym_kwargs\n"
        "print('metaworld' in sys.modules, 'mujoco' in sys.modules)\n"
        "sys.modules['metaworld'] = None  # as if it were not installed\n"
        "try:\n"
        "    gym.make('lerobot_pointflowmatch/MetaWorld-push-v3')\n"
        "except ImportError as error:\n"
        "    print(error)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded, error = result.stdout.strip().splitlines()[-2:]
    assert loaded == "False False"
    assert 'pip install -e ".[metaworld]"' in error


@pytest.mark.skipif(not HAS_METAWORLD, reason="Meta-World is not installed (the [metaworld] extra)")
def test_the_config_builds_the_env_through_gym_make():
    config = parse("--env.task=drawer-open", "--env.cloud.num_points=128", "--env.episode_length=2")
    env = gym.make(config.gym_id, disable_env_checker=True, **config.gym_kwargs)
    try:
        obs, info = env.reset(seed=0)
        assert obs[compat.ENV_CLOUD_KEY].shape == (128, 3) and obs["agent_pos"].shape == (9,)
        assert ("pixels" in obs) is compat.VIDEO_FROM_OBSERVATION and info["is_success"] is False
        for _ in range(2):
            obs, _, terminated, truncated, _ = env.step(np.zeros(4, dtype=np.float32))
        assert truncated and not terminated
        assert env.unwrapped.task_description == "Pull the drawer open."
    finally:
        env.close()


@pytest.mark.skipif(not HAS_METAWORLD, reason="Meta-World is not installed (the [metaworld] extra)")
def test_lerobots_make_env_builds_vector_envs_of_it():
    """The path lerobot-eval and lerobot-train's periodic evaluation take: LeRobot's make_env,
    its observation conversion and its episode limit."""
    from lerobot.envs.factory import make_env

    config = parse("--env.task=push", "--env.cloud.num_points=64", "--env.episode_length=3")
    envs = make_env(config, n_envs=1, use_async_envs=False)
    vector_env = envs[next(iter(envs))][0]
    try:
        assert vector_env.call("_max_episode_steps")[0] == 3
        obs, _ = vector_env.reset(seed=[5])
        if compat.LINE == "0.7":  # 0.7 converts to LeRobot keys itself
            assert obs["observation.pointcloud"].shape == (1, 64, 3)
            assert obs["observation.state"].shape == (1, 9)
        else:
            assert obs[compat.ENV_CLOUD_KEY].shape == (1, 64, 3) and obs["agent_pos"].shape == (1, 9)
        truncated = np.array([False])
        for _ in range(3):
            _, _, terminated, truncated, _ = vector_env.step(np.zeros((1, 4), dtype=np.float32))
        assert truncated.all() and not terminated.any()
    finally:
        vector_env.close()


@pytest.mark.skipif(HAS_METAWORLD, reason="needs a Python where Meta-World is not installed")
def test_a_folder_named_metaworld_is_not_taken_for_the_package(tmp_path):
    """Without Meta-World, a ``metaworld`` folder on sys.path imports as an empty namespace
    package (this test folder is one, once pytest puts tests/envs on the path)."""
    (tmp_path / "metaworld").mkdir()
    code = (
        "import gymnasium as gym, lerobot_pointflowmatch\n"
        "from lerobot_pointflowmatch.envs.metaworld.compat import metaworld_installed\n"
        "print(metaworld_installed())\n"
        "try:\n"
        "    gym.make('lerobot_pointflowmatch/MetaWorld-push-v3')\n"
        "except ImportError as error:\n"
        "    print(error)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    installed, error = result.stdout.strip().splitlines()[-2:]
    assert installed == "False" and 'pip install -e ".[metaworld]"' in error and "only the folder" in error


def test_the_benchmark_tasks_carry_dp3s_published_table():
    from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS, PUBLISHED, TASKS

    assert len(BENCHMARK_TASKS) == 12 and set(BENCHMARK_TASKS) <= set(TASKS)
    groups = [PUBLISHED[t][0] for t in BENCHMARK_TASKS]
    assert groups.count("easy") == 5 and groups.count("very hard") == 2
    # DP3's appendix table: the means over these 12 tasks (shared/design/metaworld-facts.md).
    dp3 = sum(PUBLISHED[t][1][0] for t in BENCHMARK_TASKS) / 12
    diffusion = sum(PUBLISHED[t][2][0] for t in BENCHMARK_TASKS) / 12
    assert round(dp3, 1) == 85.4 and round(diffusion, 1) == 49.4
