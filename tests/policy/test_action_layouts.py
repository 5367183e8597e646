"""Declared action layouts, end to end through the CLIs a user runs.

Each case writes its own small LeRobotDataset (nothing is downloaded), trains it with the real
``lerobot-train --policy.type=pointflowmatch`` for a few steps, reloads the checkpoint the way a
deployment does (``PointFlowMatchPolicy.from_pretrained`` + LeRobot's ``make_pre_post_processors``)
and acts on raw frames as a robot hands them over: unbatched float64 numpy, state (S,) and
cloud (N, 3). The policies are far too small and short-trained to succeed at anything; the
tests check what the layout promises whatever the network outputs: the action's shape, that
it is finite, that every rot6d block is a rotation, that every gripper block stays within the
demos' range, and that the layout the run resolved is the one saved in ``config.json``.

Robots covered: an SO-101 in joint space (no declaration: every dimension Euclidean), a
Meta-World-style delta-xyz + gripper arm (declared with ``--policy.action_layout``), a
bimanual end-effector rig (declared through the action names, under ``cfm`` and ``cfm_so3``)
and our own recorder's 10-D end effector; plus the error a layout of the wrong width gives.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_helpers import run_cli

import lerobot_pointflowmatch  # noqa: F401  (registers the policy type for loading below)
from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.cli import console_script
from lerobot_pointflowmatch.geometry.layout import GRIPPER, ROT6D, ActionLayout

pytestmark = pytest.mark.slow

N_POINTS = 64
FPS = 10
FRAMES = 16  # per episode
EPISODES = 3
STEPS = 10
ACT_FRAMES = 10  # frames acted on after reloading: two inferences with n_action_steps = 8
TASK = "move to the object"
# Single-threaded torch in the CLIs: the runs are tiny and the CI machine's cores are shared.
CLI_ENV = {"OMP_NUM_THREADS": "1"}

JOINT_NAMES = [
    "shoulder_pan.pos",
    "shoulder_lift.pos",
    "elbow_flex.pos",
    "wrist_flex.pos",
    "wrist_roll.pos",
    "gripper.pos",
]
METAWORLD_STATE_NAMES = ["hand_x", "hand_y", "hand_z", "gripper_distance", "obj_x", "obj_y", "obj_z"]
METAWORLD_ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
ARM_NAMES = ["x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32", "gripper_open"]
BIMANUAL_NAMES = [f"{arm}_{name}" for arm in ("left", "right") for name in ARM_NAMES]
BIMANUAL_SPEC = (
    "left_xyz:3, left_rot6d:rot6d, left_gripper:gripper, "
    "right_xyz:3, right_rot6d:rot6d, right_gripper:gripper"
)


# --------------------------------------------------------------------------- demo data
def smooth_ramp(frames: int) -> np.ndarray:
    """(frames,) from 0 to 1, cosine eased."""
    return 0.5 - 0.5 * np.cos(np.pi * np.linspace(0.0, 1.0, frames))


def scene_cloud(rng: np.random.Generator, *targets: np.ndarray) -> np.ndarray:
    """(N_POINTS, 3): half on a table top (z = 0), the other half on 6 cm blobs around the
    ``targets``, so every episode's cloud shows where its demo goes."""
    n_table = N_POINTS // 2
    table = np.column_stack(
        [rng.uniform(-0.4, 0.4, n_table), rng.uniform(-0.4, 0.4, n_table), np.zeros(n_table)]
    )
    sizes = np.diff(np.linspace(n_table, N_POINTS, len(targets) + 1).round().astype(int))
    blobs = [t + rng.uniform(-0.03, 0.03, (size, 3)) for t, size in zip(targets, sizes, strict=True)]
    return np.concatenate([table, *blobs])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) a uniformly random rotation matrix (from a unit quaternion)."""
    w, x, y, z = (q := rng.normal(size=4)) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot6d_of(matrices: np.ndarray) -> np.ndarray:
    """(..., 6) the first two columns of (..., 3, 3) matrices, first column first: the order
    of the names r11 r21 r31 r12 r22 r32."""
    return np.concatenate([matrices[..., :, 0], matrices[..., :, 1]], axis=-1)


def next_as_action(states: np.ndarray) -> np.ndarray:
    """The action of each frame is the next state (the last one repeats)."""
    return np.concatenate([states[1:], states[-1:]])


def joint_episode(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """SO-101 joint positions (degrees, gripper 0..100) from a home pose to a random reach,
    the gripper closing at the end; the blob sits where the pan angle points."""
    low = np.array([-110.0, -100.0, -100.0, -95.0, -160.0])
    home = np.zeros(5)
    target = rng.uniform(low, -low)
    arm = home + smooth_ramp(FRAMES)[:, None] * (target - home)
    gripper = np.where(np.arange(FRAMES) < FRAMES - 4, 100.0, 0.0)
    states = np.column_stack([arm, gripper])
    pan = np.deg2rad(target[0])
    reach = 0.2 + 0.1 * (target[1] - low[1]) / (-2 * low[1])
    blob = np.array([reach * np.cos(pan), reach * np.sin(pan), 0.03])
    clouds = np.stack([scene_cloud(rng, blob) for _ in range(FRAMES)])
    return {"observation.state": states, "observation.pointcloud": clouds, "action": next_as_action(states)}


def metaworld_episode(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Meta-World style: a hand flies to an object by delta-xyz commands in [-1, 1] and closes
    its gripper (-1 open, +1 closed) when there; state is hand xyz, gripper opening, object xyz."""
    obj = np.array([rng.uniform(-0.2, 0.2), rng.uniform(0.5, 0.8), 0.02])
    hand = np.array([0.0, 0.6, 0.2])
    states, actions = [], []
    for t in range(FRAMES):
        delta = np.clip((obj - hand) / 0.05, -1.0, 1.0)
        close = 1.0 if t >= FRAMES - 4 else -1.0
        states.append([*hand, 1.0 - (close + 1) / 2, *obj])
        actions.append([*delta, close])
        hand = hand + 0.01 * delta
    clouds = np.stack([scene_cloud(rng, obj) for _ in range(FRAMES)])
    states, actions = np.array(states), np.array(actions)
    return {"observation.state": states, "observation.pointcloud": clouds, "action": actions}


