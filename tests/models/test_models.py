import pytest
import torch

from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.flows.cfm import CFMConfig, EuclideanCFM
from lerobot_pointflowmatch.flows.schedules import integration_times
from lerobot_pointflowmatch.models.pointnet import PointNetEncoder
from lerobot_pointflowmatch.models.unet1d import ConditionalUnet1d


@pytest.mark.parametrize("norm", ["batch", "layer", "none"])
def test_pointnet_is_permutation_invariant(norm):
    torch.manual_seed(0)
    encoder = PointNetEncoder(3, (16, 32), (32, 8), norm=norm).eval()
    cloud = torch.randn(2, 3, 50, 3)
    perm = torch.randperm(50)
    out = encoder(cloud)
    assert out.shape == (2, 3, 8)
    torch.testing.assert_close(encoder(cloud[:, :, perm]), out, atol=1e-6, rtol=1e-5)


def test_duplicate_points_change_neither_the_embedding_nor_the_weights_gradient():
    """FPS pads a small cloud with duplicates: the max-pool sends a tie's gradient to one of them,
    so the weights learn as from the cloud without the copies."""
    torch.manual_seed(0)
    encoder = PointNetEncoder(3, (16, 32), (32, 8), norm="layer")
    cloud = torch.randn(4, 20, 3)
    padded = torch.cat([cloud, cloud[:, :7], cloud[:, :7]], dim=1)  # 7 points three times each

    def embedding_and_grads(points: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        encoder.zero_grad()
        out = encoder(points)
        out.square().sum().backward()
        return out.detach(), [p.grad.clone() for p in encoder.parameters()]

    out, grads = embedding_and_grads(padded)
    want_out, want_grads = embedding_and_grads(cloud)
    torch.testing.assert_close(out, want_out)
    for got, want in zip(grads, want_grads, strict=True):
        torch.testing.assert_close(got, want, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("horizon", [8, 16, 32])
def test_unet_keeps_shape_and_uses_condition(horizon):
    torch.manual_seed(0)
    net = ConditionalUnet1d(action_dim=10, cond_dim=12, down_dims=(16, 32, 64), time_embed_dim=16)
    x, t = torch.randn(4, horizon, 10), torch.rand(4)
    cond = torch.randn(4, 12)
    out = net(x, t, cond)
    assert out.shape == (4, horizon, 10)
    assert not torch.allclose(out, net(x, t, cond + 1.0))
    assert not torch.allclose(out, net(x, t + 0.5, cond))


def test_integration_times():
    for schedule in ("uniform", "exponential"):
        times = integration_times(7, schedule)
        assert times.shape == (8,) and times[0] == 0 and times[-1] == 1
        assert bool((times.diff() > 0).all())
    steps = integration_times(10, "exponential").diff()
    assert bool((steps.diff() < 0).all()), "exponential steps must shrink"
    torch.testing.assert_close(integration_times(4, "uniform"), torch.linspace(0, 1, 5, dtype=torch.float64))
    with pytest.raises(ValueError, match="num_inference_steps"):
        integration_times(0)
    with pytest.raises(ValueError, match="Unknown integration schedule"):
        integration_times(4, "cosine")


def test_cfm_target_and_exact_sampling():
    """With the ideal velocity towards a fixed target, k Euler steps land on it for any k."""
    target = torch.randn(1, 4, 10)

    def ideal(x, time, cond):
        t = (time / 20.0)[:, None, None]
        return (target - x) / (1 - t)

    objective = EuclideanCFM(CFMConfig(prediction_type="velocity", integration_schedule="exponential"))
    for k in (1, 2, 5):
        sample = objective.sample(ideal, torch.zeros(3, 1), (4, 10), num_steps=k)
        torch.testing.assert_close(sample, target.expand(3, -1, -1), atol=1e-5, rtol=0)

    captured = {}

    def recorder(x, time, cond):
        captured["x"], captured["t"] = x, time / 20.0
        return torch.zeros_like(x)

    torch.manual_seed(0)
    loss = objective.loss(recorder, target.expand(2, -1, -1), torch.zeros(2, 1))
    torch.manual_seed(0)
    z0 = torch.randn(2, 4, 10)
    t = torch.rand(2)
    torch.testing.assert_close(captured["t"], t)
    torch.testing.assert_close(captured["x"], t[:, None, None] * target + (1 - t[:, None, None]) * z0)
    torch.testing.assert_close(loss, (target - z0) ** 2)


def test_cfm_sample_prediction_is_the_same_flow():
    """A network that outputs the clean target: with prediction="sample" every k lands on it
    (k = 1 returns the network's estimate directly), and the loss regresses the clean chunk."""
    target = torch.randn(1, 4, 10)

    def clean(x, time, cond):
        return target.expand_as(x)

    objective = EuclideanCFM(CFMConfig(prediction_type="sample", integration_schedule="uniform"))
    for k in (1, 3, 8):
        sample = objective.sample(clean, torch.zeros(2, 1), (4, 10), num_steps=k)
        torch.testing.assert_close(sample, target.expand(2, -1, -1), atol=1e-5, rtol=0)
    zero = objective.loss(lambda x, t, c: torch.zeros_like(x), target.expand(3, -1, -1), torch.zeros(3, 1))
    torch.testing.assert_close(zero, (target**2).expand(3, -1, -1))
    with pytest.raises(ConfigError, match="objective.prediction_type='epsilon' is unknown"):
        EuclideanCFM(CFMConfig(prediction_type="epsilon"))
