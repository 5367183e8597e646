"""The runs behind ``pfm-benchmark`` (:mod:`lerobot_pointflowmatch.scripts.benchmark`): resolve a
budget into settings, build each CLI command (pfm-record, lerobot-train, lerobot-eval), run and
re-use them (:class:`Benchmark`), time one policy call (:func:`measure_latency`) and run the
chance level and the expert (:func:`rollout_success`), on the budget's suite's tasks. The
methods and budgets are in :mod:`~lerobot_pointflowmatch.benchmarking.budgets`, the report in
:mod:`~lerobot_pointflowmatch.benchmarking.report`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import shlex
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.benchmarking import results_file
from lerobot_pointflowmatch.benchmarking.budgets import BUDGETS, METHODS, Method, budget_name
from lerobot_pointflowmatch.benchmarking.locks import claimed
from lerobot_pointflowmatch.cli import (
    EVAL_SEED,
    cli_env,
    console_script,
    eval_progress,
    run_streaming,
    step,
    train_progress,
)
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings, cloud_argv
from lerobot_pointflowmatch.envs.suites import get_suite

LATENCY_FILE = "latency.json"
# lerobot-eval writes videos of its first 10 episodes (fixed, on every supported line); the envs
# render no others (--env.video_episodes). A periodic evaluation, which only scores a checkpoint
# along the training, renders its first episode, or none where its episodes run in a batch; the
# videos of episodes not rendered (black frames) are removed after the evaluation.
LEROBOT_EVAL_VIDEOS = 10
PERIODIC_EVAL_VIDEOS = 1


def resolve_settings(args: argparse.Namespace) -> dict:
    """The budget preset with the command line's overrides: everything a run depends on.

    Raises:
        ValueError: a budget or a task the suite does not have.
    """
    suite = get_suite(args.suite)
    name = budget_name(args.suite, args.budget)
    budget = BUDGETS[name]
    pick = lambda value, default: default if value is None else value  # noqa: E731
    tasks = [suite.check_task(t) for t in pick(args.tasks, budget.tasks)]
    if getattr(args, "eval_batch_size", None) is not None and args.eval_batch_size < 1:
        raise ValueError(f"--eval-batch-size must be >= 1, got {args.eval_batch_size}")
    settings = {
        "suite": args.suite,
        "budget": name,
        "tasks": tasks,
        "methods": suite_methods(suite, args.methods, budget.methods),
        "seeds": list(pick(args.seeds, budget.seeds)),
        "num_episodes": pick(args.num_episodes, budget.num_episodes),
        "steps": pick(args.steps, budget.steps),
        "batch_size": pick(args.batch_size, budget.batch_size),
        "eval_episodes": pick(args.eval_episodes, budget.eval_episodes),
        "ks": list(pick(args.ks, budget.ks)),
        "points": pick(args.points, budget.points),
        "cameras": list(budget.cameras) if budget.cameras else None,
        "image_camera": suite.image_camera,
        "image_size": budget.image_size,
        "episode_length": pick(args.episode_length, budget.episode_length),
        "num_workers": pick(args.num_workers, budget.num_workers),
        "threads": args.threads,
        "device": args.device,
        "latency_repeats": budget.latency_repeats,
        "pfm_flags": list(budget.pfm_flags),
        "objective_flags": {name: list(flags) for name, flags in budget.objective_flags.items()},
        "diffusion_flags": list(budget.diffusion_flags),
        "periodic_evals": pick(getattr(args, "periodic_evals", None), budget.periodic_evals),
        "periodic_episodes": pick(getattr(args, "periodic_episodes", None), budget.periodic_episodes),
        "periodic_methods": periodic_methods(
            getattr(args, "periodic_methods", None), budget.periodic_methods
        ),
        "eval_seed": EVAL_SEED,
        "eval_batch_size": pick(getattr(args, "eval_batch_size", None), budget.eval_batch_size),
        "trainings_from": str(args.trainings_from) if args.trainings_from else None,
    }
    return settings


def suite_methods(suite, asked: list[str] | None, budget_methods: tuple[str, ...] | None) -> list[str]:
    """The methods of a run: those asked for (each must apply to the suite's actions), else the
    budget's, else every method that applies and is not a variant (a method with flags of its
    own runs where a budget or --methods names it). A method applies when its objective can
    flow the suite's action layout (the layout its action names declare: no cfm_so3 on
    Meta-World's 4-D actions) and its own layout, if it sets one, has the suite's blocks."""
    from lerobot_pointflowmatch.flows import objective_configs
    from lerobot_pointflowmatch.geometry.layout import ActionLayout

    layout = ActionLayout.from_names(suite.action_names)
    shape = lambda lay: [(b.kind, b.width) for b in lay.blocks]  # noqa: E731

    def problems(name: str) -> list[str]:
        method = METHODS[name]
        if method.action_layout_spec is not None:
            own = ActionLayout.parse(method.action_layout_spec)
            if shape(own) != shape(layout):
                return [f"its action layout '{own}' does not fit the suite's actions ('{layout}')"]
        objective = method.objective
        return objective_configs()[objective]().layout_problems(layout) if objective else []

    if asked is not None:
        for name in asked:
            if problems(name):
                raise ValueError(
                    f"method {name} does not apply to the {suite.name} suite: {problems(name)[0]}"
                )
        return list(asked)
    every = [name for name, method in METHODS.items() if not method.policy_flags]
    return [name for name in (budget_methods or every) if not problems(name)]


# The settings a finished sub-run depends on: a resumed benchmark must keep them.
TRAINING_FINGERPRINT = (
    "num_episodes",
    "steps",
    "batch_size",
    "points",
    "cameras",
    "image_size",
    "pfm_flags",
    "objective_flags",
    "diffusion_flags",
    "suite",
    "periodic_evals",
)
# What a manifest written before a setting existed stands for.
SETTING_DEFAULTS = {
    "objective_flags": {},
    "suite": "panda",
    "periodic_evals": 0,
    "periodic_episodes": 20,
    "eval_batch_size": 1,  # runs before batched evaluations
}
FINGERPRINT = (
    *TRAINING_FINGERPRINT,
    "eval_episodes",
    "episode_length",
    "eval_seed",
    "trainings_from",
    "periodic_episodes",
)


def budget_changes(manifest: Path | dict, settings: dict, keys: tuple[str, ...]) -> str | None:
    """Which of ``keys`` the run of ``manifest`` (its benchmark.json, or its settings) had
    otherwise, or None."""
    before = manifest if isinstance(manifest, dict) else json.loads(manifest.read_text())
    before = {k: before.get(k, SETTING_DEFAULTS.get(k)) for k in keys}
    changed = [k for k in keys if before[k] != settings[k]]
    if not changed:
        return None
    return "; ".join(_setting_change(k, before[k], settings[k]) for k in changed)


def _setting_change(key: str, there, here) -> str:
    """One changed setting in words: a flag list by the flags only one side has."""
    lists = isinstance(there, list) and isinstance(here, list)
    if lists and all(str(f).startswith("--") for f in [*there, *here]):
        only = [f"`{f}` there only" for f in there if f not in here]
        only += [f"`{f}` here only" for f in here if f not in there]
        return f"{key}: {', '.join(only) or 'the same flags in another order'}"
    return f"{key}: {there} there, {here} here"


def recording_finished(data_dir: Path) -> bool:
    """Whether a pfm-record dataset was finalized: LeRobot writes ``meta/info.json`` when it
    creates the dataset and the episodes' metadata (``meta/episodes/**.parquet``) only when it
    finalizes, so a recording cut short has the first and not the second."""
    meta = data_dir / "meta"
    return (meta / "info.json").exists() and any((meta / "episodes").rglob("*.parquet"))


def check_trainings_from(settings: dict) -> None:
    """``--trainings-from``: an earlier pfm-benchmark run with the same training budget."""
    source = Path(settings["trainings_from"])
    manifest = source / "benchmark.json"
    if not manifest.exists():
        raise SystemExit(f"--trainings-from {source} is not a pfm-benchmark run (no benchmark.json).")
    changes = budget_changes(manifest, settings, TRAINING_FINGERPRINT)
    if changes:
        raise SystemExit(f"--trainings-from {source} was trained with another budget ({changes}).")


# ----------------------------------------------------------------------------- commands
def suite_of(settings: dict):
    return get_suite(settings.get("suite", "panda"))


def budget_cloud(settings: dict) -> CloudSettings:
    """How the budget's demos make their clouds (its points and cameras; the rest the suite's
    defaults)."""
    cameras = {"cameras": tuple(settings["cameras"])} if settings["cameras"] else {}
    return suite_of(settings).cloud_type(num_points=settings["points"], **cameras)


def record_command(settings: dict, task: str, data_dir: Path) -> list[str]:
    size = str(settings["image_size"])
    return [
        console_script("pfm-record"),
        "--suite", suite_of(settings).name,
        "--task", task,
        "--num-episodes", str(settings["num_episodes"]),
        "--root", str(data_dir),
        "--repo-id", f"local/pfm_{task}",
        *cloud_argv(budget_cloud(settings)),
        "--images", settings["image_camera"],
        "--image-size", size, size,
    ]  # fmt: skip


# LeRobot's diffusion as every supported line trains it the same way: a ResNet-18 from random
# weights (0.6+ default to ImageNet weights, a download) with group norm (0.6+ default to batch norm).
IMAGE_BASELINE_FLAGS = ("--policy.pretrained_backbone_weights=null", "--policy.use_group_norm=true")


def train_command(
    settings: dict, method: Method, task: str, seed: int, data_dir: Path, out: Path
) -> list[str]:
    steps = settings["steps"]
    # With periodic evaluations (DP3's statistic) a PointFlowMatch training keeps a checkpoint
    # every steps / periodic_evals steps (see periodic_steps); any other every steps /
    # RESUME_CHECKPOINTS steps, so that one stopped half-way resumes (resume_command), and those
    # checkpoints are pruned once it finished (prune_checkpoints).
    kept = periodic_steps(settings, method)
    save_freq = kept[0] if kept else max(1, steps // RESUME_CHECKPOINTS)
    if method.policy_type == "pointflowmatch":
        policy = [
            "--policy.type=pointflowmatch",
            f"--policy.objective.type={method.objective}",
            *settings["pfm_flags"],
            *settings["objective_flags"].get(method.objective, []),
            *method.own_flags,
        ]
    else:
        policy = [f"--policy.type={method.policy_type}", *IMAGE_BASELINE_FLAGS, *settings["diffusion_flags"]]
    return [
        console_script("lerobot-train"),
        *policy,
        f"--dataset.repo_id=local/pfm_{task}",
        f"--dataset.root={data_dir}",
        f"--policy.device={settings['device']}",
        "--policy.push_to_hub=false",
        f"--steps={steps}",
        f"--batch_size={settings['batch_size']}",
        f"--save_freq={save_freq}",
        f"--log_freq={max(1, steps // 10)}",
        f"--num_workers={settings['num_workers']}",
        f"--seed={seed}",
        *compat.train_cli_flags(),
        f"--output_dir={out}",
    ]


# The checkpoints a training without periodic evaluations saves to resume from (train_command).
RESUME_CHECKPOINTS = 10


def resume_command(train_dir: Path, data_dir: Path) -> list[str]:
    """lerobot-train continuing the training in ``train_dir`` from its ``checkpoints/last``:
    LeRobot's ``--resume`` reads the training's own config, and restores its weights, optimizer,
    scheduler, RNG state and (on 0.7) the data order, so the result is the uninterrupted
    training's. The demos and the output directory are passed again in case they moved."""
    config = train_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    return [
        console_script("lerobot-train"),
        f"--config_path={config}",
        "--resume=true",
        f"--dataset.root={data_dir}",
        f"--output_dir={train_dir}",
    ]


