"""The CLI commands of a sub-run, built from the settings: ``pfm-record`` of a task's demos,
``lerobot-train`` (and its resume), ``lerobot-eval``; and how a command is written down
(:func:`shown`: as a user types it, paths relative to the run directory)."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.cli import console_script
from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings, cloud_argv
from pfm_benchmark.budgets import Method
from pfm_benchmark.settings import Settings

# lerobot-eval writes videos of its first 10 episodes (fixed, on every supported line); the envs
# render no others (--env.video_episodes). A periodic evaluation, which only scores a checkpoint
# along the training, renders its first episode, or none where its episodes run in a batch.
LEROBOT_EVAL_VIDEOS = 10
PERIODIC_EVAL_VIDEOS = 1
# The checkpoints a training without periodic evaluations saves to resume from.
RESUME_CHECKPOINTS = 10
# LeRobot's diffusion as every supported line trains it the same way: a ResNet-18 from random
# weights (0.6+ default to ImageNet weights, a download) with group norm (0.6+ default to batch norm).
IMAGE_BASELINE_FLAGS = ("--policy.pretrained_backbone_weights=null", "--policy.use_group_norm=true")


def budget_cloud(settings: Settings) -> CloudSettings:
    """How the budget's demos make their clouds (its points and cameras; the rest the suite's
    defaults)."""
    cameras = {"cameras": tuple(settings.cameras)} if settings.cameras else {}
    return settings.suite_object.cloud_type(num_points=settings.points, **cameras)


def record_command(settings: Settings, task: str, data_dir: Path) -> list[str]:
    size = str(settings.image_size)
    return [
        console_script("pfm-record"),
        "--suite", settings.suite,
        "--task", task,
        "--num-episodes", str(settings.num_episodes),
        "--root", str(data_dir),
        "--repo-id", f"local/pfm_{task}",
        *cloud_argv(budget_cloud(settings)),
        "--images", settings.image_camera,
        "--image-size", size, size,
    ]  # fmt: skip


# Velocity and noise predictions need several integration steps (their k sweeps, docs/RESULTS*.md);
# the presets' k = 1 is for the clean chunk. Where a budget sets no k they keep this one, the k
# their earlier records were made at, so that their main evaluation means what it meant.
MULTI_STEP_K = 10


def multi_step_flags(settings: Settings, method: Method) -> tuple[str, ...]:
    """``--policy.num_inference_steps=10`` for a method predicting velocities or noise, unless the
    budget or the method sets k itself; nothing for the clean chunk."""
    if method.prediction in (None, "sample"):
        return ()
    flags = (*settings.pfm_flags, *settings.objective_flags.get(method.objective, ()), *method.policy_flags)
    if any(flag.startswith("--policy.num_inference_steps=") for flag in flags):
        return ()
    return (f"--policy.num_inference_steps={MULTI_STEP_K}",)


def train_command(
    settings: Settings, method: Method, task: str, seed: int, data_dir: Path, out: Path
) -> list[str]:
    steps = settings.steps
    # With periodic evaluations (DP3's statistic) a PointFlowMatch training keeps a checkpoint
    # every steps / periodic_evals steps; any other every steps / RESUME_CHECKPOINTS steps, so
    # that one stopped half-way resumes, and those are pruned once it finished.
    kept = settings.periodic_steps(method)
    save_freq = kept[0] if kept else max(1, steps // RESUME_CHECKPOINTS)
    if method.policy_type == "pointflowmatch":
        policy = [
            "--policy.type=pointflowmatch",
            f"--policy.objective.type={method.objective}",
            *settings.pfm_flags,
            *settings.objective_flags.get(method.objective, ()),
            *method.own_flags,
            *multi_step_flags(settings, method),
        ]
    else:
        policy = [f"--policy.type={method.policy_type}", *IMAGE_BASELINE_FLAGS, *settings.diffusion_flags]
    return [
        console_script("lerobot-train"),
        *policy,
        f"--dataset.repo_id=local/pfm_{task}",
        f"--dataset.root={data_dir}",
        f"--policy.device={settings.device}",
        "--policy.push_to_hub=false",
        f"--steps={steps}",
        f"--batch_size={settings.batch_size}",
        f"--save_freq={save_freq}",
        f"--log_freq={max(1, steps // 10)}",
        f"--num_workers={settings.num_workers}",
        f"--seed={seed}",
        *compat.train_cli_flags(),
        f"--output_dir={out}",
    ]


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


def budget_recording(settings: Settings, task: str) -> dict:
    """The env settings (``resolve_env_settings``) that pfm-record writes for the budget's demos."""
    from lerobot_pointflowmatch.data.recording_settings import resolve_env_settings

    size = settings.image_size
    env = {
        "cloud": budget_cloud(settings),
        "image_cameras": (settings.image_camera,),
        "image_size": (size, size),
    }
    return resolve_env_settings(task, env, settings.suite)


