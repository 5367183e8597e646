"""Record scripted-expert demos of a simulated task (a Panda task or a Meta-World one) as a
LeRobotDataset v3.

The demos are rolled out in the same environment (same cameras, crop and sampling) the
policy is evaluated in, so the training clouds and the evaluation clouds come from one code
path. Each frame stores ``observation.state`` (the env's ``agent_pos``: the Panda's 10-D end
effector, Meta-World's 9-D DP3 state), ``observation.pointcloud`` (N, 3 or 6), ``action``
(the expert's action for that tick: a 10-D pose target, a 4-D Meta-World command) and, with
``image_cameras``, ``observation.images.<camera>`` RGB images, each named by the suite
(:mod:`~lerobot_pointflowmatch.envs.suites`). Only successful episodes are kept.
``meta/pfm_recording.json`` records the environment's settings (see
:mod:`~lerobot_pointflowmatch.data.recording_settings`).
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lerobot_pointflowmatch.data.recording_settings import resolve_env_settings, write_recording_settings
from lerobot_pointflowmatch.data.synthetic import dataset_features
from lerobot_pointflowmatch.envs.suites import get_suite


@dataclass
class RecordSummary:
    """What a recording produced."""

    root: Path
    task: str
    episodes_kept: int
    episodes_tried: int
    frames: int
    size_mb: float
    seconds: float

    def __str__(self) -> str:
        return (
            f"{self.task}: kept {self.episodes_kept}/{self.episodes_tried} successful episodes, "
            f"{self.frames} frames, {self.size_mb:.1f} MB at {self.root} ({self.seconds:.0f} s)"
        )


def folder_size_mb(path: Path) -> float:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file()) / 1e6


def record_dataset(
    root: str | Path,
    task: str,
    num_episodes: int,
    repo_id: str | None = None,
    seed: int = 0,
    env_kwargs: dict | None = None,
    max_attempts: int | None = None,
    overwrite: bool = False,
    progress: bool = True,
    suite: str = "panda",
) -> RecordSummary:
    """Roll the task's expert out and write the successful episodes.

    Episode attempt ``i`` resets the environment with seed ``seed + i``; failed attempts are
    dropped and the next seed is tried, up to ``max_attempts`` (default 2 * num_episodes).

    Args:
        root: the dataset folder; must not exist unless ``overwrite``.
        task: a task of ``suite`` (``open_drawer``, ``drawer-open``, ...).
        num_episodes: successful episodes to keep.
        repo_id: the dataset's id (default ``local/pfm_<task>``).
        env_kwargs: arguments of the suite's env (``cloud``, ``image_cameras``, ``image_size``, ...).
        suite: ``panda`` or ``metaworld`` (:data:`~lerobot_pointflowmatch.envs.suites.SUITES`).
    Returns:
        A :class:`RecordSummary`.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tqdm import tqdm

    root = Path(root)
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}.")
    if root.exists():
        if not overwrite:
            raise FileExistsError(f"{root} already exists; pass overwrite=True (--overwrite) to replace it.")
        shutil.rmtree(root)
    the_suite = get_suite(suite)
    settings = resolve_env_settings(task, env_kwargs, suite)  # also checks the task's name
    task = settings["task"]
    env = the_suite.env_class()(task, **(env_kwargs or {}))
    features = dataset_features(
        env.cloud.num_points,
        point_dim=6 if env.cloud.use_color else 3,
        state_names=the_suite.state_names,
        action_names=the_suite.action_names,
    )
    for camera in env.image_cameras:
        features[f"observation.images.{camera}"] = {
            "dtype": "image",
            "shape": env.observation_space["pixels"][camera].shape,
            "names": ["height", "width", "channels"],
        }
    start = time.perf_counter()
    dataset = LeRobotDataset.create(
        repo_id=repo_id or f"local/pfm_{task}",
        fps=int(round(env.metadata["render_fps"])),
        features=features,
        root=root,
        use_videos=False,
        image_writer_threads=4 if env.image_cameras else 0,
    )
    max_attempts = max_attempts or 2 * num_episodes
    kept = tried = 0
    # The per-frame tensors are small: extra torch threads only contend with the renderer's.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    bar = tqdm(total=num_episodes, desc=f"recording {task}", unit="episode", disable=not progress)
    try:
        while kept < num_episodes and tried < max_attempts:
            frames, success = rollout_expert(env, seed + tried)
            tried += 1
            bar.set_postfix(tried=tried, refresh=False)
            if not success:
                continue
            for frame in frames:
                dataset.add_frame(frame | {"task": env.task_description})
            dataset.save_episode()
            kept += 1
            bar.update(1)
    finally:
        torch.set_num_threads(threads)
        bar.close()
        dataset.finalize()
        env.close()
        # Beside the data (also when stopped early), so evaluation can rebuild the same clouds.
        write_recording_settings(root, settings, seed=seed, episodes=kept, attempts=tried)
    if kept < num_episodes:
        raise RuntimeError(
            f"only {kept} of {tried} expert episodes of {task} succeeded (wanted {num_episodes}); the "
            f"{kept} kept are saved at {root}."
        )
    return RecordSummary(
        root, task, kept, tried, dataset.meta.total_frames, folder_size_mb(root), time.perf_counter() - start
    )


def rollout_expert(env, seed: int) -> tuple[list[dict[str, np.ndarray]], bool]:
    """One expert episode in ``env`` (a suite's env) from ``reset(seed=seed)``, at most its
    ``episode_steps`` ticks, ended by its first success.

    Returns:
        The frames (state, cloud, action and images of every tick) and whether it succeeded.
    """
    obs, _ = env.reset(seed=seed)
    frames = []
    for _ in range(env.episode_steps):
        action = env.expert_action()  # stepped as it is: the float32 copy is only what is stored
        frame = {
            "observation.state": obs["agent_pos"],
            "observation.pointcloud": obs[env.cloud_key],
            "action": action.astype(np.float32),
        }
        for camera in env.image_cameras:  # not the video camera's frames, if any
            frame[f"observation.images.{camera}"] = obs["pixels"][camera]
        frames.append(frame)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            return frames, bool(info["is_success"])
    return frames, False