def bimanual_episode(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Two end effectors (xyz, rot6d of a real rotation, gripper open 1..0), each from a start
    pose to a blob on its side, turning about its own z axis by an episode-dependent angle."""
    arms, targets = [], []
    s = smooth_ramp(FRAMES)
    for side in (1.0, -1.0):
        start = np.array([0.3, 0.25 * side, 0.3])
        target = np.array([rng.uniform(0.2, 0.5), side * rng.uniform(0.1, 0.3), 0.05])
        xyz = start + s[:, None] * (target - start)
        angle = rng.uniform(-np.pi / 2, np.pi / 2) * s
        c, n = np.cos(angle), np.sin(angle)
        turn = np.zeros((FRAMES, 3, 3))
        turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = c, -n, n, c, 1.0
        rotations = random_rotation(rng) @ turn
        gripper = np.where(np.arange(FRAMES) < FRAMES - 3, 1.0, 0.0)
        arms.append(np.column_stack([xyz, rot6d_of(rotations), gripper]))
        targets.append(target)
    states = np.concatenate(arms, axis=1)
    clouds = np.stack([scene_cloud(rng, *targets) for _ in range(FRAMES)])
    return {"observation.state": states, "observation.pointcloud": clouds, "action": next_as_action(states)}


def write_dataset(root: Path, state_names: list[str], action_names: list[str], make_episode, seed: int):
    """Write ``EPISODES`` episodes of ``make_episode(rng)`` as a LeRobotDataset v3 at ``root``
    (as ``lerobot_pointflowmatch.data.synthetic.write_synthetic_dataset`` does, on every line).

    Returns:
        The episodes, float32 as stored.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (len(state_names),), "names": list(state_names)},
        "observation.pointcloud": {"dtype": "float32", "shape": (N_POINTS, 3), "names": ["points", "xyz"]},
        "action": {"dtype": "float32", "shape": (len(action_names),), "names": list(action_names)},
    }
    dataset = LeRobotDataset.create(
        repo_id=f"local/{root.name}", fps=FPS, features=features, root=root, use_videos=False
    )
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(EPISODES):
        episode = {key: value.astype(np.float32) for key, value in make_episode(rng).items()}
        for t in range(FRAMES):
            dataset.add_frame({key: value[t] for key, value in episode.items()} | {"task": TASK})
        dataset.save_episode()
        episodes.append(episode)
    dataset.finalize()
    return episodes


def demo_range(episodes: list[dict[str, np.ndarray]], dim: int) -> tuple[float, float]:
    """(min, max) of action dimension ``dim`` over every demo frame."""
    values = np.concatenate([e["action"][:, dim] for e in episodes])
    return float(values.min()), float(values.max())


# --------------------------------------------------------------------------- train, reload, act
def train_args(root: Path, out: Path, *flags: str) -> list[str]:
    """lerobot-train's argv (after the script) for a tiny policy trained ``STEPS`` steps."""
    return [
        "--policy.type=pointflowmatch",
        f"--dataset.repo_id=local/{root.name}",
        f"--dataset.root={root}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.horizon=8",
        "--policy.down_dims=[32,64,128]",
        f"--steps={STEPS}",
        "--batch_size=4",
        f"--save_freq={STEPS}",
        f"--log_freq={STEPS}",
        "--num_workers=0",
        *compat.train_cli_flags(),
        f"--output_dir={out}",
        *flags,
    ]


