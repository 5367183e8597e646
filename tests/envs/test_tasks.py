"""What every task must satisfy, checked over all registered tasks.

Each task is one articulated object (a root body fixed to the world, one moving part on a
single limited joint) with a success rule on that joint and a scripted expert. The joint,
its travel, its reset range and the success threshold are read from the task's
declarations (:class:`~lerobot_pointflowmatch.envs.panda.tasks.articulated.Articulation`); the
checks here test that the built model and the episodes agree with them. The per-task
modules (``test_task_<name>.py``) check only what is particular to one task; they reuse
:func:`robot_contacts`, :func:`expert_rollout` and :func:`expert_contacts` from here.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from lerobot_pointflowmatch.envs.panda.scene import ROBOT_CONTYPE, SceneConfig
from lerobot_pointflowmatch.envs.panda.sim import TaskSim
from lerobot_pointflowmatch.envs.panda.tasks import TASKS, make_task
from lerobot_pointflowmatch.envs.panda.tasks import articulated as declare
from lerobot_pointflowmatch.envs.panda.tasks.base import WaypointExpert
from lerobot_pointflowmatch.envs.rendering import camera_extrinsics, camera_intrinsics
from lerobot_pointflowmatch.envs.rollouts import count_successes
from lerobot_pointflowmatch.envs.suites import get_suite
from lerobot_pointflowmatch.geometry.rotations import matrix_to_rot6d_np, random_rotation_np

CAMERAS = ("left_shoulder", "right_shoulder", "overhead")


@dataclass(frozen=True)
class Case:
    """What the generic checks need to know about one task beyond its declarations.

    Joint quantities are in the joint's units: m for a slide, rad for a hinge.
    """

    name: str
    instruction: str
    still: float  # how far the joint may move while the robot holds still for 4 s
    point: Callable[[TaskSim], np.ndarray]  # (3,) world point the expert works at
    reach: tuple[float, float, float]  # x low, x high, |y| high of that point (m, world)


def _site(name: str) -> Callable[[TaskSim], np.ndarray]:
    return lambda sim: sim.data.site_xpos[sim.model.site(name).id].copy()


def _root(sim: TaskSim) -> np.ndarray:
    return sim.data.xpos[sim.task.root_id].copy()


# One row per task, fields in the order of :class:`Case`.
CASES = (
    Case("open_drawer", "open the drawer", 1e-3, _site("drawer_handle"), (0.45, 0.65, 0.15)),
    Case(
        "unplug_charger", "unplug the charger from the wall", 1e-3, _site("charger_grasp"), (0.5, 0.65, 0.1)
    ),
    Case("close_door", "close the door", math.radians(0.5), _root, (0.4, 0.7, 0.2)),
    Case("open_box", "open the box", math.radians(0.5), _root, (0.4, 0.7, 0.2)),
)


def test_every_registered_task_is_covered():
    assert sorted(TASKS) == sorted(case.name for case in CASES)


@pytest.fixture(scope="module", params=CASES, ids=lambda case: case.name)
def case_sim(request: pytest.FixtureRequest) -> tuple[Case, TaskSim]:
    """One simulator per task, shared by the module's tests (building one takes ~0.1 s)."""
    return request.param, TaskSim(request.param.name)


# ---------------------------------------------------------------------- helpers


def robot_contacts(sim: TaskSim) -> set[tuple[str, str]]:
    """(robot geom, other geom) names of the contacts between the robot and anything else."""
    model, data = sim.model, sim.data
    pairs = set()
    for c in data.contact[: data.ncon]:
        robot1, robot2 = (model.geom_contype[g] == ROBOT_CONTYPE for g in (c.geom1, c.geom2))
        if robot1 != robot2:
            robot, other = (c.geom1, c.geom2) if robot1 else (c.geom2, c.geom1)
            pairs.add((model.geom(robot).name, model.geom(other).name))
    return pairs


def expert_rollout(sim: TaskSim, seed: int) -> tuple[WaypointExpert, Iterator[np.ndarray]]:
    """Reset to ``seed`` and make the expert; the iterator then runs it until its script
    ends (or the episode limit), yielding each (10,) action after the simulator stepped."""
    sim.reset(seed)
    expert = sim.task.make_expert(sim.model, sim.data, sim.handles)

    def run() -> Iterator[np.ndarray]:
        for _ in range(sim.task.info.max_episode_steps):
            action = expert.act(sim.handles.tcp_pose(sim.data)[0])
            sim.step(action)
            yield action
            if expert.done:
                return

    return expert, run()


