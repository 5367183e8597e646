"""Open a drawer: grasp the handle bar of a small cabinet's top drawer and pull it out.

Modelled on RLBench's ``open_drawer`` (a cabinet with a handle bar on each drawer front).

The object (one root body ``cabinet`` fixed to the world, no joint)
------------------------------------------------------------------
Frame of the root: origin on the table top under the cabinet's centre, x pointing from
the front of the cabinet to its back (the front faces the robot, i.e. world -x before the
random yaw), z up. Sizes (m):

- carcass ``CABINET_DEPTH`` x ``CABINET_WIDTH`` x ``CABINET_HEIGHT`` = 0.24 x 0.32 x 0.415:
  a 4 cm plinth, a top, two sides, a back (1.5 cm panels), a closed lower compartment
  (fixed front panel and a shelf at 0.24-0.255 m) and an open bay above the shelf (a
  bedside-table layout with the drawer on top);
- drawer (child body ``drawer``) in the bay, on a slide joint along the root's -x
  (positive = open), range 0 .. ``DRAWER_TRAVEL`` = 0.2 m, damping 8 N s/m (about 1.5 N
  at a 0.2 m/s pull), frictionloss 1.5 N (it does not roll out on its own), armature
  0.05 kg. An overlay front panel (31 x 16 x 1.8 cm, 2 mm in front of the carcass) and an
  open-top tray (20 cm deep, 1 cm walls) that keeps 3 mm of clearance from the carcass,
  so drawer and carcass never touch (their contacts are excluded as well: the joint
  already guides the drawer). Wood at 500 kg/m^3: with the steel handle 1.26 kg;
- handle: a horizontal bar (capsule, radius 1 cm, 13 cm long, along the root's y) on two
  standoffs, its axis ``HANDLE_STANDOFF`` = 5.5 cm in front of the drawer front and
  ``HANDLE_HEIGHT`` = 0.33 m above the table (site ``drawer_handle`` at its centre).

Success: the drawer is open by more than ``SUCCESS_OPENING`` = 0.12 m (60 % of its travel,
enough to reach into it), read from the slide joint.

Expert
------
Approach from the front with the approach axis pointing into the drawer and tilted
``APPROACH_PITCH`` = 45 deg below horizontal, the fingers closing in the vertical plane
through the pull axis (one pad above-behind the bar, one below-in-front). A level
approach is out of the Panda's reach at this height and distance: in the elbow-up
configurations the home pose starts from, joint 6 (max 3.75 rad) only lets the hand
point level when the wrist is high and far (TCP about 0.35 m above the base and x > 0.75
m); a 45 deg tilt reaches TCP x 0.40-0.93 m at 0.2-0.35 m above the table. The handle
height and the cabinet distance also keep the arm away from the shoulder singularity
(joint 2 near 0, joints 1 and 3 aligned) where the IK's solutions jump: lower or farther
handles made the TCP lag its command by up to 6 cm. Phases: move to 10 cm before the bar
along the approach axis, slide in until the bar is between the pads, close (the pad
behind the bar hooks it, so the pull does not rely on friction alone), pull along the
drawer axis to ``PULL_TARGET`` = 0.15 m of opening (the target is recomputed every tick
from the handle's current position and the drawer's opening), release, back off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from lerobot_pointflowmatch.envs.panda import FINGER_MAX, PandaHandles, PandaScene
from lerobot_pointflowmatch.envs.tasks.base import (
    Task,
    TaskInfo,
    Waypoint,
    WaypointExpert,
    Workspace,
    yaw_quat,
)

# --- object layout (root frame, metres)
CABINET_DEPTH = 0.24
CABINET_WIDTH = 0.32
CABINET_HEIGHT = 0.415
PANEL = 0.015  # carcass panel thickness
PLINTH = 0.04  # height of the carcass floor
SHELF = (0.24, 0.255)  # shelf under the drawer bay (z range)
CLEARANCE = 0.003  # gap between the drawer and the carcass
FRONT_THICKNESS = 0.018
FRONT_GAP = 0.002  # between the drawer front and the carcass edge
FRONT_Z = (0.249, 0.411)  # drawer front panel (z range)
HANDLE_HEIGHT = 0.33  # bar axis above the table top (centre of the drawer front)
HANDLE_STANDOFF = 0.055  # bar axis in front of the drawer front's face
HANDLE_RADIUS = 0.01
HANDLE_HALF_LENGTH = 0.065
STANDOFF_Y = 0.05
DRAWER_TRAVEL = 0.2

# --- joint dynamics
DRAWER_DAMPING = 8.0  # N s/m
DRAWER_FRICTIONLOSS = 1.5  # N
DRAWER_ARMATURE = 0.05  # kg (runner inertia); also steadies the light joint
WOOD_DENSITY = 500.0  # kg/m^3

# --- randomization (world frame, relative to the robot base): the handle then sits at
# x 0.50-0.59 m closed and 0.36-0.45 m pulled, |y| < 0.1 m, within the tilted grasp's reach.
NOMINAL_XY = (0.74, 0.0)
XY_RANGE = 0.04  # +- m
YAW_RANGE = math.radians(15.0)  # +- rad

# --- task / expert
SUCCESS_OPENING = 0.12  # m
PULL_TARGET = 0.15  # m, what the expert pulls to (margin over the threshold)
APPROACH_PITCH = math.radians(45.0)  # below horizontal
PREGRASP_DISTANCE = 0.10  # m before the bar, along the approach axis
APPROACH_OPEN = 0.7  # open fraction while approaching: the far finger stays clear of the front
RETREAT = 0.10  # m, back along the approach axis after releasing

_WOOD = (0.55, 0.38, 0.24, 1.0)
_DRAWER = (0.72, 0.55, 0.38, 1.0)
_METAL = (0.75, 0.76, 0.78, 1.0)


def tilted_grasp_rotation(inward: np.ndarray, pitch: float) -> np.ndarray:
    """(3, 3) TCP orientation for pinching a horizontal bar from the front and above.

    Args:
        inward: (3,) horizontal direction pointing into the drawer (the pull axis reversed).
        pitch: tilt of the approach axis below horizontal (rad).
    Returns:
        Columns x, y, z: z (approach) = ``inward`` tilted down by ``pitch``; y (the
        closing direction) perpendicular to it in the vertical plane through ``inward``,
        pointing up; x = y cross z, along the bar.
    """
    inward = np.asarray(inward, dtype=float).copy()
    inward[2] = 0.0
    inward /= np.linalg.norm(inward)
    up = np.array([0.0, 0.0, 1.0])
    z = math.cos(pitch) * inward - math.sin(pitch) * up
    y = math.sin(pitch) * inward + math.cos(pitch) * up
    return np.column_stack([np.cross(y, z), y, z])


def _box(
    body: mujoco.MjsBody,
    name: str,
    lo: Sequence[float],
    hi: Sequence[float],
    rgba: Sequence[float],
    density: float | None = None,
) -> mujoco.MjsGeom:
    """Add a box spanning the corners ``lo`` .. ``hi`` (3,) in the body frame."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    geom = body.add_geom()
    geom.name = name
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.pos = list((lo + hi) / 2)
    geom.size = list((hi - lo) / 2)
    geom.rgba = list(rgba)
    geom.group = 0
    if density is not None:
        geom.density = density
    return geom


