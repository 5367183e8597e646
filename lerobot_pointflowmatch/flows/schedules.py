"""Time grids for integrating a flow from t = 0 (noise) to t = 1 (data)."""

from __future__ import annotations

import torch
from torch import Tensor

SCHEDULES = ("uniform", "exponential")


def integration_times(num_steps: int, schedule: str = "uniform", decay: float = 4.0) -> Tensor:
    """Times t_0 = 0 < t_1 < ... < t_k = 1 for k explicit Euler steps.

    ``exponential`` takes steps ``dt_i`` proportional to ``exp(-decay * i / k)``: large
    steps while the sample is still noise, small ones near the data, as the reference
    implementation does.

    Args:
        num_steps: k >= 1.
        schedule: "uniform" or "exponential".
        decay: rate of the exponential shrinking.
    Returns:
        (k + 1,) float64 times, exactly 0 first and 1 last.
    """
    if num_steps < 1:
        raise ValueError(f"num_inference_steps must be >= 1, got {num_steps}")
    if schedule == "uniform":
        dt = torch.ones(num_steps, dtype=torch.float64)
    elif schedule == "exponential":
        dt = torch.exp(-decay * torch.arange(num_steps, dtype=torch.float64) / num_steps)
    else:
        raise ValueError(f"Unknown integration schedule {schedule!r}; choose one of {SCHEDULES}.")
    times = torch.cat([torch.zeros(1, dtype=torch.float64), torch.cumsum(dt / dt.sum(), 0)])
    times[-1] = 1.0
    return times
