"""The env configs refuse, while LeRobot parses the command line, clouds that the pretrained
policy of ``--policy.path`` cannot take (tests/cli/test_cli_errors.py runs lerobot-eval)."""

from __future__ import annotations

import json
import sys

import pytest

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings
from lerobot_pointflowmatch.envs.metaworld.configs import MetaWorldPointCloudEnvConfig
from lerobot_pointflowmatch.envs.panda.configs import PandaPointCloudEnvConfig
from lerobot_pointflowmatch.errors import ConfigError


@pytest.fixture
def checkpoint(tmp_path, monkeypatch):
    """Write a checkpoint's config.json and put it on the command line as ``--policy.path``."""

    def write(shape: tuple[int, int] | None, num_points: int | None = None):
        cloud = {"observation.pointcloud": {"type": "STATE", "shape": list(shape or ())}}
        features = {} if shape is None else cloud
        config = {"type": "pointflowmatch", "input_features": features, "cloud": {"num_points": num_points}}
        (tmp_path / "config.json").write_text(json.dumps(config))
        monkeypatch.setattr(sys, "argv", ["lerobot-eval", f"--policy.path={tmp_path}", "--env.type=x"])
        return tmp_path

    return write


def test_a_cloud_of_another_size_names_the_flag(checkpoint):
    path = checkpoint((64, 3))
    with pytest.raises(ConfigError) as caught:
        PandaPointCloudEnvConfig(task="close_door")
    assert str(caught.value) == (
        f"The policy at {path} takes clouds of shape (64, 3) and this env makes (256, 3): "
        "set --env.cloud.num_points=64."
    )
    with pytest.raises(ConfigError, match="makes \\(512, 3\\): set --env.cloud.num_points=64"):
        MetaWorldPointCloudEnvConfig()


def test_the_clouds_the_policy_takes_pass(checkpoint):
    checkpoint((64, 3))
    PandaPointCloudEnvConfig(task="close_door", cloud=CloudSettings(num_points=64))
    checkpoint((256, 6))
    with pytest.raises(ConfigError, match="set --env.cloud.use_color=true\\.$"):
        PandaPointCloudEnvConfig(task="close_door")
    checkpoint(None)  # no cloud among its inputs (an image policy): nothing to check
    PandaPointCloudEnvConfig(task="close_door")


def test_a_policy_that_samples_its_clouds_takes_any_size_where_lerobot_admits_it(checkpoint):
    checkpoint((1024, 3), num_points=256)
    if compat.LINE == "0.7":  # lerobot-eval admits a checkpoint on the exact shapes it declares
        with pytest.raises(ConfigError, match="set --env.cloud.num_points=1024"):
            PandaPointCloudEnvConfig(task="close_door")
    else:
        PandaPointCloudEnvConfig(task="close_door")


def test_without_a_readable_policy_path_nothing_is_checked(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["pytest"])
    PandaPointCloudEnvConfig(task="close_door")
    monkeypatch.setattr(sys, "argv", ["lerobot-eval", f"--policy.path={tmp_path / 'missing'}"])
    PandaPointCloudEnvConfig(task="close_door")  # not a Hub repository id either: LeRobot says so
