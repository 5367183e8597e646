"""The three objectives behind one interface: SO(3) CFM and DDIM maths, building from the
config, valid samples through the policy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from policy_helpers import build, episode_samples, tiny_config

from lerobot_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.flows import (
    DDIM,
    SO3CFM,
    CFMConfig,
    DDIMConfig,
    EuclideanCFM,
    SO3CFMConfig,
    objective_configs,
)
from lerobot_pointflowmatch.geometry import so3
from lerobot_pointflowmatch.geometry.rotations import matrix_to_rot6d, orthonormalize_rot6d, rot6d_to_matrix
from lerobot_pointflowmatch.models.unet1d import ConditionalUnet1d
from lerobot_pointflowmatch.policy.modeling_pointflowmatch import make_objective

H = 4


def fixed_rotations(n: int, seed: int) -> torch.Tensor:
    """(n, 3, 3) float32 rotations, one of them a near half-turn from the identity."""
    g = torch.Generator().manual_seed(seed)
    rotvec = torch.randn(n, 3, generator=g, dtype=torch.float64)
    rotvec[0] = torch.tensor([math.pi - 1e-4, 0.0, 0.0], dtype=torch.float64)
    return so3.exp(rotvec).float()


def assert_valid_rot6d(rot6d: torch.Tensor, atol: float = 1e-5) -> None:
    matrix = rot6d_to_matrix(rot6d)
    torch.testing.assert_close(matrix_to_rot6d(matrix), rot6d, atol=atol, rtol=0)


# ----------------------------------------------------------------- SO(3) CFM
def end_effector_target(batch: int = 1) -> torch.Tensor:
    """(batch, H, 10) chunk with real rotations, xyz and gripper in [-1, 1]."""
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(batch, H, 3, generator=g) * 2 - 1
    rot = matrix_to_rot6d(fixed_rotations(batch * H, 1)).reshape(batch, H, 6)
    grip = torch.rand(batch, H, 1, generator=g) * 2 - 1
    return torch.cat([xyz, rot, grip], dim=-1)


@pytest.mark.parametrize("prediction", ["velocity", "sample"])
def test_so3_ideal_velocity_lands_on_the_target_for_any_k(prediction):
    """A network giving the exact conditional velocity towards one target (body angular
    velocity Log(R_t^T R1) / (1 - t) for the rotation), or the target itself when it predicts
    the clean chunk, reaches it with any number of Euler steps, also from a start a half-turn
    away. Integrating in the space frame would not."""
    target = end_effector_target()
    r1 = rot6d_to_matrix(target[..., 3:9])
    objective = SO3CFM(SO3CFMConfig(prediction_type=prediction, integration_schedule="exponential"))

    def ideal(x, time, cond):
        if prediction == "sample":
            return target.expand_as(x)
        t = (time / objective.config.time_scale)[:, None, None]
        e, e1 = objective.euclidean_part(x), objective.euclidean_part(target)
        v = (e1 - e) / (1 - t)
        omega = so3.relative_rotvec(rot6d_to_matrix(x[..., 3:9]), r1) / (1 - t)
        return torch.cat([v[..., :3], omega, v[..., 3:]], dim=-1)

    for k in (1, 2, 5, 16):
        sample = objective.sample(ideal, torch.zeros(3, 1), (H, 10), num_steps=k)
        assert sample.shape == (3, H, 10)
        torch.testing.assert_close(sample, target.expand(3, -1, -1), atol=2e-4, rtol=0)
        assert_valid_rot6d(sample[..., 3:9])


def test_so3_loss_uses_the_geodesic_and_the_body_frame_target():
    target = end_effector_target(batch=2)
    r1 = rot6d_to_matrix(target[..., 3:9])
    r0 = fixed_rotations(2 * H, 2).reshape(2, H, 3, 3)
    objective = SO3CFM(SO3CFMConfig(prediction_type="velocity"))
    objective.rotation_path.igso3.sample = lambda *args, **kwargs: r0[:, :, None]  # a known start (1 block)
    captured = {}

    def recorder(x, time, cond):
        captured["x"], captured["t"] = x, time / objective.config.time_scale
        return torch.zeros(*x.shape[:2], objective.output_layout.dim)

    torch.manual_seed(0)
    loss = objective.loss(recorder, target, torch.zeros(2, 1))
    torch.manual_seed(0)
    e0 = torch.randn(2, H, 4)
    t = torch.rand(2)
    assert loss.shape == (2, H, 7)
    w = so3.log(r0.transpose(-1, -2) @ r1)
    r_t = r0 @ so3.exp(t[:, None, None] * w)
    torch.testing.assert_close(captured["t"], t)
    torch.testing.assert_close(captured["x"][..., 3:9], matrix_to_rot6d(r_t), atol=1e-5, rtol=0)
    e1 = objective.euclidean_part(target)
    e_t = t[:, None, None] * e1 + (1 - t[:, None, None]) * e0
    torch.testing.assert_close(objective.euclidean_part(captured["x"]), e_t)
    out = {b.name: b.dims for b in objective.output_layout.blocks}
    assert list(out) == ["xyz", "rotvec", "gripper"]
    torch.testing.assert_close(loss[..., out["rotvec"]], w**2, atol=1e-5, rtol=0)
    torch.testing.assert_close(loss[..., out["xyz"]], (e1 - e0)[..., :3] ** 2)
    torch.testing.assert_close(loss[..., out["gripper"]], (e1 - e0)[..., 3:] ** 2)


def test_so3_clean_chunk_loss_regresses_the_demo_and_k1_returns_the_estimate():
    """prediction_type="sample" on SO(3): the output is the action layout (rotation as rot6d),
    regressed on the demo chunk itself; at k = 1 the sample is the network's estimate, its
    rot6d made a rotation by Gram-Schmidt."""
    target = end_effector_target(batch=2)
    objective = SO3CFM(SO3CFMConfig(prediction_type="sample"))
    out = {b.name: b.dims for b in objective.output_layout.blocks}
    assert list(out) == ["xyz", "rot6d", "gripper"] and objective.output_layout.dim == 10
    loss = objective.loss(lambda x, t, c: torch.zeros_like(x), target, torch.zeros(2, 1))
    assert loss.shape == (2, H, 10)
    torch.testing.assert_close(loss, target**2, atol=1e-6, rtol=0)

    estimate = torch.randn(1, H, 10, generator=torch.Generator().manual_seed(3))  # not a rotation
    sample = objective.sample(lambda x, t, c: estimate.expand_as(x), torch.zeros(3, 1), (H, 10), num_steps=1)
    expected = torch.cat(
        [estimate[..., :3], orthonormalize_rot6d(estimate[..., 3:9]), estimate[..., 9:]], dim=-1
    ).expand(3, -1, -1)
    torch.testing.assert_close(sample, expected, atol=1e-5, rtol=0)


def test_so3_refuses_normalized_rotations():
    actions = end_effector_target(batch=2)
    actions[..., 3:9] = actions[..., 3:9] * 0.5 + 0.2  # what min-max normalization does to rot6d
    with pytest.raises(ValueError, match="raw_action_dims"):
        SO3CFM().loss(lambda x, t, c: torch.zeros(*x.shape[:2], 7), actions, torch.zeros(2, 1))


def test_so3_action_stats_make_min_max_the_identity_on_rot6d():
    config = tiny_config(objective="cfm_so3")
    samples = episode_samples(range(2), config)
    _, pre, post = build(config, samples)
    keys = ("observation.state", "observation.pointcloud", "action")
    processed = pre({k: samples[k] for k in keys})
    torch.testing.assert_close(processed["action"][..., 3:9], samples["action"][..., 3:9], atol=1e-6, rtol=0)
    assert float(processed["action"][..., :3].abs().max()) <= 1 + 1e-6  # xyz still min-max normalized
    assert not torch.allclose(processed["action"][..., :3], samples["action"][..., :3])
    torch.testing.assert_close(post(processed["action"]), samples["action"], atol=1e-5, rtol=0)
    # The Euclidean objective normalizes rot6d like any dimension.
    _, pre_cfm, _ = build(tiny_config(objective="cfm"), samples)
    cfm_actions = pre_cfm({k: samples[k] for k in keys})["action"]
    assert not torch.allclose(cfm_actions[..., 3:9], samples["action"][..., 3:9], atol=1e-3)


# ---------------------------------------------------------------------- DDIM
def squaredcos_alphas_cumprod(steps: int) -> torch.Tensor:
    """alpha_bar of the "squaredcos_cap_v2" schedule (Nichol & Dhariwal), written out."""

    def alpha_bar(s):
        return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = [min(1 - alpha_bar((i + 1) / steps) / alpha_bar(i / steps), 0.999) for i in range(steps)]
    return torch.cumprod(1 - torch.tensor(betas, dtype=torch.float64), 0)


def oracle_epsilon(x0: torch.Tensor, objective: DDIM, calls: list):
    """The epsilon a perfect network predicts when every sample comes from ``x0``, with the
    scheduler's own float32 sqrt(alpha_bar) and sqrt(1 - alpha_bar) (diffusers computes
    them in float32), so that only the sampler's algebra is under test."""
    alphas = objective.scheduler.alphas_cumprod

    def net(x, time, cond):
        calls.append(time.clone())
        a = alphas[time][:, None, None]
        return (x - (a**0.5).to(x.dtype) * x0) / ((1 - a) ** 0.5).to(x.dtype)

    return net