def expert_contacts(sim: TaskSim, seed: int) -> set[tuple[str, str]]:
    """Every (robot geom, other geom) contact seen at the control ticks of an expert rollout."""
    _, actions = expert_rollout(sim, seed)
    touched = set()
    for _ in actions:
        touched |= robot_contacts(sim)
    return touched


def _object_corners(sim: TaskSim) -> np.ndarray:
    """(n, 3) world corners of the bounding boxes of every geom of the task's object."""
    model, data = sim.model, sim.data
    signs = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=float)
    corners = []
    for g in range(model.ngeom):
        if model.body_rootid[model.geom_bodyid[g]] != sim.task.root_id:
            continue
        center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        corners.append(data.geom_xpos[g] + (center + signs * half) @ data.geom_xmat[g].reshape(3, 3).T)
    return np.concatenate(corners)


def _joint(sim: TaskSim) -> float:
    return sim.task.joint.value(sim.data)


def _declared(sim: TaskSim) -> declare.Articulation:
    return sim.task.articulation


# ---------------------------------------------------------------------- model


def test_registered_and_described(case_sim: tuple[Case, TaskSim]):
    case, _ = case_sim
    task = make_task(case.name)
    assert isinstance(task, declare.ArticulatedTask)
    assert f"{type(task).__module__}:{type(task).__name__}" == TASKS[case.name]
    assert task.info.name == case.name
    assert task.info.instruction == case.instruction
    assert (np.array(task.info.workspace.low) < np.array(task.info.workspace.high)).all()
    art = task.articulation  # the threshold is published to the env under a name with its unit
    assert task.info.extra == {f"success_{art.joint.quantity}_{art.joint.unit}": art.success.value}


def test_object_is_fixed_and_its_part_on_a_damped_limited_joint(case_sim: tuple[Case, TaskSim]):
    _, sim = case_sim
    m, task, art = sim.model, sim.task, _declared(sim)
    root, joint = task.root_id, task.joint
    assert m.body(art.root).id == root and m.joint(art.joint.name).id == joint.id
    assert m.body_parentid[root] == 0 and m.body_jntnum[root] == 0  # fixed to the world
    assert m.body_parentid[m.jnt_bodyid[joint.id]] == root  # the moving part hangs off the root
    assert m.jnt_bodyid[joint.id] == task.part_id and m.body_jntnum[task.part_id] == 1
    assert m.jnt_type[joint.id] == art.joint.kind and m.jnt_limited[joint.id]
    np.testing.assert_array_equal(m.jnt_range[joint.id], [0.0, art.joint.travel])
    assert 0.0 <= art.start[0] <= art.start[1] <= art.joint.travel
    assert 0.0 < art.success.value < art.joint.travel
    dynamics = art.joint.dynamics  # the declared dynamics are the model's
    assert m.dof_damping[joint.dof_adr] == dynamics.damping > 0
    assert m.dof_frictionloss[joint.dof_adr] == dynamics.frictionloss > 0
    assert m.dof_armature[joint.dof_adr] == dynamics.armature
    for g in range(m.ngeom):  # primitives the cameras see (depth clouds need group 0 geoms)
        if m.body_rootid[m.geom_bodyid[g]] == root:
            assert m.geom_group[g] == 0 and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH


def test_joint_holds_below_its_friction_and_yields_above(case_sim: tuple[Case, TaskSim]):
    _, sim = case_sim
    m, d, joint = sim.model, sim.data, sim.task.joint
    toward_success = 1.0 if _declared(sim).success.above else -1.0
    moved = []
    for factor in (0.5, 2.0):  # a generalized force below / above the joint's dry friction
        sim.reset(0)
        start = _joint(sim)
        d.qfrc_applied[joint.dof_adr] = toward_success * factor * m.dof_frictionloss[joint.dof_adr]
        mujoco.mj_step(m, d, 250)  # 0.5 s
        d.qfrc_applied[:] = 0.0
        moved.append(abs(_joint(sim) - start))
    assert moved[0] < 0.002 and moved[1] > 0.05


# ---------------------------------------------------------------------- reset and success


def test_not_successful_after_reset(case_sim: tuple[Case, TaskSim]):
    _, sim = case_sim
    start = _declared(sim).start
    for seed in (0, 1, 2, 5, 11):
        sim.reset(seed)
        assert start[0] <= _joint(sim) <= start[1]
        assert sim.task.initial_value == _joint(sim)
        assert not sim.is_success()
        assert not robot_contacts(sim), seed
        assert np.all(sim.data.qvel == 0.0)