def prune_checkpoints(train_dir: Path, keep: set[int]) -> list[Path]:
    """Remove the checkpoints of the finished training in ``train_dir`` that were saved only to
    resume it (steps not in ``keep``; ``last``'s is always kept); returns those removed."""
    checkpoints = train_dir / "checkpoints"
    last = (checkpoints / "last").resolve()
    removed = []
    for path in sorted(checkpoints.iterdir()) if checkpoints.is_dir() else []:
        if path.name.isdigit() and int(path.name) not in keep and path.resolve() != last:
            shutil.rmtree(path)
            removed.append(path)
    return removed


def periodic_methods(asked: list[str] | None, budget_methods: tuple[str, ...] | None) -> list[str] | None:
    """``--periodic-methods`` (else the budget's): the PointFlowMatch methods that get periodic
    evaluations, None for all; a ValueError names a method that is not one."""
    chosen = asked if asked is not None else budget_methods
    if chosen is None:
        return None
    pointflowmatch = [name for name, m in METHODS.items() if m.policy_type == "pointflowmatch"]
    unknown = [name for name in chosen if name not in pointflowmatch]
    if unknown:
        raise ValueError(
            f"--periodic-methods {unknown}: not PointFlowMatch methods (those are {pointflowmatch})."
        )
    return list(chosen)


