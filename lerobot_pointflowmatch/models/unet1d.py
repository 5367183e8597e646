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


def conv(layer: nn.Conv1d | nn.ConvTranspose1d, x: Tensor) -> Tensor:
    """``layer(x)`` for x (B, C_in, L) -> (B, C_out, L_out).

    Without autograd (inference) and for short sequences it is one matrix product of the
    flattened input with the layer's dense (C_in * L, C_out * L_out) matrix, which is derived
    from the weights once per weight version and length, then kept on the layer. A policy call
    runs about 35 convolutions on (1, C, <= 4) inputs, where conv1d's own overhead is several
    times its arithmetic. Otherwise (training, long sequences) it is torch's convolution.
    """
    length = x.shape[-1]
    if torch.is_grad_enabled() or length > DENSE_MAX_LENGTH:
        return _convolve(layer, x)
    dense = _dense_matrix(layer, x.shape[1], length, x)
    if dense is None:
        return _convolve(layer, x)
    matrix, bias = dense
    out = torch.addmm(bias, x.reshape(x.shape[0], -1), matrix)
    return out.view(x.shape[0], layer.out_channels, -1)


def _convolve(layer: nn.Conv1d | nn.ConvTranspose1d, x: Tensor) -> Tensor:
    """The layer's convolution called as a function (a module call costs as much on tiny inputs)."""
    if isinstance(layer, nn.ConvTranspose1d):
        return F.conv_transpose1d(
            x, layer.weight, layer.bias, layer.stride, layer.padding, layer.output_padding, layer.groups, layer.dilation
        )
    return F.conv1d(x, layer.weight, layer.bias, layer.stride, layer.padding, layer.dilation, layer.groups)


def _dense_matrix(
    layer: nn.Conv1d | nn.ConvTranspose1d, channels: int, length: int, like: Tensor
) -> tuple[Tensor, Tensor] | None:
    """(C_in * L, C_out * L_out) matrix and (C_out * L_out,) bias of ``layer`` on length-L
    inputs, from the layer's cache or built now; None when the matrix would be too large."""
    weight, bias = layer.weight, layer.bias
    key = (weight.data_ptr(), weight._version, None if bias is None else (bias.data_ptr(), bias._version),
           like.dtype, like.device)  # fmt: skip
    cache = layer.__dict__.setdefault("_dense_by_length", {})
    hit = cache.get(length)
    if hit is not None and hit[0] == key:
        return hit[1]
    out_length = _convolve(layer, like.new_zeros(1, channels, length)).shape[-1]
    if channels * length * layer.out_channels * out_length > DENSE_MAX_ELEMENTS:
        cache[length] = (key, None)
        return None
    with torch.inference_mode(False), torch.no_grad():
        # The layer applied to every unit input gives the matrix's rows exactly: each output is one
        # weight times 1 plus zeros.
        eye = torch.eye(channels * length, dtype=like.dtype, device=like.device).view(-1, channels, length)
        no_bias = _convolve(layer, eye) - (0 if bias is None else bias.detach()[:, None])
        matrix = no_bias.reshape(channels * length, -1).contiguous()
        flat_bias = (
            torch.zeros(matrix.shape[1], dtype=like.dtype, device=like.device)
            if bias is None
            else bias.detach().to(like).repeat_interleave(out_length)
        )
    cache[length] = (key, (matrix, flat_bias))
    return matrix, flat_bias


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
        # The layers' functions on their parameters: a policy call runs this block ~25 times on
        # tiny (B, C, H) tensors, where each submodule call's own overhead costs about as much
        # as the convolution.
        layer, norm, _ = self
        out = conv(layer, x)
        return F.mish(F.group_norm(out, norm.num_groups, norm.weight, norm.bias, norm.eps))


class ConditionalResidualBlock1d(nn.Module):
    """Two conv blocks with FiLM (per-channel scale and bias) from the condition in between."""

    def __init__(self, in_ch: int, out_ch: int, cond_dim: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.block1 = Conv1dBlock(in_ch, out_ch, kernel_size, n_groups)
        self.block2 = Conv1dBlock(out_ch, out_ch, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out_ch))
        self.residual = nn.Conv1d(in_ch, out_ch, 1) if in_ch != out_ch else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor, cond_activated: Tensor | None = None) -> Tensor:
        """x: (B, in_ch, H), cond: (B, cond_dim) -> (B, out_ch, H).

        ``cond_activated``: ``mish(cond)`` when the caller has it (every block of the U-Net
        applies the same Mish to the same condition, so it computes it once).
        """
        out = self.block1(x)
        film = self.film[1]
        cond_activated = F.mish(cond) if cond_activated is None else cond_activated
        scale, bias = F.linear(cond_activated, film.weight, film.bias).unsqueeze(-1).chunk(2, dim=1)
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
        embed, hidden, _, out = self.time_encoder
        time_features = F.linear(F.mish(F.linear(embed(time), hidden.weight, hidden.bias)), out.weight, out.bias)
        film = torch.cat([time_features, cond], dim=-1)
        act = F.mish(film)
        h = x.transpose(1, 2)  # (B, D, H)
        skips = []
        for res1, res2, downsample in self.down:
            h = res2(res1(h, film, act), film, act)
            skips.append(h)
            h = h if isinstance(downsample, nn.Identity) else conv(downsample, h)
        for res in self.mid:
            h = res(h, film, act)
        # Up level i joins the skip of the same length: the deepest first; the full-length
        # skip of level 0 is not joined (as in Diffusion Policy).
        for (res1, res2, upsample), skip in zip(self.up, reversed(skips[1:]), strict=True):
            h = torch.cat([h, skip], dim=1)
            h = conv(upsample, res2(res1(h, film, act), film, act))
        block, out = self.final
        return conv(out, block(h)).transpose(1, 2)