def test_success_threshold_reads_the_joint(case_sim: tuple[Case, TaskSim]):
    _, sim = case_sim
    success = _declared(sim).success
    sim.reset(0)
    past = 1e-3 if success.above else -1e-3
    sim.data.qpos[sim.task.joint.qpos_adr] = success.value - past
    assert not sim.is_success()
    sim.data.qpos[sim.task.joint.qpos_adr] = success.value
    assert not sim.is_success()  # strictly past the threshold
    sim.data.qpos[sim.task.joint.qpos_adr] = success.value + past
    assert sim.is_success()


def test_reset_is_seeded(case_sim: tuple[Case, TaskSim]):
    case, sim = case_sim
    root = sim.task.root_id

    def snapshot(seed: int) -> tuple[np.ndarray, ...]:
        sim.reset(seed)
        model, data = sim.model, sim.data
        return data.qpos.copy(), model.body_pos[root].copy(), model.body_quat[root].copy(), case.point(sim)

    a, b, other = snapshot(7), snapshot(7), snapshot(8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a[1:], other[1:], strict=True):  # position, orientation, the expert's point
        assert not np.allclose(x, y)


def test_placement_follows_the_robot_base(case_sim: tuple[Case, TaskSim]):
    """Every task places its object relative to ``scene.robot_base``: moving the robot moves
    the object by the same offset, same seed, same yaw and joint."""
    _, sim = case_sim
    offset = np.array([0.07, -0.05])
    moved = TaskSim(sim.task.info.name, SceneConfig(robot_base=tuple(offset)))
    root = sim.task.root_id
    for seed in (0, 3):
        sim.reset(seed)
        moved.reset(seed)
        pos, moved_pos = sim.model.body_pos[root], moved.model.body_pos[moved.task.root_id]
        np.testing.assert_allclose(moved_pos[:2] - offset, pos[:2], rtol=0, atol=1e-12)
        assert moved_pos[2] == pos[2] == sim.scene.table_top_z
        np.testing.assert_array_equal(moved.model.body_quat[moved.task.root_id], sim.model.body_quat[root])
        assert _joint(moved) == _joint(sim)


def test_object_in_workspace_on_the_table_and_in_reach(case_sim: tuple[Case, TaskSim]):
    case, sim = case_sim
    low, high = np.array(sim.task.info.workspace.low), np.array(sim.task.info.workspace.high)
    for seed in range(10):
        sim.reset(seed)
        x, y, _ = case.point(sim)
        assert case.reach[0] < x < case.reach[1] and abs(y) < case.reach[2], seed
        for q in (_joint(sim), 0.0, _declared(sim).joint.travel):  # as reset, and at both joint limits
            sim.data.qpos[sim.task.joint.qpos_adr] = q
            mujoco.mj_forward(sim.model, sim.data)
            corners = _object_corners(sim)
            assert (corners >= low - 1e-9).all() and (corners <= high + 1e-9).all(), (seed, q)
            assert corners[:, 2].min() >= sim.scene.table_top_z - 1e-6, (seed, q)  # stands on the table


def test_expert_point_seen_by_cameras(case_sim: tuple[Case, TaskSim]):
    case, sim = case_sim
    m, d = sim.model, sim.data
    height, width = 240, 320
    for seed in range(5):
        sim.reset(seed)
        point = case.point(sim)
        for name in CAMERAS:
            cam = m.camera(name).id
            K, T = camera_intrinsics(m, cam, height, width), camera_extrinsics(d, cam)
            p = T[:3, :3].T @ (point - T[:3, 3])  # camera frame
            assert p[2] > 0, name
            u, v = (K @ (p / p[2]))[:2]
            assert 0 <= u < width and 0 <= v < height, (name, u, v)


def test_holding_still_does_not_succeed(case_sim: tuple[Case, TaskSim]):
    case, sim = case_sim
    for seed in (0, 4):
        sim.reset(seed)
        start = _joint(sim)
        hold = sim.agent_pos()  # the robot's current pose and gripper state as the action
        for _ in range(40):
            sim.step(hold)
            assert not sim.is_success()
        assert abs(_joint(sim) - start) < case.still, seed


def test_flailing_the_wrist_does_not_succeed(case_sim: tuple[Case, TaskSim]):
    """A new uniformly random hand orientation every tick at the start position, for a whole
    episode: without the controller's joint speed limit the whipping hand knocked the door
    shut in most episodes. Chance must not solve a task."""
    _, sim = case_sim
    rng = np.random.default_rng(0)
    for seed in (0, 1, 2):
        sim.reset(seed)
        action = sim.agent_pos().astype(np.float64)
        for _ in range(sim.task.info.max_episode_steps):
            action[3:9] = matrix_to_rot6d_np(random_rotation_np(rng))
            action[9] = rng.uniform()
            sim.step(action)
            assert not sim.is_success(), seed


