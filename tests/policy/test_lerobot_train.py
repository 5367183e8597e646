"""lerobot-train, as a user runs it, on a dataset the project generates."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import torch
from policy_helpers import run_cli

import lerobot_pointflowmatch  # noqa: F401  (registers the policy type for loading below)
from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.data.synthetic import write_synthetic_dataset

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]
N_POINTS = 64


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "reach"
    write_synthetic_dataset(root, num_episodes=4, n_points=N_POINTS, seed=0)
    return root


def run_train(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return run_cli(["lerobot-train", *args], cwd)


# Each objective under the two parametrizations the benchmark compares: the paper's (CFM and CFM on
# SO(3) predict the velocity, DDIM the noise) and the clean chunk.
PARAMETRIZED = [
    ("cfm", "velocity"),
    ("cfm", "sample"),
    ("ddim", "epsilon"),
    ("ddim", "sample"),
    ("cfm_so3", "velocity"),
    ("cfm_so3", "sample"),
]


@pytest.mark.parametrize("objective, prediction", PARAMETRIZED)
def test_lerobot_train_discovers_trains_and_checkpoints(dataset_root, tmp_path, objective, prediction):
    out = tmp_path / "run"
    run_train(
        [
            "--policy.type=pointflowmatch",
            f"--policy.objective.type={objective}",
            f"--policy.objective.prediction_type={prediction}",
            "--dataset.repo_id=local/pfm_synthetic_reach",
            f"--dataset.root={dataset_root}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.horizon=8",
            "--policy.down_dims=[32,64,128]",
            "--steps=20",
            "--batch_size=4",
            "--save_freq=20",
            "--log_freq=10",
            "--num_workers=0",
            *compat.train_cli_flags(),
            *compat.ema_train_flags(),
            f"--output_dir={out}",
        ],
        cwd=tmp_path,
    )
    model_dir = out / "checkpoints" / "000020" / "pretrained_model"
    files = {p.name for p in model_dir.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json"} <= files
    assert {"policy_preprocessor.json", "policy_postprocessor.json"} <= files
    config = json.loads((model_dir / "config.json").read_text())
    assert (
        config["type"] == "pointflowmatch"
        and config["horizon"] == 8
        and config["objective"]["type"] == objective
        and config["objective"]["prediction_type"] == prediction
    )

    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import PointFlowMatchPolicy

    if compat.POLICY_EMA:
        policy = PointFlowMatchPolicy.from_pretrained(model_dir).eval()
        assert int(policy.ema_num_updates) == 20
    else:  # LeRobot 0.7: lerobot-train's EMA, whose weights act from pretrained_model_ema/
        live = PointFlowMatchPolicy.from_pretrained(model_dir).eval()
        model_dir = compat.inference_model_dir(model_dir.parent)
        assert model_dir.name == "pretrained_model_ema"
        policy = PointFlowMatchPolicy.from_pretrained(model_dir).eval()
        assert policy.ema_model is None and int(policy.ema_num_updates) == 0
        pairs = zip(policy.parameters(), live.parameters(), strict=True)
        assert any(not torch.equal(ema, weight) for ema, weight in pairs)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model_dir))
    if objective == "cfm_so3":
        # lerobot-train built the normalizer with identity statistics on rot6d, and saved them.
        from lerobot.processor import NormalizerProcessorStep

        normalizer = next(step for step in pre.steps if isinstance(step, NormalizerProcessorStep))
        action_stats = {k: torch.as_tensor(v) for k, v in normalizer.stats["action"].items()}
        assert (
            action_stats["min"][3:9].tolist() == [-1.0] * 6 and action_stats["max"][3:9].tolist() == [1.0] * 6
        )
    obs = {"observation.state": torch.zeros(10), "observation.pointcloud": torch.rand(N_POINTS, 3) * 0.3}
    actions = []
    for _ in range(2):
        policy.reset()
        torch.manual_seed(5)
        actions.append(post(policy.select_action(pre(dict(obs)))))
    assert bool(torch.isfinite(actions[0]).all())
    torch.testing.assert_close(actions[0], actions[1], atol=0, rtol=0)

    # Save again and reload: the same actions for the same seed.
    again = tmp_path / "again"
    policy.save_pretrained(again)
    pre.save_pretrained(again)
    post.save_pretrained(again)
    reloaded = PointFlowMatchPolicy.from_pretrained(again).eval()
    pre2, post2 = make_pre_post_processors(reloaded.config, pretrained_path=str(again))
    reloaded.reset()
    torch.manual_seed(5)
    torch.testing.assert_close(post2(reloaded.select_action(pre2(dict(obs)))), actions[0], atol=0, rtol=0)


def test_config_file_preset_with_overrides(dataset_root, tmp_path):
    out = tmp_path / "run"
    run_train(
        [
            f"--config_path={REPO / 'configs' / 'cpu.json'}",
            "--dataset.repo_id=local/pfm_synthetic_reach",
            f"--dataset.root={dataset_root}",
            "--steps=2",
            "--batch_size=2",
            "--num_workers=0",
            f"--output_dir={out}",
        ],
        cwd=tmp_path,
    )
    config = json.loads((out / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    preset = json.loads((REPO / "configs" / "cpu.json").read_text())["policy"]
    assert config["down_dims"] == preset["down_dims"] and config["horizon"] == preset["horizon"]
