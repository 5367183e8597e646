"""A synthetic point-cloud reaching task that needs no simulator: the fast tests train on it
(``pfm-synthetic`` writes it as a LeRobotDataset).

Scene: a table top (z = 0) and a cube at a random position and yaw. The gripper starts
at the same pose in every episode, flies to a pre-grasp pose above the cube while
turning to the cube's yaw, descends and closes. The start state is identical across
episodes, so the only way to know where to go is to look at the point cloud.

The kinematics are ideal (the next state is the commanded action), which also gives a
closed-loop evaluation without a physics engine: :func:`evaluate_closed_loop`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_pointflowmatch.geometry.layout import EE_NAMES

TASK = "reach the cube and close the gripper above it"
FPS = 10


@dataclass(frozen=True)
class ReachTask:
    """Parameters of the synthetic task (metres, radians, frames)."""

    episode_length: int = 24
    approach_frames: int = 14
    cube_size: float = 0.06
    x_range: tuple[float, float] = (0.35, 0.65)
    y_range: tuple[float, float] = (-0.2, 0.2)
    yaw_range: tuple[float, float] = (-np.pi / 4, np.pi / 4)
    start_xyz: tuple[float, float, float] = (0.5, 0.0, 0.4)
    pregrasp_height: float = 0.12
    grasp_height: float = 0.05
    table_half_extent: float = 0.35
    cube_point_share: float = 0.5


def topdown_rot6d(yaw: np.ndarray) -> np.ndarray:
    """rot6d of a gripper pointing down (z axis to -z) turned by ``yaw`` about world z.

    Args:
        yaw: (...,) radians.
    Returns:
        (..., 6).
    """
    c, s = np.cos(yaw), np.sin(yaw)
    # R = Rz(yaw) @ Rx(pi): columns x = (c, s, 0), y = (s, -c, 0).
    zeros = np.zeros_like(c)
    return np.stack([c, s, zeros, s, -c, zeros], axis=-1)


def sample_scene(rng: np.random.Generator, task: ReachTask = ReachTask()) -> tuple[np.ndarray, float]:
    """Cube centre (3,) and yaw."""
    xy = np.array([rng.uniform(*task.x_range), rng.uniform(*task.y_range)])
    return np.array([*xy, task.cube_size / 2]), float(rng.uniform(*task.yaw_range))


def sample_cloud(
    rng: np.random.Generator,
    cube_centre: np.ndarray,
    cube_yaw: float,
    n_points: int,
    task: ReachTask = ReachTask(),
) -> np.ndarray:
    """Points on the table top and on the cube's five visible faces.

    Returns:
        (n_points, 3) float32.
    """
    n_cube = int(round(n_points * task.cube_point_share))
    n_table = n_points - n_cube
    half = task.cube_size / 2
    table = np.column_stack(
        [
            rng.uniform(-task.table_half_extent, task.table_half_extent, n_table) + 0.5,
            rng.uniform(-task.table_half_extent, task.table_half_extent, n_table),
            np.zeros(n_table),
        ]
    )
    # Faces: +z (top) and the four sides; pick one per point, then a uniform point on it.
    face = rng.integers(0, 5, n_cube)
    u, v = rng.uniform(-half, half, (2, n_cube))
    local = np.zeros((n_cube, 3))
    top = face == 0
    local[top] = np.column_stack([u[top], v[top], np.full(top.sum(), half)])
    for index, (axis, sign) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1)], start=1):
        on = face == index
        other = 1 - axis
        local[on, axis] = sign * half
        local[on, other] = u[on]
        local[on, 2] = v[on]
    c, s = np.cos(cube_yaw), np.sin(cube_yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    cube = local @ rot.T + cube_centre
    return np.concatenate([table, cube]).astype(np.float32)


def expert_states(cube_centre: np.ndarray, cube_yaw: float, task: ReachTask = ReachTask()) -> np.ndarray:
    """The expert's end-effector states for one episode.

    The cube is symmetric under 90-degree turns, so the expert uses the yaw in
    [-pi/4, pi/4] (the sampled one).

    Returns:
        (episode_length, 10) float32: xyz, rot6d, gripper open (1 open, 0 closed).
    """
    n = task.episode_length
    start = np.asarray(task.start_xyz)
    pregrasp = cube_centre + np.array([0.0, 0.0, task.pregrasp_height])
    grasp = cube_centre + np.array([0.0, 0.0, task.grasp_height])
    frames = np.arange(n)
    # Smooth (cosine) approach to the pre-grasp, then a linear descent.
    s_approach = 0.5 - 0.5 * np.cos(np.pi * np.clip(frames / task.approach_frames, 0.0, 1.0))
    descend_frames = max(n - 4 - task.approach_frames, 1)
    s_descend = np.clip((frames - task.approach_frames) / descend_frames, 0.0, 1.0)
    xyz = start + s_approach[:, None] * (pregrasp - start) + s_descend[:, None] * (grasp - pregrasp)
    rot6d = topdown_rot6d(s_approach * cube_yaw)
    gripper = (frames < n - 3).astype(np.float64)
    return np.concatenate([xyz, rot6d, gripper[:, None]], axis=1).astype(np.float32)


def synthetic_episode(seed: int, n_points: int, task: ReachTask = ReachTask()) -> dict[str, np.ndarray]:
    """One expert episode.

    Returns:
        ``observation.state`` (L, 10), ``observation.pointcloud`` (L, n_points, 3) and
        ``action`` (L, 10), where the action is the next state (the last one repeats).
    """
    rng = np.random.default_rng(seed)
    centre, yaw = sample_scene(rng, task)
    states = expert_states(centre, yaw, task)
    clouds = np.stack([sample_cloud(rng, centre, yaw, n_points, task) for _ in range(task.episode_length)])
    actions = np.concatenate([states[1:], states[-1:]])
    return {"observation.state": states, "observation.pointcloud": clouds, "action": actions}


def dataset_features(
    n_points: int,
    point_dim: int = 3,
    state_names: tuple[str, ...] = EE_NAMES,
    action_names: tuple[str, ...] = EE_NAMES,
) -> dict[str, dict]:
    """LeRobotDataset feature spec of the synthetic and simulator demos: the state and action
    named component by component (default the 10-D end effector; the names declare the
    action's layout to the policy), and an (n_points, point_dim) cloud (xyz, or xyz + rgb)."""
    channels = "xyz" if point_dim == 3 else "xyzrgb"
    return {
        "observation.state": {"dtype": "float32", "shape": (len(state_names),), "names": list(state_names)},
        "observation.pointcloud": {
            "dtype": "float32",
            "shape": (n_points, point_dim),
            "names": ["points", channels],
        },
        "action": {"dtype": "float32", "shape": (len(action_names),), "names": list(action_names)},
    }


def write_synthetic_dataset(
    root: str | Path,
    repo_id: str = "local/pfm_synthetic_reach",
    num_episodes: int = 20,
    n_points: int = 256,
    seed: int = 0,
    overwrite: bool = False,
):
    """Record ``num_episodes`` expert episodes (seeds ``seed`` .. ``seed + num_episodes - 1``)
    as a LeRobotDataset v3 at ``root``.

    Refuses to touch an existing ``root`` unless ``overwrite``.

    Returns:
        The finalized ``LeRobotDataset``.
    """
    import shutil

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if root.exists():
        if not overwrite:
            raise FileExistsError(f"{root} already exists; pass overwrite=True (--overwrite) to replace it.")
        shutil.rmtree(root)
    dataset = LeRobotDataset.create(
        repo_id=repo_id, fps=FPS, features=dataset_features(n_points), root=root, use_videos=False
    )
    for episode in range(num_episodes):
        data = synthetic_episode(seed + episode, n_points)
        for t in range(len(data["action"])):
            dataset.add_frame({key: value[t] for key, value in data.items()} | {"task": TASK})
        dataset.save_episode()
    dataset.finalize()
    return dataset


def success(final_state: np.ndarray, cube_centre: np.ndarray, cube_yaw: float, task: ReachTask = ReachTask()):
    """Whether an end state is a grasp: within 1.5 cm of the grasp point, yaw within 10 degrees
    (modulo the cube's 90-degree symmetry) and the gripper closed."""
    grasp = cube_centre + np.array([0.0, 0.0, task.grasp_height])
    position_ok = np.linalg.norm(final_state[:3] - grasp) < 0.015
    yaw = np.arctan2(final_state[4], final_state[3])
    yaw_error = (yaw - cube_yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4
    return bool(position_ok and abs(yaw_error) < np.deg2rad(10) and final_state[9] < 0.5)


def evaluate_closed_loop(
    policy, preprocessor, postprocessor, seeds, n_points: int, task: ReachTask = ReachTask()
):
    """Roll the policy out with ideal kinematics (the next state is the action) on new scenes.

    Returns:
        (success rate, list of per-episode successes).
    """
    import torch

    results = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        centre, yaw = sample_scene(rng, task)
        state = expert_states(centre, yaw, task)[0]
        policy.reset()
        for _ in range(task.episode_length - 1):
            obs = {
                "observation.state": torch.from_numpy(state),
                "observation.pointcloud": torch.from_numpy(sample_cloud(rng, centre, yaw, n_points, task)),
            }
            with torch.no_grad():
                action = postprocessor(policy.select_action(preprocessor(obs)))
            state = action[0].numpy().astype(np.float32)
        results.append(success(state, centre, yaw, task))
    return float(np.mean(results)), results