@pytest.mark.slow
def test_random_actions_rarely_succeed(case_sim: tuple[Case, TaskSim]):
    """The chance level, measured by the benchmark's own counter: a new random action every tick
    (xyz uniform in the box the expert's actions span, a uniformly random rotation and opening)
    solves at most 2 of 40 episodes (5 %). With only the joint speed limit and the earlier time
    limits it solved 20 to 70 % of them; the Cartesian speed limit, the heavier door hinge and
    drawer runners and limits of twice the expert's time brought it down."""
    case, _ = case_sim
    suite = get_suite("panda")
    env = suite.make_env(case.name)
    try:
        expert_actions: list = []
        count_successes(env, suite, "expert", 5, 0, None, None, taken=expert_actions)
        box = (np.min(expert_actions, axis=0), np.max(expert_actions, axis=0))
        rng = np.random.default_rng(0)
        successes = count_successes(env, suite, "random", 40, 20_000, None, rng, box)
    finally:
        env.close()
    assert successes <= 2, f"{case.name}: random actions solved {successes} of 40 episodes"


# ---------------------------------------------------------------------- expert


@pytest.mark.parametrize("seed", [0, 17, 42])
def test_expert_succeeds(case_sim: tuple[Case, TaskSim], seed: int):
    case, sim = case_sim
    success, ticks = sim.run_expert(seed)
    assert success, f"{case.name} seed {seed}: joint at {_joint(sim):.4f}"
    # The time limit leaves a policy twice the expert's time, and no more: a longer one only
    # gives chance (random actions) more tries.
    assert 2 * ticks <= sim.task.info.max_episode_steps, f"{case.name} seed {seed}: {ticks} ticks"
    success = _declared(sim).success
    assert (_joint(sim) > success.value) if success.above else (_joint(sim) < success.value)


def test_expert_actions_are_smooth_and_the_task_stays_solved(case_sim: tuple[Case, TaskSim]):
    _, sim = case_sim
    expert, actions = expert_rollout(sim, 3)
    previous = sim.agent_pos()[:3]
    for action in actions:
        assert np.linalg.norm(action[:3] - previous) <= 0.03 + 1e-6  # bounded speed per tick
        assert 0.0 <= action[9] <= 1.0
        previous = action[:3]
    assert expert.done  # the whole script, release and retreat included, fits the episode
    for _ in range(20):  # hold the final pose 2 s: friction keeps the part where it was left
        sim.step(action)
    assert sim.is_success()
    assert not robot_contacts(sim)  # the expert let go and backed off


# ---------------------------------------------------------------------- declarations


def test_threshold_sides():
    above, below = declare.Threshold(0.1, above=True), declare.Threshold(0.1, above=False)
    assert above.reached(0.11) and not above.reached(0.1) and not above.reached(0.09)
    assert below.reached(0.09) and not below.reached(0.1) and not below.reached(0.11)


def test_placement_is_relative_to_the_robot_base():
    assert declare.Placement((0.5, -0.1), 0.02, 0.1).nominal(np.array([0.25, 0.5, 0.75])) == (0.75, 0.4)


_DYNAMICS = declare.JointDynamics(damping=1.0, frictionloss=1.0, armature=0.01, stiff_friction=True)


@pytest.mark.parametrize(
    "change, error",
    [
        (
            {"joint": declare.PartJoint("j", mujoco.mjtJoint.mjJNT_BALL, "opening", 0.2, _DYNAMICS)},
            "SLIDE or HINGE",
        ),
        ({"success": declare.Threshold(0.3, above=True)}, "outside"),  # beyond the travel
        ({"start": (0.0, 0.25)}, "outside"),
        ({"start": (0.06, 0.08)}, "already meets"),  # it would start solved
    ],
)
def test_inconsistent_declarations_are_refused(change: dict, error: str):
    declared = {
        "root": "r",
        "joint": declare.PartJoint("j", declare.SLIDE, "opening", 0.2, _DYNAMICS),
        "success": declare.Threshold(0.05, above=True),
        "placement": declare.Placement((0.5, 0.0), 0.02, 0.1),
    }
    declare.Articulation(**declared)  # consistent
    with pytest.raises(ValueError, match=error):
        declare.Articulation(**(declared | change))
    assert declare.PartJoint("j", declare.HINGE, "angle", 1.0, _DYNAMICS).unit == "rad"
    assert declared["joint"].unit == "m" and declared["joint"].limits == (0.0, 0.2)
