"""Adding an objective is its module and one registration: a fake one, defined here alone,
is picked by the policy config and its CLI, trains and samples, and is listed in the docs table."""

from __future__ import annotations

from dataclasses import dataclass

import draccus
import pytest
import torch
from policy_helpers import build, episode_samples, tiny_config, train

from lerobot_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.flows import FlowObjective, ObjectiveConfig, objective_configs, objectives_table


@dataclass
class RegressionConfig(ObjectiveConfig):
    """Plain regression of the clean chunk from the condition (no noise, one step)."""

    scale: float = 1.0

    def problems(self) -> list[str]:
        return [] if self.scale > 0 else [f"objective.scale={self.scale} must be > 0."]

    @property
    def objective_class(self) -> type[Regression]:
        return Regression


class Regression(FlowObjective):
    """Uses FlowObjective's constructor (config, layout)."""

    def loss(self, net, actions, cond):
        zeros = torch.zeros_like(actions)
        return (net(zeros, torch.zeros(actions.shape[0]), cond) * self.config.scale - actions) ** 2

    def draw(self, net, cond, request):
        zeros = torch.zeros((request.batch, request.horizon, self.action_layout.dim), dtype=cond.dtype)
        return net(zeros, torch.zeros(cond.shape[0]), cond) * self.config.scale


@pytest.fixture
def registered():
    ObjectiveConfig.register_subclass("test_regression")(RegressionConfig)
    yield "test_regression"
    ObjectiveConfig._choice_registry.pop("test_regression")  # draccus' registry of the choices


def test_a_new_objective_needs_no_edit_elsewhere(registered):
    assert registered in objective_configs()
    assert f"`{registered}` | Plain regression of the clean chunk" in objectives_table()

    parsed = draccus.parse(
        PointFlowMatchConfig, args=[f"--objective.type={registered}", "--objective.scale=2.0"]
    )
    assert isinstance(parsed.objective, RegressionConfig) and parsed.objective.scale == 2.0
    with pytest.raises(ConfigError, match="objective.scale=-1 must be > 0"):
        PointFlowMatchConfig(objective=RegressionConfig(scale=-1))

    config = tiny_config(objective=registered)
    samples = episode_samples(range(2), config)
    policy, pre, post = build(config, samples)
    keys = ("observation.state", "observation.pointcloud", "action")
    processed = pre({k: samples[k] for k in keys})
    batches = {k: processed[k] for k in keys}
    losses = train(policy, batches, steps=30, batch_size=16)
    assert losses[-1] < losses[0]  # it learns
    obs = {k: samples[k][:2, -1] for k in ("observation.state", "observation.pointcloud")}
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (2, 10) and bool(torch.isfinite(action).all())


def test_the_readme_table_is_the_registrys():
    """README's objectives table is objectives_table() (regenerate it from there)."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    start = readme.index("<!-- objectives table:")
    body = readme[readme.index("\n", start) + 1 : readme.index("<!-- end of objectives table -->")]
    assert body.strip() == objectives_table()
