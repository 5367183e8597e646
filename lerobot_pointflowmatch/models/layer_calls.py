"""A layer called as its function on its parameters, or as the module where that would not be
the same call.

On the tiny tensors of one policy call (batch 1, a few action steps) a submodule call's own
overhead is comparable to the layer's arithmetic. A layer of another type than the plain torch
one (an adapter's wrapper, such as PEFT's LoRA layers) or with hooks is called as the module,
so that nothing it adds is skipped.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


def plain(layer: nn.Module, kind: type[nn.Module]) -> bool:
    """``layer`` is exactly a ``kind`` (not a subclass or a wrapper) and has no forward hooks."""
    return type(layer) is kind and not (layer._forward_hooks or layer._forward_pre_hooks)


def linear(layer: nn.Module, x: Tensor) -> Tensor:
    """``layer(x)`` for an ``nn.Linear``: (..., in_features) -> (..., out_features)."""
    return F.linear(x, layer.weight, layer.bias) if plain(layer, nn.Linear) else layer(x)


def layer_norm(layer: nn.Module, x: Tensor) -> Tensor:
    """``layer(x)`` for an ``nn.LayerNorm``."""
    if plain(layer, nn.LayerNorm):
        return F.layer_norm(x, layer.normalized_shape, layer.weight, layer.bias, layer.eps)
    return layer(x)


def group_norm(layer: nn.Module, x: Tensor) -> Tensor:
    """``layer(x)`` for an ``nn.GroupNorm``: (B, C, ...) -> (B, C, ...)."""
    if plain(layer, nn.GroupNorm):
        return F.group_norm(x, layer.num_groups, layer.weight, layer.bias, layer.eps)
    return layer(x)