def train(root: Path, out: Path, *flags: str) -> Path:
    """Train on the dataset at ``root``; the checkpoint's pretrained_model folder."""
    run_cli(["lerobot-train", *train_args(root, out, *flags)], cwd=out.parent, env=CLI_ENV)
    return out / "checkpoints" / f"{STEPS:06d}" / "pretrained_model"


def reload_and_act(model_dir: Path, episode: dict[str, np.ndarray]):
    """Reload the checkpoint as a deployment does and act on the episode's first frames, each
    handed over raw: unbatched float64 numpy.

    Returns:
        (policy, postprocessor, [action (1, A) per frame]).
    """
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import PointFlowMatchPolicy

    policy = PointFlowMatchPolicy.from_pretrained(model_dir).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model_dir))
    policy.reset()
    torch.manual_seed(0)
    actions = []
    for t in range(ACT_FRAMES):
        frame = {
            "observation.state": episode["observation.state"][t].astype(np.float64),
            "observation.pointcloud": episode["observation.pointcloud"][t].astype(np.float64),
        }
        with torch.no_grad():
            actions.append(post(policy.select_action(pre(frame))))
    return policy, post, actions


def assert_valid(action: torch.Tensor, layout: ActionLayout, grippers: list[tuple[float, float]]) -> None:
    """``action`` is (1, A), finite, each rot6d block two orthonormal 3-vectors and each gripper
    block within its (low, high)."""
    assert tuple(action.shape) == (1, layout.dim), f"action shape {tuple(action.shape)}"
    assert bool(torch.isfinite(action).all()), f"non-finite action {action}"
    a = action[0].double()
    for dims in layout.dims_of(ROT6D):
        first, second = a[dims][:3], a[dims][3:]
        torch.testing.assert_close(first.norm(), torch.tensor(1.0, dtype=torch.float64), atol=1e-5, rtol=0)
        torch.testing.assert_close(second.norm(), torch.tensor(1.0, dtype=torch.float64), atol=1e-5, rtol=0)
        assert abs(float(first @ second)) < 1e-5, f"rot6d block {dims} not orthogonal: {a[dims]}"
    blocks = layout.of_kind(GRIPPER)
    assert len(blocks) == len(grippers)
    for block, (low, high) in zip(blocks, grippers, strict=True):
        value = float(a[block.start])
        assert low - 1e-6 <= value <= high + 1e-6, (
            f"{block.name} = {value} outside the demos' [{low}, {high}]"
        )


def check_checkpoint(
    model_dir: Path,
    episode: dict[str, np.ndarray],
    expected_layout: str,
    grippers: list[tuple[float, float]],
) -> None:
    """The saved config declares ``expected_layout``, and the reloaded policy's actions on raw
    frames, and the post-processor's output for wild network outputs, are valid for it."""
    saved = json.loads((model_dir / "config.json").read_text())
    assert saved["action_layout"] == expected_layout
    layout = ActionLayout.parse(expected_layout)
    policy, post, actions = reload_and_act(model_dir, episode)
    assert policy.config.action_layout == expected_layout
    for action in actions:
        assert_valid(action, layout, grippers)
    # The network's outputs above may happen to be valid already; normalized values far outside
    # [-1, 1] are not, and the reloaded post-processor must still make them so.
    wild = torch.randn(4, layout.dim, generator=torch.Generator().manual_seed(0)) * 5
    for action in post(wild).split(1):
        assert_valid(action, layout, grippers)


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def joint_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "so101_joints"
    return root, write_dataset(root, JOINT_NAMES, JOINT_NAMES, joint_episode, seed=0)


@pytest.fixture(scope="module")
def metaworld_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "metaworld_delta"
    episodes = write_dataset(root, METAWORLD_STATE_NAMES, METAWORLD_ACTION_NAMES, metaworld_episode, seed=1)
    return root, episodes


@pytest.fixture(scope="module")
def bimanual_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "bimanual_ee"
    return root, write_dataset(root, BIMANUAL_NAMES, BIMANUAL_NAMES, bimanual_episode, seed=2)


