"""The ``unplug_charger`` task: socket model, seeded resets, success test and scripted expert."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lerobot_pointflowmatch.envs.ee import make_ee_vector
from lerobot_pointflowmatch.envs.panda import ROBOT_CONTYPE
from lerobot_pointflowmatch.envs.rendering import camera_extrinsics, camera_intrinsics
from lerobot_pointflowmatch.envs.sim import TaskSim
from lerobot_pointflowmatch.envs.tasks import TASKS, make_task
from lerobot_pointflowmatch.envs.tasks.unplug_charger import (
    PLUG_FRICTIONLOSS,
    PLUG_TRAVEL,
    SUCCESS_DISPLACEMENT,
    UnplugCharger,
)


@pytest.fixture(scope="module")
def sim() -> TaskSim:
    return TaskSim("unplug_charger")


def _object_bodies(model: mujoco.MjModel, root: int) -> list[int]:
    return [b for b in range(model.nbody) if model.body_rootid[b] == root]


def _object_corners(model: mujoco.MjModel, data: mujoco.MjData, root: int) -> np.ndarray:
    """(N, 3) world corners of the bounding boxes of every geom of the object."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    corners = []
    for body in _object_bodies(model, root):
        for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
            center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            local = center + signs * half
            corners.append(local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
    return np.concatenate(corners)


def test_registered_and_info():
    assert TASKS["unplug_charger"].endswith(":UnplugCharger")
    task = make_task("unplug_charger")
    assert isinstance(task, UnplugCharger)
    assert task.info.name == "unplug_charger"
    assert task.info.instruction == "unplug the charger from the wall"
    assert 100 <= task.info.max_episode_steps <= 300
    assert 0.0 < SUCCESS_DISPLACEMENT < PLUG_TRAVEL


def test_model_structure(sim: TaskSim):
    m, task = sim.model, sim.task
    root = task.root_id
    assert m.body_parentid[root] == 0 and m.body_jntnum[root] == 0  # fixed to the world
    assert m.body_parentid[task.charger_id] == root
    assert m.jnt_type[task.joint_id] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(m.jnt_range[task.joint_id], [0.0, PLUG_TRAVEL])
    assert m.dof_damping[task.dof_adr] > 0 and m.dof_frictionloss[task.dof_adr] > 0
    for body in _object_bodies(m, root):
        geoms = range(m.body_geomadr[body], m.body_geomadr[body] + m.body_geomnum[body])
        assert all(m.geom_group[g] == 0 for g in geoms)
        assert all(m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH for g in geoms)


def test_not_success_after_reset(sim: TaskSim):
    for seed in range(5):
        sim.reset(seed)
        assert sim.task.displacement(sim.data) == 0.0
        assert not sim.is_success()


def test_reset_is_seeded(sim: TaskSim):
    m, d, task = sim.model, sim.data, sim.task

    def snapshot(seed: int) -> tuple[np.ndarray, ...]:
        sim.reset(seed)
        grasp = d.site_xpos[task.grasp_site].copy()
        return d.qpos.copy(), m.body_pos[task.root_id].copy(), m.body_quat[task.root_id].copy(), grasp

    a, b, c = snapshot(3), snapshot(3), snapshot(4)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a[1], c[1]) and not np.allclose(a[2], c[2]) and not np.allclose(a[3], c[3])


def test_object_in_workspace_and_clear_of_robot(sim: TaskSim):
    m, d, task = sim.model, sim.data, sim.task
    low, high = np.array(task.info.workspace.low), np.array(task.info.workspace.high)
    for seed in range(10):
        for displacement in (0.0, PLUG_TRAVEL):  # plugged in, and pulled all the way out
            sim.reset(seed)
            d.qpos[task.qpos_adr] = displacement
            mujoco.mj_forward(m, d)
            corners = _object_corners(m, d, task.root_id)
            assert (corners >= low - 1e-9).all() and (corners <= high + 1e-9).all(), seed
        sim.reset(seed)
        robot_contacts = [
            c
            for c in d.contact[: d.ncon]
            if (m.geom_contype[c.geom1] == ROBOT_CONTYPE) != (m.geom_contype[c.geom2] == ROBOT_CONTYPE)
        ]
        assert robot_contacts == [], seed
        # The charger sits in the arm's reach and in front of the robot.
        grasp = d.site_xpos[task.grasp_site]
        assert 0.5 < grasp[0] < 0.65 and abs(grasp[1]) < 0.1


def test_charger_seen_by_cameras(sim: TaskSim):
    m, d, task = sim.model, sim.data, sim.task
    height, width = 240, 320
    for seed in range(5):
        sim.reset(seed)
        charger = d.site_xpos[task.grasp_site]
        for name in ("left_shoulder", "right_shoulder", "overhead"):
            cam = m.camera(name).id
            K, T = camera_intrinsics(m, cam, height, width), camera_extrinsics(d, cam)
            p = T[:3, :3].T @ (charger - T[:3, 3])
            assert p[2] > 0, name
            u, v = (K @ (p / p[2]))[:2]
            assert 0 <= u < width and 0 <= v < height, (name, u, v)


def test_plug_holds_and_moves_under_force(sim: TaskSim):
    m, d, task = sim.model, sim.data, sim.task
    moved = []
    for force in (0.5 * PLUG_FRICTIONLOSS, 2.0 * PLUG_FRICTIONLOSS):  # below and above the grip
        sim.reset(0)
        pull = -d.xmat[task.charger_id].reshape(3, 3)[:, 0]
        d.xfrc_applied[task.charger_id, :3] = force * pull
        mujoco.mj_step(m, d, 250)  # 0.5 s
        d.xfrc_applied[:] = 0.0
        moved.append(task.displacement(d))
    assert moved[0] < 0.002 and moved[1] > 0.05


def test_hold_still_does_not_succeed(sim: TaskSim):
    for seed in (0, 1):
        sim.reset(seed)
        pos, rot = sim.handles.tcp_pose(sim.data)
        action = make_ee_vector(pos, rot, 1.0).astype(np.float32)
        for _ in range(40):
            sim.step(action)
            assert not sim.is_success()
        assert sim.task.displacement(sim.data) < 1e-3


@pytest.mark.parametrize("seed", [0, 17, 42])
def test_expert_unplugs_the_charger(sim: TaskSim, seed: int):
    success, ticks = sim.run_expert(seed)
    assert success, seed
    assert ticks < sim.task.info.max_episode_steps
    assert sim.task.displacement(sim.data) > SUCCESS_DISPLACEMENT


def test_expert_actions_are_smooth_and_use_contact(sim: TaskSim):
    m, d, task = sim.model, sim.data, sim.task
    sim.reset(5)
    expert = task.make_expert(m, d, sim.handles)
    previous = sim.handles.tcp_pose(d)[0]
    pad_touch = False
    pads = {m.geom(f"{side}_pad").id for side in ("left", "right")}
    body = m.geom("charger_body").id
    for _ in range(task.info.max_episode_steps):
        action = expert.act(sim.handles.tcp_pose(d)[0])
        assert np.linalg.norm(action[:3] - previous) <= 0.03 + 1e-6  # bounded speed
        previous = action[:3].astype(float)
        sim.step(action)
        pairs = [{c.geom1, c.geom2} for c in d.contact[: d.ncon]]
        pad_touch |= any(pair & pads and body in pair for pair in pairs)
        if sim.is_success():
            break
    assert sim.is_success() and pad_touch
