"""The LeRobot-line differences in lerobot_pointflowmatch/compat.py hold for the installed line."""

from __future__ import annotations

import draccus
import pytest

import lerobot_pointflowmatch  # noqa: F401  (registers the policy and env types)
from lerobot_pointflowmatch import compat


def test_the_line_is_the_installed_lerobot():
    import lerobot

    assert compat.LINE in ("0.4", "0.6", "0.7")
    assert lerobot.__version__.startswith(compat.LINE)


@pytest.mark.parametrize("eval_freq", [None, 0, 5])
def test_train_flags_are_lerobot_trains_own(eval_freq):
    """What lerobot-train parses: tracking off, and the periodic evaluation's frequency."""
    from lerobot.configs.train import TrainPipelineConfig

    args = ["--policy.type=pointflowmatch", "--dataset.repo_id=local/x", *compat.train_cli_flags(eval_freq)]
    config = draccus.parse(TrainPipelineConfig, args=args)
    tracking = config.trackio if compat.LINE == "0.7" else config.wandb
    assert tracking.enable is False
    if eval_freq is not None:
        frequency = config.eval_freq if compat.LINE == "0.4" else config.env_eval_freq
        assert frequency == eval_freq


def test_the_env_config_describes_the_simulator_for_lerobot_0_7():
    from lerobot.envs.configs import EnvConfig

    from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings

    env = EnvConfig.get_choice_class("panda_pointcloud")(task="open_box", cloud=CloudSettings(num_points=32))
    settings = env.sim_settings()
    assert settings["control_mode"] == "eef_pose" and len(settings["action_names"]) == 10
    assert settings["kwargs"]["gym_id"] == env.gym_id
    assert settings["kwargs"]["gym_kwargs"]["cloud_key"] == compat.ENV_CLOUD_KEY
    assert env.features_map[compat.ENV_CLOUD_KEY] == "observation.pointcloud"
    if compat.LINE == "0.7":  # LeRobot's own check of the settings
        from lerobot.sim import SimSettings
        from lerobot.sim.config import SimConfig

        SimConfig.resolve(SimSettings(**settings), "open_box")
