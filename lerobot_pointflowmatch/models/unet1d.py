"""Conditional 1D U-Net over the action horizon (Diffusion-Policy style, Chi et al., 2023).

Written here rather than imported from LeRobot: LeRobot's U-Net is built from a
``DiffusionConfig`` and is not public API, and our objectives feed it a continuous
time value (flow matching) as well as integer timesteps (DDIM).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_pointflowmatch.models.layer_calls import group_norm, linear, plain


class SinusoidalTimeEmbedding(nn.Module):
    """Transformer-style sinusoidal embedding of a scalar time.

    Args:
        dim: even embedding size.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        if dim % 2:
            raise ValueError(f"time embedding size must be even, got {dim}")
        half = dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half) / (half - 1))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: Tensor) -> Tensor:
        """(B,) -> (B, dim)."""
        angles = t.float()[:, None] * self.freqs[None, :]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


# A convolution without autograd over at most this many steps, whose dense matrix has at most
# this many elements, runs as one matrix product (see conv).
DENSE_MAX_LENGTH = 8
DENSE_MAX_ELEMENTS = 1 << 20
CACHE_ATTRIBUTE = "_dense_by_length"


def conv(layer: nn.Module, x: Tensor) -> Tensor:
    """``layer(x)`` for a 1D convolution (``nn.Conv1d`` or ``nn.ConvTranspose1d``), x (B, C_in, L)
    -> (B, C_out, L_out).

    At inference (no autograd, no autocast, not being compiled) and for short sequences it is
    one matrix product of the flattened input with the layer's dense (C_in * L, C_out * L_out)
    matrix: on tiny inputs a convolution's own per-call overhead is several times its
    arithmetic. The matrix is derived from the weights and kept on the layer until they change
    (another tensor, or an in-place update of it; writes through ``.data`` are not seen, so
    :meth:`ConditionalUnet1d.train` and :func:`clear_dense_cache` drop it too). Otherwise
    (training, long sequences, a layer of another type, such as an adapter's wrapper, or one
    with hooks) it is the layer's own convolution.
    """
    if not (plain(layer, nn.Conv1d) or plain(layer, nn.ConvTranspose1d)) or layer.padding_mode != "zeros":
        return layer(x)
    if (
        torch.is_grad_enabled()
        or x.shape[-1] > DENSE_MAX_LENGTH
        or torch.is_autocast_enabled(x.device.type)
        or torch.compiler.is_compiling()
    ):
        return _convolve(layer, x)
    dense = _dense_matrix(layer, x.shape[1], x.shape[-1], x)
    if dense is None:
        return _convolve(layer, x)
    matrix, bias = dense
    out = torch.addmm(bias, x.reshape(x.shape[0], -1), matrix)
    return out.view(x.shape[0], layer.out_channels, -1)


def clear_dense_cache(module: nn.Module) -> None:
    """Drop the dense matrices :func:`conv` keeps on ``module``'s convolutions."""
    for layer in module.modules():
        layer.__dict__.pop(CACHE_ATTRIBUTE, None)


def _convolve(layer: nn.Conv1d | nn.ConvTranspose1d, x: Tensor, with_bias: bool = True) -> Tensor:
    """The layer's convolution called as a function (a module call costs as much on tiny inputs)."""
    bias = layer.bias if with_bias else None
    if isinstance(layer, nn.ConvTranspose1d):
        return F.conv_transpose1d(
            x,
            layer.weight,
            bias,
            layer.stride,
            layer.padding,
            layer.output_padding,
            layer.groups,
            layer.dilation,
        )
    return F.conv1d(x, layer.weight, bias, layer.stride, layer.padding, layer.dilation, layer.groups)


