"""configs/metaworld.json, the Meta-World preset: a lerobot-train config whose policy and training
are the Meta-World table's (pfm-benchmark's ``metaworld`` budget reads them from it), loaded as
lerobot-train loads it; and (slow) lerobot-train run on it over demos of the project's recorder.

The clouds' size is the recording's, not a policy field: the preset's policy reads the demos'
clouds as they are (Meta-World's default, DP3's 512 points), and the checkpoint says so in its
input feature.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from lerobot_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.flows import objective_configs

PRESET = Path(__file__).resolve().parents[3] / "configs" / "metaworld.json"
# The metaworld budget's points: its demos' clouds, Meta-World's default (DP3's) cloud.
BUDGET_POINTS = 512
TASK = "drawer-open-v3"
# Set by the harness on each training, or each method's own (the objective): no flag from the preset.
HARNESS_FIELDS = ("type", "device", "push_to_hub", "objective")


def preset() -> dict:
    return json.loads(PRESET.read_text())


def flag_value(text: str):
    """A lerobot-train flag's value as JSON would hold it (``4``, ``[32,64]``, ``true``; else text)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def test_the_preset_holds_real_fields_and_loads_as_lerobot_train_loads_it():
    import draccus
    from lerobot.configs.train import TrainPipelineConfig

    import lerobot_pointflowmatch  # noqa: F401  (registers the policy type)

    policy = preset()["policy"]
    fields = {f.name for f in dataclasses.fields(PointFlowMatchConfig)}
    assert policy.pop("type") == "pointflowmatch"
    assert not set(policy) - fields, f"unknown policy fields {set(policy) - fields}"
    config = draccus.parse(TrainPipelineConfig, str(PRESET), args=["--dataset.repo_id=local/pfm_x"])
    assert isinstance(config.policy, PointFlowMatchConfig)
    assert (config.policy.horizon, config.policy.n_obs_steps, config.policy.n_action_steps) == (4, 2, 3)
    assert config.policy.down_dims == (32, 64, 128) and config.policy.cloud.num_points is None
    assert config.policy.objective.type == "cfm" and config.policy.objective.prediction_type == "sample"
    assert (config.steps, config.batch_size, config.save_freq, config.num_workers) == (3000, 32, 300, 1)


def test_the_metaworld_budget_trains_exactly_as_the_preset_says():
    """Every policy field of the file is on the budget's lerobot-train command with the file's
    value, or absent with the config's default equal to it; so are the training's fields."""
    pytest.importorskip("pfm_benchmark", reason="the benchmark harness (benchmarking/) is not installed")
    from pfm_benchmark.budgets import BUDGETS, METHODS
    from pfm_benchmark.cli import build_parser
    from pfm_benchmark.commands import train_command
    from pfm_benchmark.settings import resolve

    settings = resolve(build_parser().parse_args(["--suite", "metaworld", "--budget", "metaworld"]))
    command = train_command(settings, METHODS["pfm_cfm"], TASK, 0, Path("data"), Path("train"))
    flags = dict(arg[2:].split("=", 1) for arg in command[1:] if arg.startswith("--"))
    run = preset()
    defaults = {f.name: f.default for f in dataclasses.fields(PointFlowMatchConfig)}
    for key, value in run["policy"].items():
        if key in HARNESS_FIELDS:
            continue
        if f"policy.{key}" in flags:
            assert flag_value(flags[f"policy.{key}"]) == value, key
        else:
            default = defaults[key]
            assert (list(default) if isinstance(default, tuple) else default) == value, key
    objective = run["policy"]["objective"]
    assert flags["policy.objective.type"] == objective["type"]
    assert flags["policy.objective.prediction_type"] == objective["prediction_type"]
    cfm_defaults = {f.name: f.default for f in dataclasses.fields(objective_configs()["cfm"])}
    assert all(cfm_defaults[k] == v for k, v in objective.items() if k not in ("type", "prediction_type"))
    for key in ("steps", "batch_size", "save_freq", "log_freq", "num_workers"):
        assert flags[key] == str(run[key]), key
    assert settings.points == BUDGETS["metaworld"].points == BUDGET_POINTS


@pytest.mark.slow
def test_lerobot_train_trains_the_preset_on_recorded_metaworld_demos(tmp_path):
    pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")
    from policy_helpers import run_cli

    from lerobot_pointflowmatch import compat
    from lerobot_pointflowmatch.data.record import record_dataset

    data, out, repo_id = tmp_path / "data", tmp_path / "train", f"local/pfm_{TASK}"
    record_dataset(
        data, TASK, 2, repo_id, env_kwargs={"num_points": BUDGET_POINTS}, progress=False, suite="metaworld"
    )
    run_cli(
        ["lerobot-train", f"--config_path={PRESET}", f"--dataset.repo_id={repo_id}", f"--dataset.root={data}",
         "--steps=2", "--batch_size=2", "--save_freq=2", "--log_freq=1", "--num_workers=0",
         *compat.train_cli_flags(), f"--output_dir={out}"],
        tmp_path,
        env={"OMP_NUM_THREADS": "1"},
    )  # fmt: skip
    saved = out / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((saved / "config.json").read_text())
    policy = preset()["policy"]
    for key in ("horizon", "n_obs_steps", "n_action_steps", "down_dims", "pointnet_point_dims"):
        assert config[key] == policy[key], key
    assert config["objective"]["type"] == "cfm" and config["objective"]["prediction_type"] == "sample"
    assert config["input_features"]["observation.pointcloud"]["shape"] == [BUDGET_POINTS, 3]
    train = json.loads((saved / "train_config.json").read_text())
    assert (train["steps"], train["batch_size"]) == (2, 2)  # the command line over the file
