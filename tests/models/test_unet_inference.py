"""The U-Net's inference path: short convolutions as one product with their dense matrix, kept
on the layer while its weights stay the same, and the same outputs as torch's convolutions."""

import pytest
import torch
from torch import nn

from lerobot_pointflowmatch.models import unet1d
from lerobot_pointflowmatch.models.unet1d import ConditionalUnet1d, conv

LAYERS = {
    "kernel 5": lambda: nn.Conv1d(6, 4, 5, padding=2),
    "1x1": lambda: nn.Conv1d(6, 4, 1),
    "stride 2": lambda: nn.Conv1d(6, 4, 3, stride=2, padding=1),
    "transposed": lambda: nn.ConvTranspose1d(6, 4, 4, stride=2, padding=1),
    "no bias": lambda: nn.Conv1d(6, 4, 5, padding=2, bias=False),
    "dilated": lambda: nn.Conv1d(6, 4, 3, padding=2, dilation=2),
    "transposed, output padding": lambda: nn.ConvTranspose1d(6, 4, 3, stride=2, padding=1, output_padding=1),
    "same": lambda: nn.Conv1d(6, 4, 3, padding="same"),
}


@pytest.mark.parametrize("name", LAYERS)
@pytest.mark.parametrize("length", [1, 2, 3, 4, 8])
def test_a_short_convolution_is_its_dense_matrix_product(name, length):
    torch.manual_seed(0)
    layer = LAYERS[name]()
    x = torch.randn(3, 6, length)
    with torch.no_grad():
        expected = layer(x)
    for mode in (torch.no_grad, torch.inference_mode):
        with mode():
            torch.testing.assert_close(conv(layer, x), expected, atol=1e-6, rtol=1e-5)
    assert length in layer.__dict__["_dense_by_length"]


def test_with_autograd_it_is_torchs_convolution_and_keeps_no_matrix():
    layer = LAYERS["kernel 5"]()
    x = torch.randn(2, 6, 4, requires_grad=True)
    out = conv(layer, x)
    assert torch.equal(out, layer(x)) and "_dense_by_length" not in layer.__dict__
    out.sum().backward()
    assert layer.weight.grad is not None


def test_the_matrix_follows_every_change_of_the_weights():
    torch.manual_seed(0)
    layer, x = LAYERS["kernel 5"](), torch.randn(1, 6, 4)

    def check():
        with torch.no_grad():
            torch.testing.assert_close(conv(layer, x.to(layer.weight)), layer(x.to(layer.weight)))

    check()
    with torch.no_grad():
        layer.weight.mul_(2.0)  # an optimizer step or an EMA update: in place
        layer.bias.add_(1.0)
    check()
    layer.load_state_dict({"weight": torch.randn(4, 6, 5), "bias": torch.randn(4)})
    check()
    layer.double()
    check()


def test_a_matrix_over_the_budget_falls_back_to_the_convolution(monkeypatch):
    monkeypatch.setattr(unet1d, "DENSE_MAX_ELEMENTS", 10)
    # Nothing the matrix's size is built (the paper preset's widths would make a probe of GBs).
    monkeypatch.setattr(unet1d.torch, "eye", lambda *a, **k: pytest.fail("built a probe over the budget"))
    layer, x = LAYERS["kernel 5"](), torch.randn(1, 6, 4)
    with torch.no_grad():
        assert torch.equal(conv(layer, x), layer(x))
    assert layer.__dict__["_dense_by_length"][4][1] is None


@pytest.mark.parametrize("horizon", [4, 16])
def test_the_unet_gives_the_same_output_with_and_without_autograd(horizon):
    """Horizon 4 runs every convolution densely, 16 only the deepest levels' (length <= 8)."""
    torch.manual_seed(0)
    net = ConditionalUnet1d(action_dim=10, cond_dim=12, down_dims=(16, 32, 64), time_embed_dim=8)
    x, t, cond = torch.randn(2, horizon, 10), torch.rand(2), torch.randn(2, 12)
    reference = net(x, t, cond).detach()
    with torch.inference_mode():
        torch.testing.assert_close(net(x, t, cond), reference, atol=1e-5, rtol=1e-4)


def test_writes_through_data_are_seen_after_a_mode_change_of_the_unet():
    """``.data`` writes (some EMA helpers copy weights so) bump no version: switching the U-Net's
    mode, as every evaluation does, drops the matrices."""
    torch.manual_seed(0)
    net = ConditionalUnet1d(action_dim=3, cond_dim=4, down_dims=(8, 16), time_embed_dim=8).eval()
    x, t, cond = torch.randn(1, 4, 3), torch.rand(1), torch.randn(1, 4)
    with torch.no_grad():
        net(x, t, cond)
        for p in net.parameters():
            p.data.copy_(torch.randn_like(p))
        net.train().eval()
        expected = net(x, t, cond)
    torch.testing.assert_close(expected, net(x, t, cond).detach(), atol=1e-5, rtol=1e-4)


def test_wrapped_or_hooked_layers_and_autocast_run_the_layer_itself():
    class Wrapped(nn.Conv1d):  # an adapter's layer: its forward adds to the convolution
        def forward(self, x):
            return super().forward(x) + 1.0

    layer, x = Wrapped(6, 4, 5, padding=2), torch.randn(1, 6, 4)
    with torch.no_grad():
        assert torch.equal(conv(layer, x), layer(x))
        hooked = LAYERS["kernel 5"]()
        hooked.register_forward_hook(lambda module, args, out: out * 2)
        assert torch.equal(conv(hooked, x), hooked(x))
        plain = LAYERS["kernel 5"]()
        with torch.autocast("cpu", dtype=torch.bfloat16):
            conv(plain, x)
    assert "_dense_by_length" not in layer.__dict__ and "_dense_by_length" not in plain.__dict__