def periodic_steps(settings: dict, method: Method) -> list[int]:
    """The training steps whose checkpoints make DP3's statistic (none for other methods, nor
    for PointFlowMatch methods outside the settings' ``periodic_methods``)."""
    n = settings.get("periodic_evals", 0)
    chosen = settings.get("periodic_methods")
    if not n or method.policy_type != "pointflowmatch" or (chosen is not None and method.name not in chosen):
        return []
    every = max(1, settings["steps"] // n)
    return [every * i for i in range(1, n + 1) if every * i <= settings["steps"]]


def budget_recording(settings: dict, task: str) -> dict:
    """The env settings (:func:`resolve_env_settings`) that pfm-record writes for the budget's demos."""
    from lerobot_pointflowmatch.data.recording_settings import resolve_env_settings

    size = settings["image_size"]
    env = {
        "cloud": budget_cloud(settings),
        "image_cameras": (settings["image_camera"],),
        "image_size": (size, size),
    }
    return resolve_env_settings(task, env, suite_of(settings).name)


def evaluation_env(recording: dict, images: bool) -> dict:
    """The suite's ``make_env`` arguments rebuilding a recording's env (``images``: with its RGB
    images), its cloud where this LeRobot line's ``preprocess_observation`` passes it on."""
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in recording.items() if k != "suite"}
    kwargs["cloud_key"] = compat.ENV_CLOUD_KEY
    if not images:
        kwargs["image_cameras"] = ()
    return kwargs


def eval_command(
    settings: dict,
    method: Method,
    recording: dict,
    checkpoint: Path,
    out: Path,
    k: int | None,
    episodes: int | None = None,
    videos: int = LEROBOT_EVAL_VIDEOS,
) -> list[str]:
    """``recording``: the demos' env settings, so the evaluation's clouds are made as theirs were;
    ``episodes``: other than the budget's ``eval_episodes`` (the periodic evaluations');
    ``videos``: the episodes whose video frames are rendered. The episodes run in batches of
    the budget's ``eval_batch_size``, side by side in one process (async workers would each
    import the whole stack); each env of a batch renders its first ``videos // batch`` episodes,
    so a batched periodic evaluation renders none."""
    from lerobot_pointflowmatch.data.recording_settings import eval_env_flags

    length = settings["episode_length"]
    n_episodes = episodes or settings["eval_episodes"]
    batch = eval_batch(settings, episodes)
    return [
        console_script("lerobot-eval"),
        f"--policy.path={checkpoint}",
        f"--policy.device={settings['device']}",
        *([f"--policy.num_inference_steps={k}"] if k is not None else []),
        *eval_env_flags(recording, images=method.images),
        *([f"--env.episode_length={length}"] if length else []),
        f"--eval.n_episodes={n_episodes}",
        f"--eval.batch_size={batch}",
        "--eval.use_async_envs=false",
        f"--env.video_episodes={videos_per_env(settings, episodes, videos)}",
        f"--seed={settings['eval_seed']}",
        f"--output_dir={out}",
    ]


def eval_batch(settings: dict, episodes: int | None = None) -> int:
    """The envs lerobot-eval steps side by side: the budget's batch, never more than the episodes."""
    return min(settings["eval_batch_size"], episodes or settings["eval_episodes"])


def videos_per_env(settings: dict, episodes: int | None, videos: int) -> int:
    """The episodes each env of a batch renders (``--env.video_episodes``) so that the first
    ``videos`` of lerobot-eval's are rendered, in whole batches."""
    return videos // eval_batch(settings, episodes)


def rendered_episodes(settings: dict, episodes: int | None, videos: int) -> int:
    """How many of lerobot-eval's first episodes the envs render (:func:`eval_command`)."""
    return videos_per_env(settings, episodes, videos) * eval_batch(settings, episodes)


