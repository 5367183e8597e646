"""Integrators of velocity fields, from t = 0 (the source) to t = 1 (the data).

A solver knows only time stepping: the objective hands it a velocity function and the path's
way of moving a point along a velocity, so one Euler loop serves flat and curved spaces alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from torch import Tensor

State = TypeVar("State")  # a tensor, or a tuple of them (a point of a product space)


def euler(
    state: State,
    velocity: Callable[[State, float], State],
    advance: Callable[[State, State, float], State],
    times: Tensor,
) -> State:
    """Explicit Euler over the time grid ``times``.

    Args:
        state: the start point (t = times[0]).
        velocity: ``(state, t) -> velocity`` at that point and time.
        advance: ``(state, velocity, dt) -> state`` one step along a velocity (``z + dt v``
            in Euclidean space, ``R Exp(dt w)`` on SO(3)).
        times: (k + 1,) increasing times, e.g. from :func:`.schedules.integration_times`.
    Returns:
        The point at ``times[-1]``.
    """
    grid = times.tolist()
    for t, t_next in zip(grid[:-1], grid[1:], strict=True):
        state = advance(state, velocity(state, t), t_next - t)
    return state