# --------------------------------------------------------------------------- tests
def test_joint_space_defaults_to_one_euclidean_block(joint_data, tmp_path):
    """SO-101 joint names declare no rotation and no gripper (``gripper.pos`` is a joint, not
    ``gripper_open``), and no flag is given: the layout is all-Euclidean, ``action:6``, and the
    actions pass through as 6 finite numbers."""
    root, episodes = joint_data
    model_dir = train(root, tmp_path / "run")
    check_checkpoint(model_dir, episodes[0], "action:6", grippers=[])
    assert not ActionLayout.parse("action:6").of_kind(ROT6D)


def test_metaworld_layout_from_the_cli_flag(metaworld_data, tmp_path):
    """A layout given on the command line (one argv element with a comma, a colon and a space,
    as a shell passes ``--policy.action_layout='delta_xyz:3, gripper'``) is taken as it is, and
    the gripper output stays within the demos' [-1, 1]."""
    root, episodes = metaworld_data
    assert demo_range(episodes, 3) == (-1.0, 1.0)
    model_dir = train(root, tmp_path / "run", "--policy.action_layout=delta_xyz:3, gripper")
    check_checkpoint(model_dir, episodes[0], "delta_xyz:3, gripper", grippers=[(-1.0, 1.0)])


@pytest.mark.parametrize("objective", ["cfm", "cfm_so3"])
def test_bimanual_layout_read_from_the_action_names(bimanual_data, tmp_path, objective):
    """Names ``left_x .. left_r11 .. left_gripper_open, right_x ..`` declare two (xyz, rot6d,
    gripper) arms without any flag; under both objectives (cfm regresses rot6d in Euclidean
    space, cfm_so3 flows both rotations on SO(3)) each arm's rotation comes out a rotation and
    each gripper within its demos' range."""
    root, episodes = bimanual_data
    for start in (3, 13):  # the demos hold real rotations
        columns = np.concatenate([e["action"][:, start : start + 6] for e in episodes]).reshape(-1, 2, 3)
        np.testing.assert_allclose(np.linalg.norm(columns, axis=-1), 1.0, atol=1e-5)
        np.testing.assert_allclose((columns[:, 0] * columns[:, 1]).sum(-1), 0.0, atol=1e-5)
    model_dir = train(root, tmp_path / "run", f"--policy.objective.type={objective}")
    assert json.loads((model_dir / "config.json").read_text())["objective"]["type"] == objective
    grippers = [demo_range(episodes, 9), demo_range(episodes, 19)]
    check_checkpoint(model_dir, episodes[0], BIMANUAL_SPEC, grippers)


def test_recorded_end_effector_dataset_declares_its_layout(tmp_path):
    """pfm-record's 10-D end-effector demos declare ``xyz:3, rot6d, gripper`` through their
    action names; lerobot-train picks it up with no flag and saves it with the policy."""
    import pyarrow.parquet as pq

    root = tmp_path / "recorded"
    run_cli(
        ["pfm-record", "--task", "close_door", "--num-episodes", "2", "--root", str(root),
         "--points", str(N_POINTS), "--cameras", "front", "--camera-size", "64", "64"],
        cwd=tmp_path,
        env=CLI_ENV,
    )  # fmt: skip
    table = pq.read_table(sorted((root / "data").rglob("*.parquet"))).to_pydict()
    actions = np.asarray(table["action"], dtype=np.float64)
    first = np.asarray(table["episode_index"]) == 0
    order = np.argsort(np.asarray(table["frame_index"])[first])
    episode = {
        key: np.asarray(table[key], dtype=np.float64)[first][order]
        for key in ("observation.state", "observation.pointcloud")
    }
    model_dir = train(root, tmp_path / "run")
    grippers = [(float(actions[:, 9].min()), float(actions[:, 9].max()))]
    check_checkpoint(model_dir, episode, "xyz:3, rot6d, gripper", grippers)


def test_layout_of_the_wrong_width_is_refused(joint_data, tmp_path):
    """``xyz:3, rot6d`` (9 dims) on a 6-D action: lerobot-train exits non-zero, and its error
    names the layout and both widths instead of failing on a tensor shape later."""
    root, _ = joint_data
    out = tmp_path / "run"
    result = subprocess.run(
        [console_script("lerobot-train"), *train_args(root, out, "--policy.action_layout=xyz:3, rot6d")],
        cwd=tmp_path,
        env=os.environ | {"HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"} | CLI_ENV,
        capture_output=True,
        text=True,
    )
    output = result.stdout + result.stderr
    assert result.returncode != 0, f"lerobot-train accepted a 9-D layout for a 6-D action:\n{output[-3000:]}"
    lines = [line for line in output.splitlines() if "Error" in line and "xyz:3, rot6d" in line]
    assert lines, f"no error naming the layout:\n{output[-3000:]}"
    assert any(re.search(r"\b9\b", line) and re.search(r"\b6\b", line) for line in lines), lines
    assert not (out / "checkpoints").exists()