def remove_black_videos(eval_dir: Path, rendered: int) -> list[Path]:
    """Remove lerobot-eval's videos of the episodes past the first ``rendered`` (the env rendered
    none of their frames) and their paths in ``eval_info.json``; the removed videos.

    lerobot-eval names them ``eval_episode_<n>.mp4``, n counting its rendered episodes in order."""
    black = [
        video
        for video in sorted(eval_dir.glob("videos/**/eval_episode_*.mp4"))
        if int(video.stem.rsplit("_", 1)[1]) >= rendered
    ]
    if not black:
        return []
    # Matched by their path under eval_dir: lerobot-eval writes them as its --output_dir was given.
    gone = tuple(str(video.relative_to(eval_dir)) for video in black)
    for video in black:
        video.unlink()

    def keep_existing(node):
        # "video_paths" sits in the overall and per-task entries, where each LeRobot line puts them.
        if isinstance(node, dict):
            return {
                key: [path for path in value if not str(path).endswith(gone)]
                if key == "video_paths" and isinstance(value, list)
                else keep_existing(value)
                for key, value in node.items()
            }
        if isinstance(node, list):
            return [keep_existing(value) for value in node]
        return node

    info_path = eval_dir / "eval_info.json"
    if info_path.exists():
        info_path.write_text(json.dumps(keep_existing(json.loads(info_path.read_text())), indent=2))
    return black


def shown(command: list[str]) -> str:
    """The command as a user types it (console scripts by name, paths as given)."""
    return shlex.join([Path(command[0]).name, *command[1:]])


# ----------------------------------------------------------------------------- latency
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
    checkpoint: Path, settings: dict, recording: dict, images: bool, k: int | None, repeats: int
) -> dict:
    """Median wall time of one policy call on a fixed observation, with an empty action queue.

    The observation is the first one of evaluation episode 0 (``reset(seed=eval_seed)``),
    converted as lerobot-eval converts it; each call is ``policy.reset()``, the saved
    pre-processor, ``select_action`` (so the whole chunk is predicted: encoding plus k
    integration or denoising steps) and the post-processor, after one warm-up call.
    """
    import numpy as np
    import torch
    from lerobot.envs.utils import preprocess_observation

    threads = torch.get_num_threads()
    torch.set_num_threads(settings["threads"])
    try:
        policy, pre, post = load_policy(checkpoint, settings["device"], k)
        env = get_suite(recording.get("suite", "panda")).make_env(**evaluation_env(recording, images))
        try:
            obs, _ = env.reset(seed=settings["eval_seed"])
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
            if settings["device"].startswith("cuda"):
                torch.cuda.synchronize()
            return time.perf_counter() - start

        call()
        times = [call() for _ in range(repeats)]
    finally:
        torch.set_num_threads(threads)
    return {
        "latency_ms": 1000 * statistics.median(times),
        "repeats": repeats,
        # LeRobot's diffusion: None means all of its num_train_timesteps DDPM steps.
        "num_inference_steps": getattr(policy.config, "num_inference_steps", None)
        or getattr(policy.config, "num_train_timesteps", None),
        "n_action_steps": getattr(policy.config, "n_action_steps", None),
    }


# ----------------------------------------------------------------------------- chance level, expert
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
    :meth:`~Suite.random_action`) or the ``expert`` solve within ``limit`` ticks (None: the
    env's own), counted at the first successful tick. Physics only, nothing rendered. Every
    action is appended to ``taken`` when one is given (the expert's span the chance level's box)."""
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


def rollout_success(settings: dict, recording: dict, data_dir: Path, seed: int, rollout: str) -> dict:
    """The evaluation episodes driven without a policy: ``random`` actions (the chance level) or
    the task's scripted ``expert`` (the demos' source, on episodes the demos never saw).

    Episode i starts from ``reset(seed=eval_seed + i)``, as in lerobot-eval, and succeeds if the
    task's success rule holds at any tick within the time limit (lerobot-eval counts success the
    same way). A random action is new every tick (the suite's :meth:`~Suite.random_action`: for
    the Panda, xyz uniform in the box the demos' actions span, a uniformly random rotation and
    opening; for Meta-World, uniform in its action box), from a generator seeded with ``seed``.
    Only the physics runs: nothing is rendered after the reset.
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
            settings["eval_episodes"],
            settings["eval_seed"],
            settings["episode_length"],
            np.random.default_rng(seed),
            (low, high),
        )
    finally:
        env.close()
    return {
        "success": 100.0 * successes / settings["eval_episodes"],
        "n_episodes": settings["eval_episodes"],
        "eval_seconds": time.perf_counter() - start,
        "latency_ms": None,  # no policy
    }


# ----------------------------------------------------------------------------- runs
def last_step_file(train_dir: Path) -> Path:
    """The file in which LeRobot notes the step of ``train_dir``'s checkpoint ``last``."""
    return train_dir / "checkpoints" / "last" / "training_state" / "training_step.json"


def trained_step(train_dir: Path) -> int | None:
    """The step of the loadable checkpoint ``checkpoints/last`` of ``train_dir`` (a
    ``lerobot-train --output_dir``), None without one."""
    last, state = train_dir / "checkpoints" / "last", last_step_file(train_dir)
    if not (last / "pretrained_model" / "train_config.json").exists() or not state.exists():
        return None
    return int(json.loads(state.read_text())["step"])


def trained_to(train_dir: Path, steps: int) -> bool:
    """Whether ``train_dir`` holds a training that reached ``steps``. A loadable ``last`` is not
    enough: LeRobot saves one every ``save_freq`` steps, so a training stopped half-way leaves
    ``last`` at an earlier step."""
    step = trained_step(train_dir)
    return step is not None and step >= steps


