"""The ``close_door`` task: door model, seeded resets, success test and scripted expert."""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from lerobot_pointflowmatch.envs.sim import TaskSim
from lerobot_pointflowmatch.envs.tasks import close_door
from lerobot_pointflowmatch.envs.tasks.close_door import CloseDoor


@pytest.fixture(scope="module")
def sim() -> TaskSim:
    return TaskSim("close_door")


def _object_corners(sim: TaskSim) -> np.ndarray:
    """(n, 3) world corners of the bounding boxes of every geom of the door and its frame."""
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
    task = CloseDoor()
    assert task.info.name == "close_door"
    assert task.info.instruction == "close the door"
    assert 100 <= task.info.max_episode_steps <= 250
    low, high = np.array(task.info.workspace.low), np.array(task.info.workspace.high)
    assert (low < high).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_closes_the_door(sim: TaskSim, seed: int):
    ok, ticks = sim.run_expert(seed)
    assert ok, f"seed {seed}: door at {math.degrees(sim.task.door_angle(sim.data)):.1f} deg"
    assert ticks < sim.task.info.max_episode_steps
    assert sim.task.door_angle(sim.data) < close_door.SUCCESS_ANGLE


def test_expert_actions_are_smooth_and_the_door_stays_shut(sim: TaskSim):
    sim.reset(3)
    expert = sim.task.make_expert(sim.model, sim.data, sim.handles)
    previous = sim.agent_pos()[:3]
    for _ in range(sim.task.info.max_episode_steps):
        action = expert.act(sim.handles.tcp_pose(sim.data)[0])
        assert np.linalg.norm(action[:3] - previous) <= 0.03 + 1e-6  # bounded speed per tick
        assert 0.0 <= action[9] <= 1.0
        previous = action[:3]
        sim.step(action)
        if expert.done:
            break
    assert expert.done
    for _ in range(20):  # hold the final pose 2 s: friction keeps the door where it was pushed
        sim.step(action)
    assert sim.is_success()
    assert not _robot_object_contacts(sim)  # the expert backed off


@pytest.mark.parametrize("seed", [0, 5, 11])
def test_not_successful_after_reset(sim: TaskSim, seed: int):
    sim.reset(seed)
    angle = sim.task.door_angle(sim.data)
    assert close_door.OPEN_RANGE[0] <= angle <= close_door.OPEN_RANGE[1]
    assert not sim.is_success()
    assert not _robot_object_contacts(sim)
    assert np.all(sim.data.qvel == 0.0)


def test_success_threshold_reads_the_hinge(sim: TaskSim):
    sim.reset(0)
    adr = sim.task.qpos_adr
    sim.data.qpos[adr] = close_door.SUCCESS_ANGLE + 1e-3
    assert not sim.is_success()
    sim.data.qpos[adr] = close_door.SUCCESS_ANGLE - 1e-3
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
    assert a[0][sim.task.qpos_adr] != other[0][sim.task.qpos_adr]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("angle", [None, 0.0, close_door.MAX_ANGLE])
def test_door_lies_in_the_workspace_and_reach(sim: TaskSim, seed: int, angle: float | None):
    sim.reset(seed)
    if angle is not None:  # also shut and fully open
        sim.data.qpos[sim.task.qpos_adr] = angle
        mujoco.mj_forward(sim.model, sim.data)
    corners = _object_corners(sim)
    low, high = np.array(sim.task.info.workspace.low), np.array(sim.task.info.workspace.high)
    assert (corners >= low - 1e-9).all() and (corners <= high + 1e-9).all()
    frame_xy = sim.model.body_pos[sim.task.root_id, :2]
    assert 0.4 <= frame_xy[0] <= 0.7 and abs(frame_xy[1]) < 0.2
    assert corners[:, 2].min() >= sim.scene.table_top_z - 1e-6  # stands on the table


def test_door_is_a_damped_hinge(sim: TaskSim):
    joint = sim.model.joint("door_hinge")
    assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
    assert sim.model.jnt_limited[joint.id]
    lo, hi = sim.model.jnt_range[joint.id]
    assert lo == 0.0 and hi >= close_door.OPEN_RANGE[1]
    assert sim.model.dof_damping[joint.dofadr[0]] > 0 and sim.model.dof_frictionloss[joint.dofadr[0]] > 0


def test_holding_still_does_not_close_the_door(sim: TaskSim):
    sim.reset(4)
    start = sim.task.door_angle(sim.data)
    hold = sim.agent_pos()  # the robot's current pose and gripper state as the action
    for _ in range(40):
        sim.step(hold)
        assert not sim.is_success()
    assert abs(sim.task.door_angle(sim.data) - start) < math.radians(0.5)  # the door stays put
