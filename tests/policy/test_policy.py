"""Policy API: shapes, finiteness, valid rotations, saving and reloading, bad inputs."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from policy_helpers import N_POINTS, build, episode_samples, tiny_config, train

from lerobot_pointflowmatch import PointFlowMatchConfig, PointFlowMatchPolicy
from lerobot_pointflowmatch.flows import CFMConfig, SO3CFMConfig
from lerobot_pointflowmatch.geometry.rotations import rot6d_to_matrix


@pytest.fixture(scope="module")
def trained():
    """A briefly trained tiny policy with its processors and samples."""
    config = tiny_config(n_action_steps=2)
    samples = episode_samples(range(3), config)
    policy, pre, post = build(config, samples)
    keys = ("observation.state", "observation.pointcloud", "action")
    processed = pre({k: samples[k] for k in keys})
    train(policy, {k: processed[k] for k in keys}, steps=5, batch_size=8)
    return policy, pre, post, samples


def frame(samples, i: int) -> dict[str, torch.Tensor]:
    """Observation i as a robot gives it: unbatched, the last history frame."""
    return {
        "observation.state": samples["observation.state"][i, -1],
        "observation.pointcloud": samples["observation.pointcloud"][i, -1],
    }


def rollout(policy, pre, post, samples, steps: int = 4, seed: int = 0) -> torch.Tensor:
    torch.manual_seed(seed)
    policy.reset()
    return torch.stack([post(policy.select_action(pre(frame(samples, i)))) for i in range(steps)])


def test_select_action_is_a_valid_end_effector_target(trained):
    policy, pre, post, samples = trained
    actions = rollout(policy, pre, post, samples)
    assert actions.shape == (4, 1, 10)
    assert bool(torch.isfinite(actions).all())
    matrix = rot6d_to_matrix(actions[..., 3:9])
    torch.testing.assert_close(
        matrix.transpose(-1, -2) @ matrix, torch.eye(3).expand_as(matrix), atol=1e-5, rtol=0
    )
    torch.testing.assert_close(actions[..., 3:9], matrix[..., :, :2].transpose(-1, -2).flatten(-2))
    assert bool(((actions[..., 9] >= 0) & (actions[..., 9] <= 1)).all())


def test_random_inputs_give_finite_orthonormal_actions(trained):
    policy, pre, post, _ = trained
    policy.reset()
    torch.manual_seed(3)
    obs = {"observation.state": torch.randn(5, 10) * 3, "observation.pointcloud": torch.randn(5, N_POINTS, 3)}
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (5, 10) and bool(torch.isfinite(action).all())
    matrix = rot6d_to_matrix(action[:, 3:9])
    torch.testing.assert_close(torch.linalg.det(matrix), torch.ones(5), atol=1e-5, rtol=0)


def test_receding_horizon_executes_n_action_steps(trained):
    policy, pre, post, samples = trained
    calls = []
    original = policy.inference_model.generate

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    policy.inference_model.generate = counting
    try:
        rollout(policy, pre, post, samples, steps=5)
    finally:
        del policy.inference_model.generate
    assert len(calls) == 3  # n_action_steps = 2: predict at steps 0, 2, 4


def test_num_inference_steps_changes_without_retraining(trained):
    policy, pre, post, samples = trained
    obs = pre(frame(samples, 0))
    outputs = {}
    for k in (1, 4):
        policy.config.num_inference_steps = k
        policy.reset()
        torch.manual_seed(0)
        outputs[k] = policy.predict_action_chunk(obs)
    policy.config.num_inference_steps = 8
    assert outputs[1].shape == outputs[4].shape == (1, 8, 10)
    assert not torch.allclose(outputs[1], outputs[4])


def test_save_and_reload_reproduces_actions(trained, tmp_path):
    policy, pre, post, samples = trained
    before = rollout(policy, pre, post, samples, seed=7)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    assert {"config.json", "model.safetensors", "policy_preprocessor.json"} <= {
        p.name for p in tmp_path.iterdir()
    }

    from lerobot.policies.factory import make_pre_post_processors

    loaded = PointFlowMatchPolicy.from_pretrained(tmp_path).eval()
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    after = rollout(loaded, pre2, post2, samples, seed=7)
    torch.testing.assert_close(after, before, atol=0, rtol=0)


def test_a_checkpoint_whose_network_has_another_width_is_refused_with_the_reason(tmp_path):
    """A cfm_so3 checkpoint of the code before the clean-rotation parametrization (7-wide output
    under prediction_type="sample") must not load into today's 10-wide network."""
    import json

    config = tiny_config(objective=SO3CFMConfig(prediction_type="velocity"))
    PointFlowMatchPolicy(config).save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    saved["objective"]["prediction_type"] = "sample"
    (tmp_path / "config.json").write_text(json.dumps(saved))
    with pytest.raises(RuntimeError, match=r"is \(7, .*must be trained again"):
        PointFlowMatchPolicy.from_pretrained(tmp_path)