# What a sub-run directory holds of one training: its logs and its checkpoints' evaluations.
TRAINING_OUTPUTS = ("train", "eval", "periodic_")


def set_aside_earlier_training(sub: Path) -> None:
    """Before ``sub``'s training is made (again): an earlier one's checkpoints, logs and
    evaluations go into one folder beside them, kept, and no evaluation of the earlier checkpoint
    is taken for the new one's."""
    earlier = sorted(p for p in sub.iterdir() if p.name.startswith(TRAINING_OUTPUTS)) if sub.exists() else []
    if not earlier:
        return
    target = sub / f"earlier-{datetime.now():%Y%m%d-%H%M%S}"
    target.mkdir()
    for path in earlier:
        path.rename(target / path.name)
    step(f"    moved the earlier training's logs and evaluations aside to {target}")


# In a sub-run's directory while a process runs it; in a task's while one records its demos.
RUNNING_LOCK, RECORDING_LOCK = ".running.lock", ".recording.lock"


# In a sub-run directory: the attempts of a training that was stopped and resumed.
RESUMES_FILE = "train.resumes.json"


def resume_log(trained: Path, from_step: int) -> Path:
    """The log of the attempt resuming ``trained``'s training from ``from_step``."""
    return trained / f"train_resumed_{from_step:06d}.log"


def training_resumes(trained: Path) -> list[dict]:
    """The resumes of the training in ``trained`` (a sub-run directory), oldest first: each
    ``{"from_step", "seconds_before" (the stopped attempt's, to its last checkpoint), "commit"}``."""
    path = trained / RESUMES_FILE
    return json.loads(path.read_text()) if path.exists() else []


def resumed_training(trained: Path, resumes: list[dict]) -> tuple[float, str, str]:
    """(seconds, command, commit) of a training finished by resuming: its attempts' seconds
    summed, its first command (the resumes only continue it), the commits of its attempts joined
    by '+' (one where all are the same)."""
    seconds = sum(r["seconds_before"] for r in resumes) + previous_seconds(
        resume_log(trained, resumes[-1]["from_step"])
    )
    commits = [previous_commit(trained / "train.log"), *(r["commit"] for r in resumes)]
    return seconds, previous_command(trained / "train.log") or "", "+".join(dict.fromkeys(commits))


def move_aside(path: Path) -> None:
    """An unfinished sub-run: keep it, under another name, for inspection."""
    target = path.with_name(f"{path.name}.incomplete-{datetime.now():%Y%m%d-%H%M%S}")
    path.rename(target)
    step(f"    moved the unfinished {path} aside to {target.name}")


def run_logged(command: list[str], log: Path, settings: dict, show) -> float:
    """Run a CLI (output to ``log``), note its command; returns its seconds."""
    (log.parent / f"{log.stem}.command.txt").write_text(shown(command) + "\n")
    # Runs of one --output-dir may span code changes (--resume): the report lists the commits.
    # Written first, so that a run stopped half-way (a training resumed later) names its code too.
    (log.parent / f"{log.stem}.commit").write_text(f"{code_commit() or 'unknown'}\n")
    # And the simulators and learning stack: one run directory can span venvs (MuJoCo 4.0 to 4.2).
    (log.parent / f"{log.stem}.software").write_text(software_versions() + "\n")
    start = time.perf_counter()
    run_streaming(command, log, cli_env(settings["threads"]), show)
    seconds = time.perf_counter() - start
    (log.parent / f"{log.stem}.seconds").write_text(f"{seconds:.1f}\n")
    return seconds


def previous_command(log: Path) -> str | None:
    path = log.parent / f"{log.stem}.command.txt"
    return path.read_text().strip() if path.exists() else None


def previous_seconds(log: Path) -> float:
    path = log.parent / f"{log.stem}.seconds"
    return float(path.read_text()) if path.exists() else math.nan


def noted_beside(log: Path, kind: str) -> str | None:
    """What :func:`run_logged` wrote beside ``log`` (``kind``: ``commit``, ``software``); None for a
    CLI run before that was noted."""
    path = log.parent / f"{log.stem}.{kind}"
    return path.read_text().strip() if path.exists() else None


def previous_commit(log: Path) -> str:
    return noted_beside(log, "commit") or "unknown"


def record_progress(line: str) -> str | None:
    return line.strip() if "kept " in line or "Error" in line else None


