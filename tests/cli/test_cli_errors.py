"""A setting that our policy or env configs refuse is the last line lerobot-train and lerobot-eval
print, in the config's own words, on every supported LeRobot line.

Each case runs the real CLI of this interpreter's environment with one bad setting and compares
its last non-empty line with the message the same config raises in Python. The errors come
while LeRobot parses the command line, so nothing is trained or evaluated; the CLIs run side by
side, since starting them (importing torch and LeRobot) is all the time they take.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from policy_helpers import build, episode_samples, tiny_config

from lerobot_pointflowmatch import PointFlowMatchConfig, compat
from lerobot_pointflowmatch.cli import console_script
from lerobot_pointflowmatch.envs.metaworld.configs import MetaWorldPointCloudEnvConfig
from lerobot_pointflowmatch.envs.panda.configs import PandaPointCloudEnvConfig
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.flows import CFMConfig, ObjectiveConfig, objective_configs
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig

pytestmark = pytest.mark.slow
TRAIN = ["lerobot-train", "--policy.type=pointflowmatch", "--dataset.repo_id=local/none"]
TRAIN += ["--policy.push_to_hub=false", *compat.train_cli_flags()]
N_POINTS = 64  # the checkpoint's clouds; the Panda env makes 256 by default
UNKNOWN_OBJECTIVE = "velocty"

# name: (flags, the config that refuses them, built in Python)
BAD_POLICY: dict[str, tuple[list[str], Callable[[], object]]] = {
    "horizon": (["--policy.horizon=10"], lambda: PointFlowMatchConfig(horizon=10)),
    "prediction_type": (
        ["--policy.objective.prediction_type=velocty"],
        lambda: PointFlowMatchConfig(objective=CFMConfig(prediction_type="velocty")),
    ),
    "action_layout": (
        ["--policy.action_layout=xyz:3,quat"],
        lambda: PointFlowMatchConfig(action_layout="xyz:3,quat"),
    ),
    "calibration": (
        ["--policy.cloud.calibration=no_such_calibration.json"],
        lambda: PointFlowMatchConfig(
            cloud=PointCloudProcessingConfig(calibration="no_such_calibration.json")
        ),
    ),
}
BAD_ENV: dict[str, tuple[list[str], Callable[[], object]]] = {
    "panda_task": (
        ["--env.type=panda_pointcloud", "--env.task=open_drawr"],
        lambda: PandaPointCloudEnvConfig(task="open_drawr"),
    ),
    "metaworld_task": (
        ["--env.type=metaworld_pointcloud", "--env.task=drawer-opn"],
        lambda: MetaWorldPointCloudEnvConfig(task="drawer-opn"),
    ),
}


def cloud_size_flags(checkpoint: Path) -> list[str]:
    """lerobot-eval of a policy trained on N_POINTS points in an env making its default 256."""
    return [f"--policy.path={checkpoint}", "--env.type=panda_pointcloud", "--env.task=close_door"]


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """The console script ``args[0]``, offline, its stdout and stderr in the order written."""
    env = os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled", "PYTHONUNBUFFERED": "1"}
    return subprocess.run(
        [console_script(args[0]), *args[1:]],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=600,
    )


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> dict[str, tuple[list[str], subprocess.CompletedProcess]]:
    """Every case's command and what it printed: {case: (args, result)}."""
    root = tmp_path_factory.mktemp("cli_errors")
    checkpoint = root / "checkpoint"
    config = tiny_config(n_points=N_POINTS)
    for part in build(config, episode_samples([0], config, N_POINTS)):
        part.save_pretrained(checkpoint)
    config_file = root / "train.json"
    policy = {"type": "pointflowmatch", "push_to_hub": False, "objective": {"type": UNKNOWN_OBJECTIVE}}
    config_file.write_text(json.dumps({"dataset": {"repo_id": "local/none"}, "policy": policy}))
    commands = {
        **{f"train_{name}": [*TRAIN, *flags] for name, (flags, _) in {**BAD_POLICY, **BAD_ENV}.items()},
        **{f"eval_{name}": ["lerobot-eval", *flags] for name, (flags, _) in BAD_ENV.items()},
        "train_objective_type_flag": [*TRAIN, f"--policy.objective.type={UNKNOWN_OBJECTIVE}"],
        "train_objective_type_in_file": ["lerobot-train", f"--config_path={config_file}"],
        "eval_cloud_size": ["lerobot-eval", *cloud_size_flags(checkpoint)],
    }
    with ThreadPoolExecutor(max_workers=3) as pool:
        results = pool.map(lambda args: run(args, root), commands.values())
        return {name: (args, result) for (name, args), result in zip(commands.items(), results, strict=True)}


def last_line(outputs, case: str) -> str:
    """The last non-empty line case ``case`` printed; it must have failed."""
    args, result = outputs[case]
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    assert result.returncode != 0 and lines, f"{' '.join(args)} did not fail:\n{result.stdout[-3000:]}"
    print(f"{case}: {lines[-1]}")  # shown with pytest -rP
    return lines[-1]


def message_of(make: Callable[[], object]) -> str:
    """The one-line ConfigError that building a config in Python raises."""
    with pytest.raises(ConfigError) as caught:
        make()
    message = str(caught.value)
    assert message and "\n" not in message
    return message


@pytest.mark.parametrize("case", [*BAD_POLICY, *BAD_ENV])
def test_lerobot_train_ends_on_the_configs_message(outputs, case):
    make = {**BAD_POLICY, **BAD_ENV}[case][1]
    line = last_line(outputs, f"train_{case}")
    assert message_of(make) in line, line


@pytest.mark.parametrize("case", list(BAD_ENV))
def test_lerobot_eval_ends_on_the_configs_message(outputs, case):
    line = last_line(outputs, f"eval_{case}")
    assert message_of(BAD_ENV[case][1]) in line, line


def test_lerobot_eval_names_the_cloud_size_the_policy_was_trained_on(outputs, monkeypatch):
    args, _ = outputs["eval_cloud_size"]
    monkeypatch.setattr(sys, "argv", args)  # the command line the env config reads --policy.path from
    expected = message_of(lambda: PandaPointCloudEnvConfig(task="close_door"))
    assert f"--env.cloud.num_points={N_POINTS}" in expected
    line = last_line(outputs, "eval_cloud_size")
    assert expected in line, line


def test_an_unknown_objective_in_a_config_file_ends_on_the_configs_message(outputs):
    line = last_line(outputs, "train_objective_type_in_file")
    assert message_of(lambda: ObjectiveConfig.get_choice_class(UNKNOWN_OBJECTIVE)) in line, line


def test_an_unknown_objective_flag_is_refused_by_the_argument_parser(outputs):
    """draccus declares ``--policy.objective.type`` to argparse with the registered names as its
    choices, so argparse refuses an unknown one before any config is built: its line (not our
    words) names the flag, the value and our objectives."""
    line = last_line(outputs, "train_objective_type_flag")
    assert "--policy.objective.type" in line and UNKNOWN_OBJECTIVE in line, line
    assert all(name in line for name in objective_configs()), line
