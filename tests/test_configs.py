"""The preset files in configs/ stay in step with the code and with the paper."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from lerobot_pointflowmatch import PointFlowMatchConfig

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def policy_kwargs(name: str) -> dict:
    section = json.loads((CONFIGS / f"{name}.json").read_text())["policy"]
    assert section.pop("type") == "pointflowmatch"
    return {k: tuple(v) if isinstance(v, list) else v for k, v in section.items()}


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
    assert config.prediction_type == "velocity"  # the paper regresses the velocity
    assert config.loss_weight_xyz == 10 and config.loss_weight_rot6d == 10 and config.loss_weight_gripper == 1


@pytest.mark.parametrize("name", ["cpu", "paper"])
def test_presets_name_only_real_fields(name):
    fields = {f.name for f in dataclasses.fields(PointFlowMatchConfig)}
    unknown = set(policy_kwargs(name)) - fields
    assert not unknown, f"configs/{name}.json has unknown policy fields {unknown}"