def _segment(
    body: mujoco.MjsBody,
    name: str,
    kind: mujoco.mjtGeom,
    p0: Sequence[float],
    p1: Sequence[float],
    radius: float,
    rgba: Sequence[float],
    density: float | None = None,
) -> mujoco.MjsGeom:
    """Add a capsule or cylinder from ``p0`` to ``p1`` (3,) in the body frame."""
    geom = body.add_geom()
    geom.name = name
    geom.type = kind
    geom.fromto = [*p0, *p1]
    geom.size = [radius, 0.0, 0.0]
    geom.rgba = list(rgba)
    geom.group = 0
    if density is not None:
        geom.density = density
    return geom


class OpenDrawer(Task):
    """Pull a cabinet drawer open by its handle (see the module docstring)."""

    def __init__(self) -> None:
        self.info = TaskInfo(
            name="open_drawer",
            instruction="open the drawer",
            max_episode_steps=150,
            workspace=Workspace(low=(0.05, -0.45, 0.74), high=(1.0, 0.45, 1.35)),
            extra={"success_opening_m": SUCCESS_OPENING},
        )
        self.table_top_z = 0.75
        self.robot_base = np.array([0.0, 0.0, 0.75])
        self.root_id = -1
        self.drawer_id = -1
        self.joint_id = -1
        self.qpos_adr = -1
        self.dof_adr = -1
        self.handle_site = -1
        self.yaw = 0.0

    # ------------------------------------------------------------------ model

    def build(self, scene: PandaScene) -> None:
        self.table_top_z = scene.table_top_z
        self.robot_base = np.asarray(scene.robot_base, dtype=float).copy()
        d, w, h, t = CABINET_DEPTH / 2, CABINET_WIDTH / 2, CABINET_HEIGHT, PANEL

        root = scene.spec.worldbody.add_body()
        root.name = "cabinet"
        root.pos = [self.robot_base[0] + NOMINAL_XY[0], self.robot_base[1] + NOMINAL_XY[1], self.table_top_z]
        # Carcass: plinth, top, sides, back, the closed lower compartment's front and the
        # shelf under the drawer bay; the bay is open at the front (x = -d).
        _box(root, "cabinet_plinth", (-d, -w, 0.0), (d, w, PLINTH), _WOOD)
        _box(root, "cabinet_top", (-d, -w, h - t), (d, w, h), _WOOD)
        _box(root, "cabinet_left", (-d, w - t, PLINTH), (d, w, h - t), _WOOD)
        _box(root, "cabinet_right", (-d, -w, PLINTH), (d, -w + t, h - t), _WOOD)
        _box(root, "cabinet_back", (d - t, -w + t, PLINTH), (d, w - t, h - t), _WOOD)
        _box(root, "cabinet_lower_front", (-d, -w + t, PLINTH), (-d + t, w - t, SHELF[0]), _WOOD)
        _box(root, "cabinet_shelf", (-d, -w + t, SHELF[0]), (d - t, w - t, SHELF[1]), _WOOD)

        drawer = root.add_body()
        drawer.name = "drawer"
        slide = drawer.add_joint()
        slide.name = "drawer_slide"
        slide.type = mujoco.mjtJoint.mjJNT_SLIDE
        slide.axis = [-1.0, 0.0, 0.0]  # out of the front: positive opening
        slide.range = [0.0, DRAWER_TRAVEL]
        slide.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        slide.damping = [DRAWER_DAMPING, 0.0, 0.0]
        slide.frictionloss = DRAWER_FRICTIONLOSS
        # Stiffer than MuJoCo's default soft friction (0.02 s), which lets a joint creep at
        # about 1 cm/s per N of sub-threshold load; 4 ms = two physics steps.
        slide.solref_friction = [0.004, 1.0]
        slide.solimp_friction = [0.99, 0.999, 0.001, 0.5, 2.0]
        slide.armature = DRAWER_ARMATURE

        c, wall = CLEARANCE, 0.01
        inner_w = w - t - c  # tray's outer half width
        tray_lo_z, tray_hi_z = SHELF[1] + c, h - t - 0.02
        tray_back = d - t - 0.025
        # Overlay front: covers the bay, its back face FRONT_GAP in front of the carcass.
        front_back = -d - FRONT_GAP
        front_face = front_back - FRONT_THICKNESS
        _box(
            drawer,
            "drawer_front",
            (front_face, -w + 0.004, FRONT_Z[0]),
            (front_back, w - 0.004, FRONT_Z[1]),
            _DRAWER,
            WOOD_DENSITY,
        )
        tray = (
            ("drawer_bottom", (-d, -inner_w, tray_lo_z), (tray_back, inner_w, tray_lo_z + wall)),
            ("drawer_left", (-d, inner_w - wall, tray_lo_z), (tray_back, inner_w, tray_hi_z)),
            ("drawer_right", (-d, -inner_w, tray_lo_z), (tray_back, -inner_w + wall, tray_hi_z)),
            (
                "drawer_rear",
                (tray_back - wall, -inner_w + wall, tray_lo_z),
                (tray_back, inner_w - wall, tray_hi_z),
            ),
        )
        for name, lo, hi in tray:
            _box(drawer, name, lo, hi, _DRAWER, WOOD_DENSITY)

        bar_x = front_face - HANDLE_STANDOFF
        cyl, cap = mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE
        for side, y in (("left", STANDOFF_Y), ("right", -STANDOFF_Y)):
            start, end = (front_face, y, HANDLE_HEIGHT), (bar_x, y, HANDLE_HEIGHT)
            _segment(drawer, f"drawer_standoff_{side}", cyl, start, end, 0.006, _METAL, 2000.0)
        bar = _segment(
            drawer,
            "drawer_handle_bar",
            cap,
            (bar_x, -HANDLE_HALF_LENGTH, HANDLE_HEIGHT),
            (bar_x, HANDLE_HALF_LENGTH, HANDLE_HEIGHT),
            HANDLE_RADIUS,
            _METAL,
            2000.0,
        )
        bar.friction = [1.0, 0.01, 0.001]
        site = drawer.add_site()
        site.name = "drawer_handle"
        site.pos = [bar_x, 0.0, HANDLE_HEIGHT]
        site.size = [0.005, 0.0, 0.0]
        site.group = 5  # sites are never drawn

        # The slide joint guides the drawer; carcass contacts could only add jitter.
        exclude = scene.spec.add_exclude()
        exclude.bodyname1 = "cabinet"
        exclude.bodyname2 = "drawer"

    def bind(self, model: mujoco.MjModel) -> None:
        self.root_id = model.body("cabinet").id
        self.drawer_id = model.body("drawer").id
        self.joint_id = model.joint("drawer_slide").id
        self.qpos_adr = int(model.jnt_qposadr[self.joint_id])
        self.dof_adr = int(model.jnt_dofadr[self.joint_id])
        self.handle_site = model.site("drawer_handle").id

    # ------------------------------------------------------------------ episode

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        dx, dy = rng.uniform(-XY_RANGE, XY_RANGE, size=2)
        self.yaw = float(rng.uniform(-YAW_RANGE, YAW_RANGE))
        model.body_pos[self.root_id] = [
            self.robot_base[0] + NOMINAL_XY[0] + dx,
            self.robot_base[1] + NOMINAL_XY[1] + dy,
            self.table_top_z,
        ]
        model.body_quat[self.root_id] = yaw_quat(self.yaw)
        data.qpos[self.qpos_adr] = 0.0  # closed
        data.qvel[self.dof_adr] = 0.0

    def opening(self, data: mujoco.MjData) -> float:
        """How far the drawer is pulled out (m), 0 = closed."""
        return float(data.qpos[self.qpos_adr])

    def is_success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.opening(data) > SUCCESS_OPENING

    # ------------------------------------------------------------------ expert

    def make_expert(
        self, model: mujoco.MjModel, data: mujoco.MjData, handles: PandaHandles
    ) -> WaypointExpert:
        def plan() -> list[Waypoint]:
            # Everything from the current simulator state: the handle's world position and
            # the drawer's axis (the drawer body's -x, the joint axis, in world).
            handle = data.site_xpos[self.handle_site].copy()
            pull = -data.xmat[self.drawer_id].reshape(3, 3)[:, 0]
            rot = tilted_grasp_rotation(-pull, APPROACH_PITCH)
            approach = rot[:, 2]
            # The handle's position at the target opening, on the drawer's straight track.
            pulled = handle + pull * (PULL_TARGET - self.opening(data))
            return [
                Waypoint(handle - approach * PREGRASP_DISTANCE, rot, APPROACH_OPEN, tolerance=0.01),
                Waypoint(handle, rot, APPROACH_OPEN, max_speed=0.015, tolerance=0.004),
                Waypoint(handle, rot, 0.0, max_speed=0.01, tolerance=0.006, hold=5),  # close
                Waypoint(pulled, rot, 0.0, max_speed=0.02, tolerance=0.008),
                Waypoint(pulled, rot, APPROACH_OPEN, max_speed=0.01, tolerance=0.01, hold=3),  # release
                Waypoint(pulled - approach * RETREAT, rot, APPROACH_OPEN, tolerance=0.01),
            ]

        pos, rot = handles.tcp_pose(data)
        return WaypointExpert(plan, pos, rot, handles.finger_opening(data) / FINGER_MAX)
