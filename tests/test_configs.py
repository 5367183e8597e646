"""The preset files in configs/ stay in step with the code and with the paper."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from lerobot_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.flows import objective_configs
from lerobot_pointflowmatch.geometry.layout import EE_NAMES, ActionLayout

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def policy_kwargs(name: str) -> dict:
    section = json.loads((CONFIGS / f"{name}.json").read_text())["policy"]
    assert section.pop("type") == "pointflowmatch"
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in section.items()}
    objective = dict(kwargs.pop("objective"))
    kwargs["objective"] = objective_configs()[objective.pop("type")](**objective)
    return kwargs


def test_cpu_preset_is_the_default_config():
    """The dataclass defaults are documented as the CPU preset: every field the file sets
    must equal the default, so a user gets the same policy with or without the file."""
    defaults = PointFlowMatchConfig()
    for key, value in policy_kwargs("cpu").items():
        if key in ("device", "push_to_hub"):
            continue
        assert getattr(defaults, key) == value, (
            f"configs/cpu.json sets {key}={value}, default is {getattr(defaults, key)}"
        )


def test_paper_preset_has_the_papers_numbers():
    config = PointFlowMatchConfig(**policy_kwargs("paper"))
    run = json.loads((CONFIGS / "paper.json").read_text())
    assert config.down_dims == (256, 512, 1024)
    assert config.horizon == 32 and config.n_obs_steps == 2 and config.n_action_steps == 1
    assert config.num_inference_steps == 50 and config.optimizer_lr == pytest.approx(3e-5)
    assert config.frame_stride == 3 and run["batch_size"] == 128
    assert config.objective.type == "cfm" and config.objective.prediction_type == "velocity"  # the paper's
    # The layout comes from the dataset's action names; its default weights are the paper's 10 : 10 : 1.
    assert config.action_layout == ""
    weights = ActionLayout.from_names(EE_NAMES).weights()
    torch.testing.assert_close(weights / weights[0], torch.tensor([1.0] * 9 + [0.1]))


@pytest.mark.parametrize("name", ["cpu", "paper", "metaworld"])
def test_presets_name_only_real_fields(name):
    fields = {f.name for f in dataclasses.fields(PointFlowMatchConfig)}
    unknown = set(policy_kwargs(name)) - fields
    assert not unknown, f"configs/{name}.json has unknown policy fields {unknown}"


TASK_CONFIGS = sorted((CONFIGS / "tasks").glob("*.json"))


def test_every_task_has_a_config_per_preset():
    from lerobot_pointflowmatch.envs.panda.tasks import TASKS

    names = {p.stem for p in TASK_CONFIGS}
    assert names == {f"{task}_{preset}" for task in TASKS for preset in ("cpu", "paper")}


@pytest.mark.parametrize("path", TASK_CONFIGS, ids=lambda p: p.stem)
def test_task_configs_load_in_lerobot_train_and_follow_their_preset(path):
    """What `lerobot-train --config_path=configs/tasks/<task>_<preset>.json` parses, and that the
    generated file has not drifted from the preset (regenerate with configs/make_task_configs.py)."""
    import draccus
    from lerobot.configs.train import TrainPipelineConfig

    import lerobot_pointflowmatch  # noqa: F401  (registers the policy and env types)

    task, preset = path.stem.rsplit("_", 1)
    config = draccus.parse(TrainPipelineConfig, str(path), args=[])
    config.validate()
    assert isinstance(config.policy, PointFlowMatchConfig)
    assert config.env.type == "panda_pointcloud" and config.env.task == task
    assert config.dataset.repo_id == f"local/pfm_{task}" and config.dataset.root == f"data/{task}"
    expected = json.loads((CONFIGS / f"{preset}.json").read_text())["policy"]
    written = json.loads(path.read_text())["policy"]
    differing = {k for k in expected if written.get(k) != expected[k]}
    assert differing <= {"frame_stride"}, f"{path.name} drifted from {preset}.json in {differing}"
    assert written["device"] == ("cpu" if preset == "cpu" else "cuda")
