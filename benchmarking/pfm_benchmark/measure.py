"""What ``pfm-benchmark`` measures in its own process: a policy call's latency
(:func:`measure_latency`), and the evaluation episodes driven without a policy, the chance level
and the expert (:func:`rollout_success`)."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from lerobot_pointflowmatch.envs.rollouts import count_successes
from lerobot_pointflowmatch.envs.suites import get_suite
from pfm_benchmark.commands import evaluation_env
from pfm_benchmark.settings import Settings


def load_policy(checkpoint: Path, device: str, num_inference_steps: int | None = None):
    """(policy in eval mode, pre-processor, post-processor) of a saved ``pretrained_model``
    folder of any LeRobot policy, on ``device``, at ``num_inference_steps`` if given."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    import lerobot_pointflowmatch  # noqa: F401  (registers the policy and the envs)

    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.device = device
    if num_inference_steps is not None:
        config.num_inference_steps = num_inference_steps
    policy = get_policy_class(config.type).from_pretrained(checkpoint, config=config).eval()
    pre, post = make_pre_post_processors(
        config,
        pretrained_path=str(checkpoint),
        preprocessor_overrides={"device_processor": {"device": device}},
    )
    return policy, pre, post


def measure_latency(
    checkpoint: Path, settings: Settings, recording: dict, images: bool, k: int | None
) -> dict:
    """Median wall time of one policy call on a fixed observation, with an empty action queue.

    The observation is the first one of evaluation episode 0 (``reset(seed=eval_seed)``),
    converted as lerobot-eval converts it; each call is ``policy.reset()``, the saved
    pre-processor, ``select_action`` (so the whole chunk is predicted: encoding plus k
    integration or denoising steps) and the post-processor, after one warm-up call; the budget's
    ``latency_repeats`` calls on ``threads`` torch threads.
    """
    import numpy as np
    import torch
    from lerobot.envs.utils import preprocess_observation

    threads = torch.get_num_threads()
    torch.set_num_threads(settings.threads)
    try:
        policy, pre, post = load_policy(checkpoint, settings.device, k)
        env = get_suite(recording.get("suite", "panda")).make_env(**evaluation_env(recording, images))
        try:
            obs, _ = env.reset(seed=settings.eval_seed)
            description = env.unwrapped.task_description
        finally:
            env.close()
        batched = {
            key: (
                {c: v[None] for c, v in value.items()} if isinstance(value, dict) else np.asarray(value)[None]
            )
            for key, value in obs.items()
        }
        observation = preprocess_observation(batched) | {"task": [description]}

        def call() -> float:
            start = time.perf_counter()
            policy.reset()
            with torch.inference_mode():
                post(policy.select_action(pre(dict(observation))))
            if settings.device.startswith("cuda"):
                torch.cuda.synchronize()
            return time.perf_counter() - start

        call()
        times = [call() for _ in range(settings.latency_repeats)]
    finally:
        torch.set_num_threads(threads)
    return {
        "latency_ms": 1000 * statistics.median(times),
        "repeats": settings.latency_repeats,
        # LeRobot's diffusion: None means all of its num_train_timesteps DDPM steps.
        "num_inference_steps": getattr(policy.config, "num_inference_steps", None)
        or getattr(policy.config, "num_train_timesteps", None),
        "n_action_steps": getattr(policy.config, "n_action_steps", None),
    }


def rollout_success(settings: Settings, recording: dict, data_dir: Path, seed: int, rollout: str) -> dict:
    """The evaluation episodes driven without a policy: ``random`` actions (the chance level) or
    the task's scripted ``expert`` (the demos' source, on episodes the demos never saw).

    Episode i starts from ``reset(seed=eval_seed + i)``, as in lerobot-eval, and succeeds if the
    task's success rule holds at any tick within the time limit (lerobot-eval counts success the
    same way). A random action is new every tick (the suite's ``random_action``: for the Panda,
    xyz uniform in the box the demos' actions span, a uniformly random rotation and opening; for
    Meta-World, uniform in its action box), from a generator seeded with ``seed``. Only the
    physics runs: nothing is rendered after the reset.
    """
    import numpy as np

    suite = get_suite(recording.get("suite", "panda"))
    stats = json.loads((data_dir / "meta" / "stats.json").read_text())["action"]
    low, high = np.asarray(stats["min"], dtype=np.float64), np.asarray(stats["max"], dtype=np.float64)
    env = suite.make_env(**evaluation_env(recording, images=False))
    start = time.perf_counter()
    try:
        successes = count_successes(
            env,
            suite,
            rollout,
            settings.eval_episodes,
            settings.eval_seed,
            settings.episode_length,
            np.random.default_rng(seed),
            (low, high),
        )
    finally:
        env.close()
    return {
        "success": 100.0 * successes / settings.eval_episodes,
        "n_episodes": settings.eval_episodes,
        "eval_seconds": time.perf_counter() - start,
        "latency_ms": None,  # no policy
    }
