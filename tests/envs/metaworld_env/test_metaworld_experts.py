"""Slow: Meta-World's scripted experts solve their tasks through our env (its action clipping,
seeding, success and time limit), on DP3's protocol: 200-step episodes, a success at any step.

The experts read Meta-World's own 39-D observation (``env.expert_action()``), so the cloud's
size does not change what they do: 64 points keep the test short while every step still makes
its cloud.
"""

from __future__ import annotations

import pytest

# A module of the package itself: where Meta-World is missing, "metaworld" alone would import
# this test folder as a namespace package (tests/envs is on sys.path).
pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")

from lerobot_pointflowmatch.envs.metaworld.env import MetaWorldPointCloudEnv  # noqa: E402

pytestmark = pytest.mark.slow
SEEDS = range(10)
# DP3's tasks whose experts succeeded 10 / 10 on the raw Meta-World env (disassemble 9 / 10).
TASKS = [
    "drawer-open", "door-open", "button-press-topdown", "dial-turn", "handle-pull-side", "hammer",
    "coffee-pull", "sweep", "assembly", "push", "stick-push", "disassemble",
]  # fmt: skip


def expert_episode(env: MetaWorldPointCloudEnv, seed: int) -> int | None:
    """The step (1-based) at which the episode succeeds, or None if it is truncated first."""
    env.reset(seed=seed)
    for step in range(1, env.episode_steps + 1):
        _, _, terminated, truncated, info = env.step(env.expert_action())
        if terminated:
            assert info["is_success"] is True
            return step
        if truncated:
            return None
    return None


@pytest.mark.parametrize("task", TASKS)
def test_the_expert_succeeds_through_the_env(task):
    env = MetaWorldPointCloudEnv(task, render_mode=None, num_points=64)
    try:
        steps = [expert_episode(env, seed) for seed in SEEDS]
    finally:
        env.close()
    successes = sum(s is not None for s in steps)
    assert successes >= 9, f"{task}: {successes}/10 (first success steps {steps})"
