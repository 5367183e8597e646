"""PointNet encoder without T-nets (Qi et al., 2017), as used by PointFlowMatch.

A shared per-point MLP lifts every point to a feature, a max-pool over points makes
the feature order-invariant, and a small head maps it to the embedding.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_pointflowmatch.models.layer_calls import layer_norm, linear

NORMS = ("batch", "layer", "none")


def _norm(kind: str, width: int) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm1d(width)
    if kind == "layer":
        return nn.LayerNorm(width)
    if kind == "none":
        return nn.Identity()
    raise ValueError(f"Unknown PointNet norm {kind!r}; choose one of {NORMS}.")


class PointNetEncoder(nn.Module):
    """Per-point MLP -> max-pool -> MLP head.

    Args:
        in_dim: channels per point (3 for xyz, 6 with colour).
        point_dims: widths of the shared per-point layers, e.g. (64, 128, 1024). A ReLU
            follows every layer but the last, whose features go straight into the max-pool.
        head_dims: widths of the head after pooling, e.g. (512, 256); the last one is the
            embedding size. Each layer is preceded by a Mish.
        norm: "batch" (the paper), "layer" (no batch statistics: identical in train and
            eval mode and under DDP) or "none".
    """

    def __init__(
        self,
        in_dim: int,
        point_dims: Sequence[int],
        head_dims: Sequence[int],
        norm: str = "layer",
    ) -> None:
        super().__init__()
        if not point_dims or not head_dims:
            raise ValueError("PointNet needs at least one per-point layer and one head layer.")
        self.norm_kind = norm
        self.point_layers = nn.ModuleList()
        self.point_norms = nn.ModuleList()
        width = in_dim
        for out in point_dims:
            self.point_layers.append(nn.Linear(width, out))
            self.point_norms.append(_norm(norm, out))
            width = out
        head: list[nn.Module] = []
        for out in head_dims:
            head += [nn.Mish(), nn.Linear(width, out)]
            width = out
        self.head = nn.Sequential(*head)
        self.out_dim = width

    def forward(self, points: Tensor) -> Tensor:
        """Encode point clouds.

        Args:
            points: (..., N, C) with C = ``in_dim``.
        Returns:
            (..., out_dim) one embedding per cloud.
        """
        lead, (n_points, channels) = points.shape[:-2], points.shape[-2:]
        x = points.reshape(-1, n_points, channels)
        last = len(self.point_layers) - 1
        for i, (layer, norm) in enumerate(zip(self.point_layers, self.point_norms, strict=True)):
            x = linear(layer, x)  # the function where the module call's overhead would show
            if self.norm_kind == "batch":
                # BatchNorm1d normalizes over every point of every cloud in the batch.
                x = norm(x.flatten(0, 1)).view_as(x)
            elif self.norm_kind == "layer":
                x = layer_norm(norm, x)
            if i < last:
                x = torch.relu(x)
        # max, not amax: on a CPU amax's backward (which splits the gradient among tied points)
        # costs more than the rest of the encoder's; max gives a tie's gradient to one point, and
        # tied points (duplicates, as in a padded cloud) give the weights the same gradient.
        x = x.max(dim=1).values
        for layer in self.head[1::2]:  # (Mish, Linear) pairs
            x = linear(layer, F.mish(x))
        return x.reshape(*lead, self.out_dim)