def test_ddim_uses_the_squaredcos_schedule():
    torch.testing.assert_close(
        DDIM().scheduler.alphas_cumprod.double(), squaredcos_alphas_cumprod(100), rtol=1e-5, atol=1e-7
    )


def test_ddim_k1_returns_the_predicted_clean_sample():
    # float64 samples: at t = 99, sqrt(alpha_bar) ~ 6e-3 divides, which amplifies rounding.
    x0 = torch.rand(1, H, 10, dtype=torch.float64) * 1.6 - 0.8
    objective = DDIM()
    calls: list = []
    cond = torch.zeros(3, 1, dtype=torch.float64)
    sample = objective.sample(oracle_epsilon(x0, objective, calls), cond, (H, 10), num_steps=1)
    # One evaluation, at the noisiest timestep, and its estimate comes back unchanged.
    assert len(calls) == 1 and calls[0].dtype == torch.long and calls[0].tolist() == [99, 99, 99]
    torch.testing.assert_close(sample, x0.expand(3, -1, -1), atol=1e-9, rtol=0)

    # Any other network output: k = 1 gives (x - sqrt(1 - a) eps) / sqrt(a) at t = 99, clipped.
    gen = torch.Generator().manual_seed(4)
    x_start = torch.randn((3, H, 10), generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    eps_hat = torch.full((3, H, 10), 0.3, dtype=torch.float64) + x_start * (1 - 1e-3)
    out = objective.sample(lambda x, t, c: eps_hat, cond, (H, 10), 1, generator=gen)
    a = objective.scheduler.alphas_cumprod[99].double()
    expected = (x_start - (1 - a).sqrt() * eps_hat) / a.sqrt()
    assert float(expected.abs().max()) > 1  # so the clipping matters
    torch.testing.assert_close(out, expected.clamp(-1, 1))


def test_ddim_clean_chunk_prediction_at_k1_returns_the_networks_estimate():
    """DDIM predicting the clean chunk (prediction_type="sample"): at k = 1 the sample is the
    network's own estimate at the noisiest timestep (clipped to [-1, 1]), as for CFM's."""
    objective = DDIM(DDIMConfig(prediction_type="sample"))
    estimate = torch.rand(3, H, 10, dtype=torch.float64, generator=torch.Generator().manual_seed(2)) * 3 - 1.5
    calls: list = []

    def net(x, t, cond):
        calls.append(t)
        return estimate

    cond = torch.zeros(3, 1, dtype=torch.float64)
    out = objective.sample(net, cond, (H, 10), num_steps=1, generator=torch.Generator().manual_seed(0))
    assert len(calls) == 1 and calls[0].tolist() == [99, 99, 99]
    assert float(estimate.abs().max()) > 1  # so the clipping matters
    torch.testing.assert_close(out, estimate.clamp(-1, 1), atol=1e-12, rtol=0)


@pytest.mark.parametrize("k", [2, 4, 8, 16, 50, 100])
def test_ddim_with_a_perfect_network_lands_on_the_sample(k):
    x0 = torch.rand(1, H, 10, dtype=torch.float64) * 1.6 - 0.8
    calls: list = []
    objective = DDIM()
    cond = torch.zeros(2, 1, dtype=torch.float64)
    sample = objective.sample(oracle_epsilon(x0, objective, calls), cond, (H, 10), num_steps=k)
    assert len(calls) == k and int(calls[0][0]) == 99
    torch.testing.assert_close(sample, x0.expand(2, -1, -1), atol=1e-9, rtol=0)


def test_ddim_leading_spacing_starts_k1_at_timestep_zero():
    calls: list = []
    objective = DDIM(DDIMConfig(timestep_spacing="leading"))
    net = oracle_epsilon(torch.zeros(1, H, 10), objective, calls)
    objective.sample(net, torch.zeros(1, 1), (H, 10), num_steps=1)
    assert calls[0].tolist() == [0]


def test_ddim_loss_regresses_the_noise_at_integer_timesteps():
    x0 = torch.rand(5, H, 10) * 2 - 1
    alphas = squaredcos_alphas_cumprod(100).float()
    captured = {}

    def recorder(x, time, cond):
        captured["x"], captured["t"] = x, time
        return torch.zeros_like(x)

    torch.manual_seed(0)
    loss = DDIM().loss(recorder, x0, torch.zeros(5, 1))
    torch.manual_seed(0)
    noise = torch.randn_like(x0)
    t = torch.randint(0, 100, (5,))
    torch.testing.assert_close(captured["t"], t)
    a = alphas[t][:, None, None]
    torch.testing.assert_close(captured["x"], a.sqrt() * x0 + (1 - a).sqrt() * noise, atol=1e-6, rtol=0)
    torch.testing.assert_close(loss, noise**2)
    with pytest.raises(ValueError, match="num_inference_steps must be in"):
        DDIM(DDIMConfig(train_steps=10)).sample(recorder, torch.zeros(1, 1), (H, 10), num_steps=11)


# ------------------------------------------------------ one interface, config
SETTINGS = {
    "cfm": CFMConfig(time_scale=5.0),
    "cfm_so3": SO3CFMConfig(noise_scale=0.7, time_scale=5.0),
    "cfm_so3_velocity": SO3CFMConfig(noise_scale=0.7, time_scale=5.0, prediction_type="velocity"),
    "ddim": DDIMConfig(train_steps=50),
}


@pytest.mark.parametrize(
    "objective, cls, out_dim",
    [("cfm", EuclideanCFM, 10), ("cfm_so3", SO3CFM, 10), ("cfm_so3_velocity", SO3CFM, 7), ("ddim", DDIM, 10)],
)
def test_make_objective_builds_each_from_the_config(objective, cls, out_dim):
    config = tiny_config(objective=SETTINGS[objective])
    objective = objective.removesuffix("_velocity")
    built = make_objective(config)
    assert type(built) is cls and objective_configs()[objective] is type(SETTINGS[objective])
    assert built.output_layout.dim == out_dim and config.objective.type == objective
    if cls is SO3CFM:
        assert built.rotation_path.igso3.eps == 0.7 and built.config.time_scale == 5.0
    if cls is DDIM:
        assert built.train_steps == 50 and built.scheduler.config.prediction_type == "epsilon"
        assert (
            built.scheduler.config.beta_schedule == "squaredcos_cap_v2" and built.scheduler.config.clip_sample
        )


@pytest.mark.parametrize("objective", sorted(objective_configs()))
@pytest.mark.parametrize("k", [1, 3])
def test_untrained_sample_is_finite_with_valid_rotations(objective, k):
    """An untrained network: finite (B, H, 10) samples; cfm_so3 gives rotations directly,
    and every objective gives valid ones after the post-processor."""
    torch.manual_seed(0)
    config = tiny_config(objective=objective, num_inference_steps=k)
    built = make_objective(config)
    net = ConditionalUnet1d(10, 6, (16, 32), out_dim=built.output_layout.dim, time_embed_dim=16)
    out = built.sample(
        net, torch.randn(5, 6), (8, 10), num_steps=k, generator=torch.Generator().manual_seed(1)
    )
    assert out.shape == (5, 8, 10) and bool(torch.isfinite(out).all())
    if objective == "cfm_so3":
        assert_valid_rot6d(out[..., 3:9])
    samples = episode_samples(range(2), config)
    policy, pre, post = build(config, samples)
    policy.eval()
    obs = pre(
        {
            "observation.state": samples["observation.state"][:3, -1],
            "observation.pointcloud": samples["observation.pointcloud"][:3, -1],
        }
    )
    action = post(policy.select_action(obs))
    assert action.shape == (3, 10) and bool(torch.isfinite(action).all())
    assert_valid_rot6d(action[:, 3:9])
    loss, info = policy.forward(
        pre({k: samples[k] for k in ("observation.state", "observation.pointcloud", "action")})
    )
    assert bool(torch.isfinite(loss)) and set(info) == {
        "loss_xyz",
        "loss_rot6d",  # every objective's default predicts the clean chunk, rot6d included
        "loss_gripper",
    }


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"objective": SO3CFMConfig(noise_scale=0.0)}, "objective.noise_scale=0.0 must be > 0"),
        ({"objective": DDIMConfig(train_steps=0)}, "objective.train_steps=0 must be >= 1"),
        ({"objective": "ddim", "num_inference_steps": 101}, "exceeds 100, the most the 'ddim' objective"),
        ({"objective": DDIMConfig(beta_schedule="cosine")}, "objective.beta_schedule='cosine' is unknown"),
        (
            {"objective": DDIMConfig(prediction_type="velocity")},
            "objective.prediction_type='velocity' is unknown",
        ),
        (
            {"objective": DDIMConfig(timestep_spacing="uniform")},
            "objective.timestep_spacing='uniform' is unknown",
        ),
        ({"objective": "flow"}, "objective='flow' is unknown"),
    ],
)
def test_invalid_objective_fields_say_what_to_change(changes, message):
    with pytest.raises(ConfigError, match=message):
        PointFlowMatchConfig(**changes)


def test_loss_weights_follow_the_objective_layout():
    velocity = SO3CFMConfig(prediction_type="velocity")
    config = tiny_config(objective=velocity, action_layout="xyz:3*2, rot6d*3, gripper*5")
    policy, _, _ = build(config, episode_samples(range(1), config))
    np.testing.assert_array_equal(policy.model.loss_weights.numpy(), [2, 2, 2, 3, 3, 3, 5])
    assert policy.model.velocity_net.final[-1].out_channels == 7