def _output_length(layer: nn.Conv1d | nn.ConvTranspose1d, length: int) -> int:
    """The output length of ``layer`` on length-``length`` inputs (torch's formulas)."""
    if isinstance(layer.padding, str):  # "same" / "valid"
        weight = layer.weight
        probe = torch.zeros(1, layer.in_channels, length, dtype=weight.dtype, device=weight.device)
        return _convolve(layer, probe, with_bias=False).shape[-1]
    (k,), (s,), (p,), (d,) = layer.kernel_size, layer.stride, layer.padding, layer.dilation
    if isinstance(layer, nn.ConvTranspose1d):
        return (length - 1) * s - 2 * p + d * (k - 1) + layer.output_padding[0] + 1
    return (length + 2 * p - d * (k - 1) - 1) // s + 1


def _dense_matrix(
    layer: nn.Conv1d | nn.ConvTranspose1d, channels: int, length: int, like: Tensor
) -> tuple[Tensor, Tensor] | None:
    """(C_in * L, C_out * L_out) matrix and (C_out * L_out,) bias of ``layer`` on length-L
    inputs like ``like``, from the layer's cache or built now; None when it would be too large."""
    weight, bias = layer.weight, layer.bias
    key = (
        weight.data_ptr(),
        weight._version,
        None if bias is None else (bias.data_ptr(), bias._version),
        like.dtype,
        like.device,
    )
    cache = layer.__dict__.setdefault(CACHE_ATTRIBUTE, {})
    hit = cache.get(length)
    if hit is not None and hit[0] == key:
        return hit[1]
    with torch.inference_mode(False), torch.no_grad():
        out_length = _output_length(layer, length)
        if channels * length * layer.out_channels * out_length > DENSE_MAX_ELEMENTS:
            dense = None  # checked before the probe below, which is as large as the matrix
        else:
            # The convolution of every unit input, without bias, is the matrix's rows: each
            # output is one weight times 1 plus zeros, so the matrix holds the weights exactly.
            eye = torch.eye(channels * length, dtype=like.dtype, device=like.device)
            eye = eye.view(-1, channels, length)
            rows = _convolve(layer, eye, with_bias=False)  # (C_in * L, C_out, L_out)
            flat_bias = (
                torch.zeros(layer.out_channels * out_length, dtype=like.dtype, device=like.device)
                if bias is None
                else bias.detach().to(like.dtype).repeat_interleave(out_length)
            )
            dense = (rows.reshape(len(rows), -1).contiguous(), flat_bias)
    cache[length] = (key, dense)
    return dense


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, length preserving."""

    def __init__(self, in_ch: int, out_ch: int, kernel_size: int, n_groups: int) -> None:
        super().__init__(
            nn.Conv1d(in_ch, out_ch, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, out_ch),
            nn.Mish(),
        )

    def forward(self, x: Tensor) -> Tensor:
        """(B, in_ch, H) -> (B, out_ch, H)."""
        layer, norm, _ = self
        return F.mish(group_norm(norm, conv(layer, x)))


class ConditionalResidualBlock1d(nn.Module):
    """Two conv blocks with FiLM (per-channel scale and bias) from the condition in between."""

    def __init__(self, in_ch: int, out_ch: int, cond_dim: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.block1 = Conv1dBlock(in_ch, out_ch, kernel_size, n_groups)
        self.block2 = Conv1dBlock(out_ch, out_ch, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out_ch))
        self.residual = nn.Conv1d(in_ch, out_ch, 1) if in_ch != out_ch else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor, mish_cond: Tensor | None = None) -> Tensor:
        """x: (B, in_ch, H), cond: (B, cond_dim) -> (B, out_ch, H).

        ``mish_cond``: ``mish(cond)`` when the caller has it (every block of the U-Net applies
        the same Mish to the same condition, so the U-Net computes it once).
        """
        out = self.block1(x)
        mish_cond = F.mish(cond) if mish_cond is None else mish_cond
        scale, bias = linear(self.film[1], mish_cond).unsqueeze(-1).chunk(2, dim=1)
        out = self.block2(torch.addcmul(bias, scale, out))
        residual = self.residual
        return out + (x if isinstance(residual, nn.Identity) else conv(residual, x))


class ConditionalUnet1d(nn.Module):
    """Velocity / noise network: maps a noisy action sequence, a time and a condition to
    a sequence of the same length.

    Args:
        action_dim: D, channels of the action sequence.
        out_dim: channels of the output (default D); e.g. 7 for the SO(3) objective predicting
            velocities, whose input is the 10-D layout and whose output has an angular velocity
            for rot6d.
        cond_dim: size of the global condition (encoded observation history).
        down_dims: channel widths per level; the sequence is halved between levels, so the
            horizon must be divisible by ``2 ** (len(down_dims) - 1)``.
        kernel_size: temporal kernel of every convolution.
        n_groups: GroupNorm groups (must divide every width).
        time_embed_dim: size of the sinusoidal time embedding.
    """

    def __init__(
        self,
        action_dim: int,
        cond_dim: int,
        down_dims: Sequence[int],
        out_dim: int | None = None,
        kernel_size: int = 5,
        n_groups: int = 8,
        time_embed_dim: int = 256,
    ) -> None:
        super().__init__()
        self.time_encoder = nn.Sequential(
            SinusoidalTimeEmbedding(time_embed_dim),
            nn.Linear(time_embed_dim, 4 * time_embed_dim),
            nn.Mish(),
            nn.Linear(4 * time_embed_dim, time_embed_dim),
        )
        film_dim = time_embed_dim + cond_dim
        widths = [action_dim, *down_dims]
        levels = list(zip(widths[:-1], widths[1:], strict=True))
        self.downsampling_factor = 2 ** (len(down_dims) - 1)

        def block(i: int, o: int) -> ConditionalResidualBlock1d:
            return ConditionalResidualBlock1d(i, o, film_dim, kernel_size, n_groups)

        self.down = nn.ModuleList()
        for level, (w_in, w_out) in enumerate(levels):
            is_last = level == len(levels) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        block(w_in, w_out),
                        block(w_out, w_out),
                        nn.Identity() if is_last else nn.Conv1d(w_out, w_out, 3, stride=2, padding=1),
                    ]
                )
            )
        self.mid = nn.ModuleList([block(down_dims[-1], down_dims[-1]), block(down_dims[-1], down_dims[-1])])
        self.up = nn.ModuleList()
        for w_in, w_out in reversed(levels[1:]):
            # Input: the level's output concatenated with the skip connection of the same width.
            self.up.append(
                nn.ModuleList(
                    [
                        block(2 * w_out, w_in),
                        block(w_in, w_in),
                        nn.ConvTranspose1d(w_in, w_in, 4, stride=2, padding=1),
                    ]
                )
            )
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
            nn.Conv1d(down_dims[0], out_dim or action_dim, 1),
        )

    def forward(self, x: Tensor, time: Tensor, cond: Tensor) -> Tensor:
        """Args:
            x: (B, H, D) action sequence.
            time: (B,) time value, already scaled by the objective.
            cond: (B, cond_dim) global condition.
        Returns:
            (B, H, out_dim).
        """
        embed, hidden, _, last = self.time_encoder
        time_features = linear(last, F.mish(linear(hidden, embed(time))))
        film = torch.cat([time_features, cond], dim=-1)
        mish_film = F.mish(film)
        h = x.transpose(1, 2)  # (B, D, H)
        skips = []
        for res1, res2, downsample in self.down:
            h = res2(res1(h, film, mish_film), film, mish_film)
            skips.append(h)
            h = h if isinstance(downsample, nn.Identity) else conv(downsample, h)
        for res in self.mid:
            h = res(h, film, mish_film)
        # Up level i joins the skip of the same length: the deepest first; the full-length
        # skip of level 0 is not joined (as in Diffusion Policy).
        for (res1, res2, upsample), skip in zip(self.up, reversed(skips[1:]), strict=True):
            h = torch.cat([h, skip], dim=1)
            h = conv(upsample, res2(res1(h, film, mish_film), film, mish_film))
        block, projection = self.final
        return conv(projection, block(h)).transpose(1, 2)

    def train(self, mode: bool = True) -> ConditionalUnet1d:
        """Also drops the convolutions' dense matrices (:func:`conv`): weights written through
        ``.data`` while the model was in another mode are not seen otherwise."""
        clear_dense_cache(self)
        return super().train(mode)
