"""Episodes driven without a policy (the benchmark's chance level and expert rows)."""

from __future__ import annotations

import numpy as np

from lerobot_pointflowmatch.envs.rollouts import count_successes
from lerobot_pointflowmatch.envs.suites import get_suite


def test_count_successes_counts_the_expert_and_not_a_frozen_hand():
    """The expert solves its episodes; random actions in a box of zero width around the start pose
    (hand still, only the rotation and the gripper random) solve none. Both within the task's time
    limit, physics only."""
    suite = get_suite("panda")
    env = suite.make_env("open_drawer")
    try:
        rng = np.random.default_rng(0)
        assert count_successes(env, suite, "expert", 2, 0, None, rng) == 2
        env.reset(seed=0)
        start = env.unwrapped.sim.agent_pos().astype(np.float64)
        assert count_successes(env, suite, "random", 2, 0, 30, rng, (start, start)) == 0
    finally:
        env.close()
