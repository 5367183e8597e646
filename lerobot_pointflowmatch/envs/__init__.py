"""Simulated scenes for point-cloud manipulation: our MuJoCo Franka Panda tasks and Meta-World.

Submodules (import them explicitly; this package imports nothing heavy):

- :mod:`~lerobot_pointflowmatch.envs.suites`: the simulator suites (``panda``, ``metaworld``)
  as the recorder and the benchmark see them; :mod:`~lerobot_pointflowmatch.envs.cloud_settings`
  (how an env makes its clouds), :mod:`~lerobot_pointflowmatch.envs.env_config` (the base of the
  LeRobot EnvConfigs), :mod:`~lerobot_pointflowmatch.envs.spaces` (the observation space).
- :mod:`~lerobot_pointflowmatch.envs.metaworld`: Meta-World observed through DP3's point cloud.
- :mod:`~lerobot_pointflowmatch.envs.panda`: the Panda model built with ``mujoco.MjSpec``,
  its kinematic constants, and :class:`~lerobot_pointflowmatch.envs.panda.PandaScene`
  (table, lights, RLBench-like cameras) that tasks add their objects to.
- :mod:`~lerobot_pointflowmatch.envs.rendering`: fast multi-camera RGB-D rendering with
  OpenCV-convention intrinsics/extrinsics, and ``depth_to_world_points``.
- :mod:`~lerobot_pointflowmatch.envs.ik`: damped-least-squares IK on the TCP site.
- :mod:`~lerobot_pointflowmatch.envs.ee`: the 10-D end effector in the simulator.
- :mod:`~lerobot_pointflowmatch.envs.controller`: applies 10-D actions to a running sim.

Headless rendering: MuJoCo chooses its OpenGL backend from ``MUJOCO_GL`` once, when
``mujoco`` is first imported. Every submodule here imports ``mujoco``, so this package
sets ``MUJOCO_GL=egl`` on Linux when the variable is unset, before any of them loads.
Set ``MUJOCO_GL`` yourself (``osmesa``, ``glfw``) before importing to override it.
"""

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

# The camera of evaluation videos (see panda.default_cameras): it shows the gripper and the
# task's object. Here so the LeRobot env config can name it without loading MuJoCo.
VIDEO_CAMERA = "overview"
