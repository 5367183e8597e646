"""The ``open_box`` task: box and lid model, seeded resets, success test and scripted expert."""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from lerobot_pointflowmatch.envs.sim import TaskSim
from lerobot_pointflowmatch.envs.tasks import open_box
from lerobot_pointflowmatch.envs.tasks.open_box import OpenBox


@pytest.fixture(scope="module")
def sim() -> TaskSim:
    return TaskSim("open_box")


def _object_corners(sim: TaskSim) -> np.ndarray:
    """(n, 3) world corners of the bounding boxes of every geom of the box and its lid."""
    model, data = sim.model, sim.data
    root = sim.task.root_id
    corners = []
    signs = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=float)
    for g in range(model.ngeom):
        if model.body_rootid[model.geom_bodyid[g]] != root:
            continue
        center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = center + signs * half
        corners.append(data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T)
    return np.concatenate(corners)


def _robot_object_contacts(sim: TaskSim) -> list[tuple[str, str]]:
    model, data = sim.model, sim.data
    robot = {sim.handles.hand_body, *range(model.body("link0").id, model.body("right_finger").id + 1)}
    pairs = []
    for c in data.contact[: data.ncon]:
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        if (b1 in robot) != (b2 in robot):
            pairs.append((model.geom(c.geom1).name, model.geom(c.geom2).name))
    return pairs


def test_registered_and_described():
    task = OpenBox()
    assert task.info.name == "open_box"
    assert task.info.instruction == "open the box"
    assert 100 <= task.info.max_episode_steps <= 250
    low, high = np.array(task.info.workspace.low), np.array(task.info.workspace.high)
    assert (low < high).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_opens_the_box(sim: TaskSim, seed: int):
    ok, ticks = sim.run_expert(seed)
    assert ok, f"seed {seed}: lid at {math.degrees(sim.task.lid_angle(sim.data)):.1f} deg"
    assert ticks < sim.task.info.max_episode_steps
    assert sim.task.lid_angle(sim.data) > open_box.SUCCESS_ANGLE


def test_expert_actions_are_smooth_and_the_lid_stays_open(sim: TaskSim):
    sim.reset(3)
    expert = sim.task.make_expert(sim.model, sim.data, sim.handles)
    previous = sim.agent_pos()[:3]
    grasped = False
    for _ in range(sim.task.info.max_episode_steps):
        action = expert.act(sim.handles.tcp_pose(sim.data)[0])
        assert np.linalg.norm(action[:3] - previous) <= 0.03 + 1e-6  # bounded speed per tick
        assert 0.0 <= action[9] <= 1.0
        previous = action[:3]
        sim.step(action)
        # The lid is moved through contact: the pads pinch the handle while it rises.
        if sim.task.lid_angle(sim.data) > math.radians(10) and not grasped:
            names = {n for pair in _robot_object_contacts(sim) for n in pair}
            grasped = {"left_pad", "right_pad", "box_handle"} <= names
        if expert.done:
            break
    assert expert.done and grasped
    for _ in range(20):  # hold the final pose 2 s: the stiff hinge keeps the lid open
        sim.step(action)
    assert sim.is_success()
    assert not _robot_object_contacts(sim)  # the expert backed off


@pytest.mark.parametrize("seed", [0, 5, 11])
def test_not_successful_after_reset(sim: TaskSim, seed: int):
    sim.reset(seed)
    assert sim.task.lid_angle(sim.data) == 0.0
    assert not sim.is_success()
    assert not _robot_object_contacts(sim)
    assert np.all(sim.data.qvel == 0.0)


def test_success_threshold_reads_the_hinge(sim: TaskSim):
    sim.reset(0)
    adr = sim.task.qpos_adr
    sim.data.qpos[adr] = open_box.SUCCESS_ANGLE - 1e-3
    assert not sim.is_success()
    sim.data.qpos[adr] = open_box.SUCCESS_ANGLE + 1e-3
    assert sim.is_success()


def test_reset_is_seeded(sim: TaskSim):
    root = sim.task.root_id

    def snapshot(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sim.reset(seed)
        return sim.data.qpos.copy(), sim.model.body_pos[root].copy(), sim.model.body_quat[root].copy()

    a, b, other = snapshot(7), snapshot(7), snapshot(8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a[1], other[1])
    assert not np.allclose(a[2], other[2])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("lid", [0.0, open_box.MAX_ANGLE])
def test_box_lies_in_the_workspace_and_reach(sim: TaskSim, seed: int, lid: float):
    sim.reset(seed)
    sim.data.qpos[sim.task.qpos_adr] = lid  # closed and fully open
    mujoco.mj_forward(sim.model, sim.data)
    corners = _object_corners(sim)
    low, high = np.array(sim.task.info.workspace.low), np.array(sim.task.info.workspace.high)
    assert (corners >= low - 1e-9).all() and (corners <= high + 1e-9).all()
    box_xy = sim.model.body_pos[sim.task.root_id, :2]
    assert 0.4 <= box_xy[0] <= 0.7 and abs(box_xy[1]) < 0.2
    assert corners[:, 2].min() >= sim.scene.table_top_z - 1e-6  # stands on the table


def test_lid_is_a_damped_hinge_that_stays_put(sim: TaskSim):
    joint = sim.model.joint("box_hinge")
    assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
    assert sim.model.jnt_limited[joint.id]
    assert sim.model.dof_damping[joint.dofadr[0]] > 0
    sim.reset(0)
    sim.data.qpos[sim.task.qpos_adr] = math.radians(40)  # left half open, it does not fall shut
    mujoco.mj_forward(sim.model, sim.data)
    hold = sim.agent_pos()
    for _ in range(20):
        sim.step(hold)
    assert abs(sim.task.lid_angle(sim.data) - math.radians(40)) < math.radians(1)


def test_holding_still_does_not_open_the_box(sim: TaskSim):
    sim.reset(4)
    hold = sim.agent_pos()  # the robot's current pose and gripper state as the action
    for _ in range(40):
        sim.step(hold)
        assert not sim.is_success()
    assert abs(sim.task.lid_angle(sim.data)) < math.radians(0.5)