def test_reload_in_a_fresh_process(trained, tmp_path):
    policy, pre, post, samples = trained
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    obs = frame(samples, 0)
    torch.save(obs, tmp_path / "obs.pt")
    torch.manual_seed(11)
    policy.reset()
    expected = post(policy.select_action(pre(dict(obs))))
    script = f"""
import torch, lerobot_pointflowmatch
from lerobot_pointflowmatch import PointFlowMatchPolicy
from lerobot.policies.factory import make_pre_post_processors
policy = PointFlowMatchPolicy.from_pretrained({str(tmp_path)!r}).eval()
pre, post = make_pre_post_processors(policy.config, pretrained_path={str(tmp_path)!r})
obs = torch.load({str(tmp_path / "obs.pt")!r})
torch.manual_seed(11)
torch.save(post(policy.select_action(pre(obs))), {str(tmp_path / "out.pt")!r})
"""
    subprocess.run([sys.executable, "-c", script], check=True)
    torch.testing.assert_close(torch.load(tmp_path / "out.pt"), expected, atol=0, rtol=0)


def test_mismatched_checkpoint_is_refused(trained, tmp_path):
    policy, *_ = trained
    policy.save_pretrained(tmp_path)
    with pytest.raises(RuntimeError, match="size mismatch|does not match"):
        _load_with(tmp_path, down_dims=[16, 32, 64])


def _load_with(path, **changes):
    import json

    config = json.loads((path / "config.json").read_text())
    config.update(changes)
    (path / "config.json").write_text(json.dumps(config))
    return PointFlowMatchPolicy.from_pretrained(path)


def test_ema_tracks_the_trained_weights(trained):
    policy, *_ = trained
    assert int(policy.ema_num_updates) == 5
    ema = torch.cat([p.flatten() for p in policy.ema_model.parameters()])
    raw = torch.cat([p.flatten() for p in policy.model.parameters()])
    assert not torch.equal(ema, raw)
    assert all(not p.requires_grad for p in policy.ema_model.parameters())
    assert {id(p) for p in policy.get_optim_params()} == {id(p) for p in policy.model.parameters()}


# ------------------------------------------------------------------- bad inputs
def test_wrong_point_dimension_is_named(trained):
    policy, pre, _, _ = trained
    policy.reset()
    obs = {"observation.state": torch.zeros(10), "observation.pointcloud": torch.zeros(N_POINTS, 6)}
    with pytest.raises(ValueError, match="6 channels per point.*expects 3"):
        pre(obs)
    with pytest.raises(ValueError, match="6 channels per point"):
        policy.select_action(
            {"observation.state": torch.zeros(1, 10), "observation.pointcloud": torch.zeros(1, 5, 6)}
        )


