"""Policy API: shapes, finiteness, valid rotations, saving and reloading, bad inputs."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from policy_helpers import N_POINTS, build, episode_samples, tiny_config, train

from lerobot_pointflowmatch import PointFlowMatchConfig, PointFlowMatchPolicy, compat
from lerobot_pointflowmatch.errors import ConfigError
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


KEYS = ("observation.state", "observation.pointcloud", "action")


@pytest.fixture
def own_ema(monkeypatch):
    """The policy keeps its own EMA, as on LeRobot 0.4.4 and 0.6 (on 0.7 lerobot-train's is the EMA)."""
    monkeypatch.setattr(compat, "POLICY_EMA", True)


def trained_with_own_ema(steps: int = 5):
    config = tiny_config(n_action_steps=2)
    samples = episode_samples(range(2), config)
    policy, pre, post = build(config, samples)
    processed = pre({k: samples[k] for k in KEYS})
    train(policy, {k: processed[k] for k in KEYS}, steps=steps, batch_size=8)
    return policy, pre, post, samples


def test_ema_tracks_the_trained_weights(own_ema):
    policy, *_ = trained_with_own_ema()
    assert int(policy.ema_num_updates) == 5
    ema = torch.cat([p.flatten() for p in policy.ema_model.parameters()])
    raw = torch.cat([p.flatten() for p in policy.model.parameters()])
    assert not torch.equal(ema, raw)
    assert all(not p.requires_grad for p in policy.ema_model.parameters())
    assert {id(p) for p in policy.get_optim_params()} == {id(p) for p in policy.model.parameters()}


def test_where_lerobot_train_keeps_the_ema_a_checkpoint_of_the_policys_own_ema_acts_with_it(
    own_ema, monkeypatch, tmp_path
):
    """LeRobot 0.7: the policy keeps no EMA, and a checkpoint saved by its own EMA (0.4.4, 0.6)
    loads its EMA weights as the weights: the ones that acted when it was saved."""
    policy, pre, post, samples = trained_with_own_ema()
    policy.save_pretrained(tmp_path)
    expected = rollout(policy, pre, post, samples, seed=3)
    monkeypatch.setattr(compat, "POLICY_EMA", False)
    loaded = PointFlowMatchPolicy.from_pretrained(tmp_path).eval()
    assert loaded.ema_model is None
    for (name, param), ema in zip(
        loaded.model.named_parameters(), policy.ema_model.parameters(), strict=True
    ):
        torch.testing.assert_close(param, ema, atol=0, rtol=0, msg=name)
    torch.testing.assert_close(rollout(loaded, pre, post, samples, seed=3), expected, atol=0, rtol=0)


def test_on_lerobot_07_the_policy_keeps_no_ema_of_its_own(monkeypatch):
    monkeypatch.setattr(compat, "POLICY_EMA", False)
    policy = PointFlowMatchPolicy(tiny_config())
    assert policy.ema_model is None and policy.inference_model is policy.model
    policy.update()  # lerobot-train still calls it: nothing to do
    assert int(policy.ema_num_updates) == 0


def test_lerobot_07_ema_flags_give_the_policys_schedule():
    """LeRobot 0.7's warmup EMA with compat.ema_train_flags is the policy's own schedule
    min(2 ** (-1 / half_life), (1 + n) / (10 + n)), one update later."""
    if compat.LINE != "0.7":
        assert compat.ema_train_flags(True, 200) == []
        return
    from dataclasses import make_dataclass

    import draccus
    from lerobot.optim import EMAConfig

    Train = make_dataclass("Train", [("ema", EMAConfig | None, None)])  # TrainPipelineConfig's field
    assert compat.ema_train_flags(False, 200) == []
    config = draccus.parse(Train, args=compat.ema_train_flags(True, 200)).ema
    cap = 0.5 ** (1 / 200)
    for n in range(0, 5000, 7):
        ours = min(cap, (1 + n) / (10 + n))
        assert config.get_decay(n + 2) == pytest.approx(ours, abs=1e-12), n


# ------------------------------------------------------------ observation history
def test_predict_action_chunk_leaves_the_history_as_it_is(trained):
    """LeRobot 0.7's remote and RTC inference call predict_action_chunk directly, once per
    chunk: it must not advance the history (that is select_action's, once per tick)."""
    policy, pre, post, samples = trained
    policy.reset()
    obs = pre(frame(samples, 0))
    chunks = []
    for _ in range(2):
        torch.manual_seed(0)
        chunks.append(policy.predict_action_chunk(obs))
        assert all(len(q) == 0 for q in policy._queues.values())
    torch.testing.assert_close(chunks[0], chunks[1], atol=0, rtol=0)
    # The same after a few ticks: the history select_action built is kept untouched.
    for i in range(3):
        policy.select_action(pre(frame(samples, i)))
    before = {k: [t.clone() for t in q] for k, q in policy._queues.items()}
    nxt = pre(frame(samples, 3))
    chunks = []
    for _ in range(2):
        torch.manual_seed(1)
        chunks.append(policy.predict_action_chunk(nxt))
        for k, q in policy._queues.items():
            assert len(q) == len(before[k]) and all(
                torch.equal(a, b) for a, b in zip(q, before[k], strict=True)
            )
    torch.testing.assert_close(chunks[0], chunks[1], atol=0, rtol=0)


def recorded_histories(policy):
    """Patch the policy's sampler to record the (B, T, S) states it is conditioned on."""
    seen, original = [], policy.inference_model.generate

    def recording(state, cloud, *args, **kwargs):
        seen.append(state.clone())
        return original(state, cloud, *args, **kwargs)

    policy.inference_model.generate = recording
    return seen


def test_select_action_advances_the_history_once_per_tick(trained):
    policy, pre, _, samples = trained  # n_obs_steps 2, n_action_steps 2
    frames = [pre(frame(samples, i)) for i in range(5)]
    seen = recorded_histories(policy)
    try:
        policy.reset()
        for i, obs in enumerate(frames):
            policy.select_action(obs)
            queue = policy._queues["observation.state"]
            assert len(queue) == 2 and torch.equal(queue[-1], obs["observation.state"])
            assert torch.equal(queue[0], frames[max(0, i - 1)]["observation.state"])
    finally:
        del policy.inference_model.generate
    state = [f["observation.state"] for f in frames]
    # Chunks at ticks 0, 2, 4, each on the previous tick's frame and its own (tick 0: its own twice).
    expected = [torch.stack(pair, dim=1) for pair in ([state[0]] * 2, state[1:3], state[3:5])]
    assert len(seen) == 3
    for got, want in zip(seen, expected, strict=True):
        torch.testing.assert_close(got, want, atol=0, rtol=0)


def test_a_caller_of_predict_action_chunk_alone_passes_the_current_frame_or_a_history(trained):
    """With only the current frame and no ticks observed, that frame stands for every history
    frame (as at an episode's first step); a caller keeping its own history passes (B, T, ...)."""
    policy, pre, _, samples = trained
    policy.reset()
    current, previous = pre(frame(samples, 4)), pre(frame(samples, 3))
    keys = ("observation.state", "observation.pointcloud")
    repeated = {k: torch.stack([current[k], current[k]], dim=1) for k in keys}
    history = {k: torch.stack([previous[k], current[k]], dim=1) for k in keys}
    torch.manual_seed(2)
    alone = policy.predict_action_chunk(current)
    torch.manual_seed(2)
    torch.testing.assert_close(policy.predict_action_chunk(repeated), alone, atol=0, rtol=0)
    torch.manual_seed(2)
    own = policy.predict_action_chunk(history)
    policy.select_action(previous)  # one tick observed: the next frame's history is (previous, current)
    torch.manual_seed(2)
    torch.testing.assert_close(policy.predict_action_chunk(current), own, atol=0, rtol=0)
    policy.reset()


def test_a_history_of_another_batch_size_asks_for_reset(trained):
    policy, pre, _, samples = trained
    policy.reset()
    policy.select_action(pre(frame(samples, 0)))
    two = {"observation.state": torch.zeros(2, 10), "observation.pointcloud": torch.rand(2, N_POINTS, 3)}
    with pytest.raises(ValueError, match=r"call policy.reset\(\) at the start of every episode"):
        policy.select_action(two)
    policy.reset()


@pytest.mark.skipif(compat.LINE != "0.7", reason="chunk serving is LeRobot 0.7's")
def test_lerobot_chunk_serving_takes_one_frame_policies_and_names_why_not_others():
    from lerobot.inference.rtc import validate_local_chunk_policy

    spec = validate_local_chunk_policy(PointFlowMatchPolicy(tiny_config(n_obs_steps=1, n_action_steps=4)))
    assert (spec.prediction_steps, spec.execution_steps) == (8, 4)
    with pytest.raises(ValueError, match="n_obs_steps=2 conditions on its last 2 observations"):
        validate_local_chunk_policy(PointFlowMatchPolicy(tiny_config(n_obs_steps=2)))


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


def test_one_frame_training_takes_a_cloud_without_its_time_dim():
    """LeRobot's datasets drop the time dim of a video feature read at one timestamp: with
    ``n_obs_steps=1`` a cloud made from depth video arrives as (B, N, C) beside a (B, 1, S)
    state, and trains as the (B, 1, N, C) it stands for."""
    config = tiny_config(n_obs_steps=1)
    torch.manual_seed(0)
    policy = PointFlowMatchPolicy(config)
    state, cloud, action = torch.randn(2, 1, 10), torch.randn(2, 5, 3), torch.randn(2, 8, 10)
    torch.manual_seed(1)
    loss, _ = policy.forward({"observation.state": state, "observation.pointcloud": cloud, "action": action})
    torch.manual_seed(1)
    expected, _ = policy.forward(
        {"observation.state": state, "observation.pointcloud": cloud.unsqueeze(1), "action": action}
    )
    assert torch.equal(loss, expected)
    with pytest.raises(ValueError, match=r"expected \(B, T, N, C\)"):
        PointFlowMatchPolicy(tiny_config(n_obs_steps=2)).forward(
            {"observation.state": torch.randn(2, 2, 10), "observation.pointcloud": cloud, "action": action}
        )


def test_forward_does_not_scan_values_the_pre_processor_checks(trained, monkeypatch):
    """NaN and infinity are refused once, by the pre-processor; forward scanning every batch
    again would sync the device on every training step."""
    policy, pre, _, samples = trained
    batch = pre({k: samples[k][:4] for k in KEYS})
    scans = []
    original = torch.isfinite
    monkeypatch.setattr(torch, "isfinite", lambda x: scans.append(1) or original(x))
    policy.forward(batch)
    assert scans == []
    monkeypatch.undo()
    for key in ("observation.state", "observation.pointcloud", "action"):
        bad = {k: samples[k][:4].clone() for k in KEYS}
        bad[key].view(-1)[5] = float("nan")
        with pytest.raises(ValueError, match=f"'{key}' (has|contains) .*NaN or infinite"):
            pre(bad)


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
    with pytest.raises(ConfigError, match=message):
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