class Benchmark:
    """The runs of one invocation into ``run_dir``, and their record (:mod:`.results_file`).

    ``results_copy``: a second copy of the record (``--results-json``), merged in at the start,
    so a run directory that lost its files (or a new one) re-uses every sub-run recorded there
    complete.
    """

    def __init__(
        self, settings: dict, run_dir: Path, report_only: bool = False, results_copy: Path | None = None
    ):
        self.settings, self.run_dir, self.report_only = settings, run_dir, report_only
        self.results_copy = results_copy
        self.missing: list[str] = []  # with report_only: the runs not finished
        self.failures: list[str] = []
        self.recordings: dict[str, dict] = {}  # task -> its demos' env settings (see demos_recording)
        self.data_dirs: dict[str, Path | None] = {}  # task -> its demos (None: not there / failed)
        # Where the demos and trainings are: this run's, or those of --trainings-from (read only).
        self.trainings_elsewhere = bool(settings.get("trainings_from"))
        self.trainings_dir = Path(settings["trainings_from"]) if self.trainings_elsewhere else run_dir
        self.results = results_file.load(run_dir / results_file.RESULTS_FILE)
        if results_copy is not None:
            self.results = results_file.merge(self.results, results_file.load(results_copy))
        self.results.setdefault("demos", {})
        if not report_only:  # a record's settings are its first save's: --resume checks against them
            self.results["settings"] = settings
        # The sub-runs and demos this process wrote into the record (the others: other processes').
        self.touched: set[tuple[str, str, str]] = set()
        self.touched_demos: set[str] = set()

    def save(self) -> None:
        """Write the record into the run directory and to ``results_copy`` (never with
        ``report_only``, which writes nothing but the report)."""
        if self.report_only:
            return
        for path in [self.run_dir / results_file.RESULTS_FILE] + (
            [self.results_copy] if self.results_copy else []
        ):
            results_file.save(path, self.results, self.touched, self.touched_demos)

    def entry(self, task: str, method: Method, seed: int) -> dict:
        entry = (
            self.results["runs"].setdefault(task, {}).setdefault(method.name, {}).setdefault(str(seed), {})
        )
        if not self.report_only:
            self.touched.add((task, method.name, str(seed)))
        return entry

    def expected_results(self, method: Method) -> list[tuple[str, ...]]:
        """Where a finished sub-run of ``method`` keeps its results in its entry."""
        slots = [("main",)]
        if method.rollout:
            return slots
        slots += [("k", str(k)) for k in (self.settings["ks"] if method.k_sweep else [])]
        slots += [("periodic", str(at)) for at in periodic_steps(self.settings, method)]
        return slots

    def recorded(self, task: str, method: Method, seed: int) -> bool:
        """Whether the record holds every result of this sub-run (then it is not run again,
        whatever files the run directory still has)."""
        entry = self.results["runs"].get(task, {}).get(method.name, {}).get(str(seed))
        if not entry:
            return False
        for slot in self.expected_results(method):
            where = entry
            for key in slot:
                where = where.get(key) if isinstance(where, dict) else None
            if not where:
                return False
        return True

    def cli(
        self, command: list[str], log: Path, show, done: Callable[[], bool]
    ) -> tuple[float, str, str] | None:
        """Run unless ``done()`` (then re-use what is there): its (seconds, command, commit),
        ``None`` when it failed or was not run (``report_only``)."""
        if done():
            return (
                previous_seconds(log),
                previous_command(log) or shown(command),
                previous_commit(log),
            )
        if self.report_only:
            self.missing.append(str(log.parent / log.stem))
            return None
        try:
            seconds = run_logged(command, log, self.settings, show)
        except SystemExit as error:
            self.failures.append(str(error))
            step(f"    FAILED: {error}")
            return None
        return seconds, shown(command), previous_commit(log)

    def demos(self, task: str) -> Path | None:
        """The task's demos, recorded on first use (None: not there, or pfm-record failed)."""
        if task not in self.data_dirs:
            self.data_dirs[task] = self.record(task)
        return self.data_dirs[task]

    def record(self, task: str) -> Path | None:
        data_dir = self.trainings_dir / task / "data"
        if self.trainings_elsewhere:  # never record there
            if not recording_finished(data_dir):
                self.missing.append(str(data_dir))
                step(f"{task}: no demos in --trainings-from {self.trainings_dir}; skipped")
                return None
            step(f"{task}: re-using the demos at {data_dir} (--trainings-from)")
        else:
            # Wait for another process recording these demos, then re-use them: never move its
            # unfinished recording aside.
            lock = (
                contextlib.nullcontext()
                if self.report_only
                else claimed(data_dir.parent / RECORDING_LOCK, True)
            )
            with lock:
                if not self.record_here(task, data_dir):
                    return None
        self.recordings[task] = self.demos_recording(task, data_dir)
        return data_dir

    def record_here(self, task: str, data_dir: Path) -> bool:
        """Record ``task``'s demos into this run's ``data_dir`` unless they are there; False when
        pfm-record failed or, with ``report_only``, they are not there."""
        if data_dir.exists() and not recording_finished(data_dir) and not self.report_only:
            move_aside(data_dir)
        if not recording_finished(data_dir):
            doing = "not recorded (--report-only): " if self.report_only else "recording "
            step(
                f"{task}: {doing}{self.settings['num_episodes']} expert demos "
                f"(+ the {self.settings['image_camera']} image)"
            )
        else:
            step(f"{task}: re-using the demos at {data_dir}")
        if not self.report_only:  # which writes nothing but the report
            data_dir.parent.mkdir(parents=True, exist_ok=True)
        log = data_dir.parent / "record.log"
        made = self.cli(
            record_command(self.settings, task, data_dir),
            log,
            record_progress,
            lambda: recording_finished(data_dir),
        )
        if made is None:
            return False
        seconds, command, commit = made
        if not self.report_only:
            self.results["demos"][task] = {"command": command, "seconds": seconds, "commit": commit}
            self.touched_demos.add(task)
        return True

    def demos_recording(self, task: str, data_dir: Path) -> dict:
        """How the demos' clouds were made: every evaluation of ``task`` makes its clouds alike.

        Demos re-used with ``--resume`` may come from older code whose defaults (table
        clearance, camera size, ...) differ from this code's: they are evaluated as recorded,
        and the difference is reported.
        """
        from lerobot_pointflowmatch.data.recording_settings import RECORDING_FILE, read_recording_settings

        budget = budget_recording(self.settings, task)
        record = read_recording_settings(data_dir)
        if record is None:  # recorded before pfm-record wrote the file
            step(f"    {data_dir} has no {RECORDING_FILE}: evaluating as this code's pfm-record records")
            return budget
        recorded = record["env"]
        flat_budget, flat_recorded = _flat(budget), _flat(recorded)
        differ = sorted(
            k for k in set(flat_budget) | set(flat_recorded) if flat_budget.get(k) != flat_recorded.get(k)
        )
        if differ:
            step(
                f"    NOTE: {task}'s demos were recorded with "
                + ", ".join(
                    f"{k}={flat_recorded.get(k)!r} (this code: {flat_budget.get(k)!r})" for k in differ
                )
                + "; evaluating with the clouds they were recorded with"
            )
        return recorded

    def run_method(self, task: str, method: Method, seed: int) -> None:
        """Train and evaluate ``method`` (or roll it out) on ``task`` with training seed ``seed``,
        re-using what the record or the run directory holds."""
        where = f"{task} / {method.name} / seed {seed}"
        if self.recorded(task, method, seed):
            step(f"{where}: every result recorded ({results_file.RESULTS_FILE}); re-used")
            return
        sub_lock = self.run_dir / task / method.name / f"seed{seed}" / RUNNING_LOCK
        with contextlib.nullcontext(True) if self.report_only else claimed(sub_lock) as mine:
            if mine:
                self.run_sub_run(task, method, seed, where)
            else:  # its entry untouched here: this process's saves leave the other's results be
                step(f"{where}: another pfm-benchmark process is running it now; skipped here")

    def run_sub_run(self, task: str, method: Method, seed: int, where: str) -> None:
        data_dir = self.demos(task)
        if data_dir is None:
            if self.report_only and not self.trainings_elsewhere:  # the demos are listed once
                self.missing.append(where)
            return
        settings = self.settings
        sub = self.run_dir / task / method.name / f"seed{seed}"
        if not self.report_only:
            sub.mkdir(parents=True, exist_ok=True)
        entry = self.entry(task, method, seed)
        if method.rollout:
            self.run_rollout(task, method, seed, data_dir, sub, entry)
            return
        trained = self.trainings_dir / task / method.name / f"seed{seed}"
        train_dir = trained / "train"
        checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
        steps = settings["steps"]
        elsewhere = self.trainings_elsewhere  # --trainings-from: never train or move anything there
        command = train_command(settings, method, task, seed, data_dir, train_dir)
        log = trained / "train.log"
        stopped_at = trained_step(train_dir)
        finished = trained_to(train_dir, steps)
        # A training of this very command stopped half-way continues from its last checkpoint.
        resumable = not finished and stopped_at is not None and previous_command(log) == shown(command)
        if not finished and not self.report_only and not elsewhere:
            if entry:
                # Results of a checkpoint that is gone or cut short: the new training's stand
                # alone; these are kept.
                old = {"task": task, "method": method.name, "seed": str(seed), "entry": dict(entry)}
                if stopped_at is not None:
                    old["why"] = f"they came from a training stopped at step {stopped_at} of {steps}"
                self.results.setdefault("replaced", []).append(old)
                entry.clear()
                self.save()  # now: a run stopped during the new training must not replace them again
                step(f"{where}: the results of a checkpoint gone or cut short are kept under 'replaced'")
            if not resumable:
                set_aside_earlier_training(trained)
        if finished:
            doing = "re-using the checkpoint"
        elif elsewhere:
            self.missing.append(str(train_dir))
            step(f"{where}: not trained in --trainings-from {self.trainings_dir}; skipped")
            return
        elif self.report_only:
            doing = "not trained (--report-only)"
        elif resumable:
            doing = f"resuming the training stopped at step {stopped_at}"
            command, log = self.prepare_resume(trained, train_dir, stopped_at, data_dir)
        else:
            doing = "training"
        step(f"{where}: {doing} ({settings['steps']} steps, batch {settings['batch_size']}; log {log})")
        recording = self.recordings[task]
        made = self.cli(command, log, train_progress, lambda: trained_to(train_dir, steps))
        if made is None:
            return
        resumes = training_resumes(trained)
        if resumes:  # the whole training's: its first command, its attempts' commits and seconds
            made = resumed_training(trained, resumes)
            entry["train_resumed_at"] = [r["from_step"] for r in resumes]
        entry["train_seconds"], entry["train_command"], entry["train_commit"] = made
        if software := noted_beside(log, "software"):  # the attempt that finished it
            entry["train_software"] = software
        if not finished:  # trained here, now (else cli returned None): never a re-used training's
            keep = {*periodic_steps(settings, method), steps}
            for path in prune_checkpoints(train_dir, keep):
                step(f"    removed {path} (saved only to resume the training)")
        for k in [None] + (settings["ks"] if method.k_sweep else []):
            result = self.evaluate(where, sub, method, recording, checkpoint, k)
            if result is None:
                continue
            if k is None:
                entry["main"] = result
            else:
                entry.setdefault("k", {})[str(k)] = result
            self.save()
        # DP3's statistic: the checkpoints kept along the training, each on its own few episodes.
        for at in periodic_steps(settings, method):
            saved = train_dir / "checkpoints" / f"{at:06d}" / "pretrained_model"
            result = self.evaluate(
                where, sub, method, recording, saved, None, name=f"periodic_{at:06d}",
                episodes=settings["periodic_episodes"],
            )  # fmt: skip
            if result is not None:
                entry.setdefault("periodic", {})[str(at)] = result
                self.save()

    def prepare_resume(
        self, trained: Path, train_dir: Path, stopped_at: int, data_dir: Path
    ) -> tuple[list[str], Path]:
        """Note the stopped attempt in ``trained``'s :data:`RESUMES_FILE` (its step, seconds and
        this code's commit); the resume command and its log."""
        resumes = training_resumes(trained)
        attempt_log = resume_log(trained, resumes[-1]["from_step"]) if resumes else trained / "train.log"
        started = attempt_log.with_name(f"{attempt_log.stem}.command.txt").stat().st_mtime
        saved = last_step_file(train_dir).stat().st_mtime
        # The stopped attempt's time up to its last checkpoint (0: it saved none of its own).
        resumes.append(
            {
                "from_step": stopped_at,
                "seconds_before": max(0.0, saved - started),
                "commit": code_commit() or "unknown",
            }
        )
        (trained / RESUMES_FILE).write_text(json.dumps(resumes, indent=1) + "\n")
        return resume_command(train_dir, data_dir), resume_log(trained, stopped_at)

    def evaluate(
        self,
        where: str,
        sub: Path,
        method: Method,
        recording: dict,
        checkpoint: Path,
        k: int | None,
        name: str | None = None,
        episodes: int | None = None,
    ) -> dict | None:
        """lerobot-eval of ``checkpoint`` at ``k`` (None: its own) into ``sub / name``, re-used when
        done; with the budget's episodes the policy call is timed too. None: not run or failed."""
        settings = self.settings
        name = name or ("eval" if k is None else f"eval_k{k}")
        eval_dir = sub / name
        info_path = eval_dir / "eval_info.json"
        if eval_dir.exists() and not info_path.exists() and not self.report_only:
            move_aside(eval_dir)
        label = ("default k" if k is None else f"k = {k}") + (
            f", {name}" if name.startswith("periodic") else ""
        )
        if info_path.exists():
            doing = "re-using"
        else:
            doing = "not evaluated (--report-only)" if self.report_only else "evaluating"
        n_episodes = episodes or settings["eval_episodes"]
        step(f"{where}: {doing} ({label}, {n_episodes} episodes; log {sub / (name + '.log')})")
        videos = PERIODIC_EVAL_VIDEOS if name.startswith("periodic") else LEROBOT_EVAL_VIDEOS
        command = eval_command(settings, method, recording, checkpoint, eval_dir, k, episodes, videos)
        made = self.cli(command, sub / f"{name}.log", eval_progress, info_path.exists)
        if made is None:
            return None
        if not self.report_only:
            remove_black_videos(eval_dir, rendered_episodes(settings, episodes, videos))
        seconds, shown_command, _ = made
        overall = json.loads(info_path.read_text())["overall"]
        result = {
            "success": overall["pc_success"],
            "n_episodes": overall["n_episodes"],
            "avg_sum_reward": overall.get("avg_sum_reward"),
            "eval_seconds": seconds,
            "command": shown_command,
        }
        if software := noted_beside(sub / f"{name}.log", "software"):
            result["software"] = software
        if episodes is None:
            latency_path = eval_dir / LATENCY_FILE
            if not latency_path.exists():
                latency = measure_latency(
                    checkpoint, settings, recording, method.images, k, settings["latency_repeats"]
                )
                latency_path.write_text(json.dumps(latency, indent=1))
            result |= json.loads(latency_path.read_text())
        step(
            f"    {where} ({label}): success {result['success']:.0f}% of {result['n_episodes']}"
            + (f", {result['latency_ms']:.1f} ms per policy call" if "latency_ms" in result else "")
        )
        return result

    def run_rollout(
        self, task: str, method: Method, seed: int, data_dir: Path, sub: Path, entry: dict
    ) -> None:
        path = sub / f"{method.name}.json"
        where = f"{task} / {method.name} / seed {seed}"
        if not path.exists():
            if self.report_only:
                self.missing.append(str(path))
                return
            step(f"{where}: {self.settings['eval_episodes']} episodes, {method.label}")
            result = rollout_success(self.settings, self.recordings[task], data_dir, seed, method.rollout)
            result["software"] = software_versions()
            path.write_text(json.dumps(result, indent=1))
        entry["main"] = json.loads(path.read_text())
        step(f"    {where}: success {entry['main']['success']:.0f}% of {entry['main']['n_episodes']}")
        self.save()