def evaluation_env(recording: dict, images: bool) -> dict:
    """The suite's ``make_env`` arguments rebuilding a recording's env (``images``: with its RGB
    images), its cloud where this LeRobot line's ``preprocess_observation`` passes it on."""
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in recording.items() if k != "suite"}
    kwargs["cloud_key"] = compat.ENV_CLOUD_KEY
    if not images:
        kwargs["image_cameras"] = ()
    return kwargs


def eval_command(
    settings: Settings,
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

    length = settings.episode_length
    return [
        console_script("lerobot-eval"),
        f"--policy.path={checkpoint}",
        f"--policy.device={settings.device}",
        *([f"--policy.num_inference_steps={k}"] if k is not None else []),
        *eval_env_flags(recording, images=method.images),
        *([f"--env.episode_length={length}"] if length else []),
        f"--eval.n_episodes={episodes or settings.eval_episodes}",
        f"--eval.batch_size={eval_batch(settings, episodes)}",
        "--eval.use_async_envs=false",
        f"--env.video_episodes={videos_per_env(settings, episodes, videos)}",
        f"--seed={settings.eval_seed}",
        f"--output_dir={out}",
    ]


def eval_batch(settings: Settings, episodes: int | None = None) -> int:
    """The envs lerobot-eval steps side by side: the budget's batch, never more than the episodes."""
    return min(settings.eval_batch_size, episodes or settings.eval_episodes)


def videos_per_env(settings: Settings, episodes: int | None, videos: int) -> int:
    """The episodes each env of a batch renders (``--env.video_episodes``) so that the first
    ``videos`` of lerobot-eval's are rendered, in whole batches."""
    return videos // eval_batch(settings, episodes)


def rendered_episodes(settings: Settings, episodes: int | None, videos: int) -> int:
    """How many of lerobot-eval's first episodes the envs render (:func:`eval_command`)."""
    return videos_per_env(settings, episodes, videos) * eval_batch(settings, episodes)


# ----------------------------------------------------------------------------- writing commands down
def shown(command: list[str], run_dir: Path | None = None) -> str:
    """The command as a user types it: console scripts by name, and, given the run directory,
    every path in it relative to that directory (:func:`relative_paths`)."""
    text = shlex.join([Path(command[0]).name, *command[1:]])
    return relative_paths(text, run_dir) if run_dir is not None else text


def relative_paths(text: str, run_dir: Path, command: bool = True) -> str:
    """``text`` (a shell command, or with ``command`` False a sentence of words) with every path in
    it relative to ``run_dir``: an absolute path, or one that starts with ``run_dir`` as given (a
    relative run directory, relative to the working directory). A path outside ``run_dir`` gets
    ``..`` (e.g. ``--trainings-from``'s); the rest of ``text`` is kept as it is."""
    base = os.path.abspath(run_dir)
    given = str(run_dir).rstrip("/") + "/"

    def relative(value: str) -> str:
        if os.path.isabs(value):
            return os.path.relpath(value, base)
        if value.startswith(given):
            return os.path.relpath(os.path.abspath(value), base)
        return value

    def token(word: str) -> str:
        if word.startswith("--") and "=" in word:
            name, value = word.split("=", 1)
            return f"{name}={relative(value)}"
        return relative(word)

    if not command:
        return " ".join(token(word) for word in text.split(" "))
    return shlex.join(token(word) for word in shlex.split(text))
