"""The chance level of each task: how often random actions solve it, beside the scripted expert.

    python benchmarks/bench_chance.py [--suite panda] [--tasks open_drawer close_door]
        [--expert-episodes 20] [--episodes 200]

For each task: the expert runs ``--expert-episodes`` episodes (seeds from 1000); their actions
span the box that the benchmark's ``random_actions`` row draws xyz from (there, the recorded
demos' box). Then ``--episodes`` episodes from lerobot-eval's evaluation seeds (from 20000) are
driven by a new random action every tick (:meth:`~lerobot_pointflowmatch.envs.suites.Suite.random_action`),
for the task's whole time limit, and counted by the task's own success rule. Physics only,
nothing rendered. The table gives the rate with a 95 % Wilson interval, the expert's success,
and when the random successes happened (first successful tick).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from lerobot_pointflowmatch.envs.rollouts import count_successes
from lerobot_pointflowmatch.envs.suites import SUITES, get_suite


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % interval (fractions) of a binomial rate: honest at 0 successes, unlike p +- 2 SE."""
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def expert_box(env, suite, episodes: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(low, high) of the expert's actions over ``episodes`` episodes, and how many it solved."""
    actions: list = []
    solved = count_successes(env, suite, "expert", episodes, 1000, None, None, taken=actions)
    return np.min(actions, axis=0), np.max(actions, axis=0), solved


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--suite", default="panda", choices=sorted(SUITES))
    parser.add_argument("--tasks", nargs="+", default=None, help="default: the suite's benchmark tasks")
    parser.add_argument("--expert-episodes", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    suite = get_suite(args.suite)
    tasks = [suite.check_task(task) for task in (args.tasks or suite.benchmark_tasks)]

    rows = []
    for task in tasks:
        env = suite.make_env(task)
        start = time.perf_counter()
        try:
            low, high, solved = expert_box(env, suite, args.expert_episodes)
            rng = np.random.default_rng(0)
            random_successes = count_successes(
                env, suite, "random", args.episodes, 20_000, None, rng, (low, high)
            )
            limit = env.unwrapped.episode_steps
        finally:
            env.close()
        low_ci, high_ci = wilson_interval(random_successes, args.episodes)
        rate = f"{100 * random_successes / args.episodes:.1f} % ({random_successes} / {args.episodes})"
        interval = f"{100 * low_ci:.1f} to {100 * high_ci:.1f} %"
        expert = f"{solved} / {args.expert_episodes}"
        seconds = time.perf_counter() - start
        rows.append(f"| `{task}` | {limit} | {rate} | {interval} | {expert} | {seconds:.0f} s |")
        print(rows[-1], flush=True)

    print()
    print("| task | time limit (ticks) | random actions | 95 % interval | expert | seconds |")
    print("|---|---:|---:|---|---:|---:|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