def test_missing_key_is_named(trained):
    policy, pre, _, _ = trained
    with pytest.raises(KeyError, match="observation.pointcloud"):
        pre({"observation.state": torch.zeros(10)})
    with pytest.raises(KeyError, match="observation.state"):
        policy.forward({"observation.pointcloud": torch.zeros(2, 2, 5, 3), "action": torch.zeros(2, 8, 10)})


def test_cloud_from_an_environment_state_key_is_mapped(trained):
    """lerobot-eval on LeRobot 0.4.4 passes an env's cloud as observation.environment_state."""
    policy, pre, post, _ = trained
    cloud = torch.rand(N_POINTS, 3) * 0.3
    state = torch.zeros(10)
    actions = []
    for key in ("observation.pointcloud", "observation.environment_state"):
        policy.reset()
        torch.manual_seed(0)
        batch = pre({"observation.state": state, key: cloud})
        assert "observation.pointcloud" in batch and "observation.environment_state" not in batch
        actions.append(post(policy.select_action(batch)))
    torch.testing.assert_close(actions[0], actions[1], atol=0, rtol=0)


def test_nan_and_empty_clouds_are_named(trained):
    _, pre, _, _ = trained
    cloud = torch.zeros(N_POINTS, 3)
    cloud[3, 1] = float("nan")
    cloud[7, 0] = float("inf")
    with pytest.raises(ValueError, match="2 points with NaN or infinite"):
        pre({"observation.state": torch.zeros(10), "observation.pointcloud": cloud})
    with pytest.raises(ValueError, match="empty point cloud"):
        pre({"observation.state": torch.zeros(10), "observation.pointcloud": torch.zeros(0, 3)})


def test_wrong_training_shapes_are_named(trained):
    policy, *_ = trained
    good = {
        "observation.state": torch.zeros(2, 2, 10),
        "observation.pointcloud": torch.zeros(2, 2, 5, 3),
        "action": torch.zeros(2, 8, 10),
    }
    with pytest.raises(ValueError, match=r"'action' has shape \(2, 4, 10\), expected"):
        policy.forward(good | {"action": torch.zeros(2, 4, 10)})
    with pytest.raises(ValueError, match=r"n_obs_steps"):
        policy.forward(good | {"observation.state": torch.zeros(2, 3, 10)})
    with pytest.raises(ValueError, match="NaN"):
        policy.forward(good | {"observation.state": torch.full((2, 2, 10), float("nan"))})


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"horizon": 10}, "horizon=10 is not compatible with down_dims"),
        ({"n_action_steps": 9, "horizon": 8}, "n_action_steps=9"),
        ({"objective": "sde"}, "objective='sde' is unknown"),
        ({"objective": CFMConfig(integration_schedule="cosine")}, "integration_schedule='cosine'"),
        ({"pointnet_norm": "group"}, "pointnet_norm='group'"),
        ({"down_dims": (12, 24)}, "not divisible by n_groups"),
        ({"num_inference_steps": 0}, "num_inference_steps=0"),
    ],
)
def test_invalid_config_says_what_to_change(changes, message):
    with pytest.raises(ValueError, match=message):
        PointFlowMatchConfig(device="cpu", **changes)


def test_features_are_checked():
    config = tiny_config()
    config.input_features.pop("observation.pointcloud")
    with pytest.raises(ValueError, match="needs a point cloud 'observation.pointcloud'"):
        PointFlowMatchPolicy(config)
    config = tiny_config()
    config.input_features["observation.pointcloud"] = config.input_features[
        "observation.pointcloud"
    ].__class__(config.input_features["observation.pointcloud"].type, (N_POINTS, 6))
    with pytest.raises(ValueError, match="expected \\(N, 3\\)"):
        PointFlowMatchPolicy(config)


def test_delta_indices_follow_the_stride():
    config = PointFlowMatchConfig(device="cpu", n_obs_steps=2, horizon=8, frame_stride=3)
    assert config.observation_delta_indices == [-3, 0]
    assert config.action_delta_indices == [0, 3, 6, 9, 12, 15, 18, 21]
