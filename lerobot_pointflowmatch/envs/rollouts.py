"""Episodes driven without a policy: the scripted expert, or random actions (the chance level),
counted by the task's own success rule."""

from __future__ import annotations


def count_successes(
    env,
    suite,
    rollout: str,
    episodes: int,
    first_seed: int,
    limit: int | None,
    rng,
    action_box: tuple | None = None,
    taken: list | None = None,
) -> int:
    """How many of the episodes ``reset(seed=first_seed + i)`` the ``random`` actions (a new one
    every tick from ``rng``, in the (low, high) ``action_box`` of the suite's
    :meth:`~lerobot_pointflowmatch.envs.suites.Suite.random_action`) or the ``expert`` solve within
    ``limit`` ticks (None: the env's own), counted at the first successful tick. Physics only,
    nothing rendered. Every action is appended to ``taken`` when one is given (the expert's span
    the chance level's box)."""
    inner = env.unwrapped
    limit = limit or inner.episode_steps
    successes = 0
    for episode in range(episodes):
        env.reset(seed=first_seed + episode)
        for _ in range(limit):
            action = suite.random_action(rng, *action_box) if rollout == "random" else inner.expert_action()
            if taken is not None:
                taken.append(action)
            if inner.advance(action):
                successes += 1
                break
    return successes