def code_commit() -> str | None:
    """The package's git commit, ``+changes`` when its files differ from it; None outside git.

    Asked anew for every run, not cached: one benchmark process can outlive a commit.
    """
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=here, check=True
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            capture_output=True,
            text=True,
            cwd=here.parent,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+changes" if changed else "")


# What a run's numbers depend on besides the code: the simulators' physics and the learning stack.
SOFTWARE_PACKAGES = ("torch", "lerobot", "mujoco", "metaworld")


def software_versions() -> str:
    """This venv's versions of :data:`SOFTWARE_PACKAGES` (the CLIs run in it), e.g.
    ``"python 3.12.1, torch 2.14.1, lerobot 0.7.1, mujoco 4.2.0, metaworld 3.0.0"``; a package not
    installed is left out."""
    from importlib.metadata import PackageNotFoundError, version

    found = [f"python {platform.python_version()}"]
    for name in SOFTWARE_PACKAGES:
        try:
            found.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            pass
    return ", ".join(found)


def machine_info(device: str) -> dict:
    import lerobot
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "gpu": gpu,
        "device": device,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lerobot": getattr(lerobot, "__version__", "?"),
        "software": software_versions(),
        "platform": platform.platform(),
        "commit": code_commit(),
    }


# ----------------------------------------------------------------------------- main
def invocation(argv: list[str] | None) -> str:
    """The command that regenerates the report from scratch: this one without the flags that
    only say where an earlier run is or how to write its report."""
    args, shown_args = list(sys.argv[1:] if argv is None else argv), []
    while args:
        arg = args.pop(0)
        name = arg.split("=", 1)[0]
        if name in ("--resume", "--report-only"):
            continue
        if name in ("--output-dir", "--note", "--results-json"):
            if "=" not in arg and args:
                args.pop(0)
            continue
        shown_args.append(arg)
    return shlex.join(["pfm-benchmark", *shown_args])


def _flat(settings: dict) -> dict:
    """Env settings with the cloud's fields beside the others, as ``cloud.<field>``."""
    out = {k: v for k, v in settings.items() if k != "cloud"}
    return out | {f"cloud.{k}": v for k, v in settings.get("cloud", {}).items()}
