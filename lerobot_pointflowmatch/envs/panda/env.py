"""The gymnasium environment: a Panda task observed through depth-derived point clouds.

Observation (a dict):

- ``agent_pos`` (10,) float32: TCP xyz, rot6d (first two columns of its rotation matrix),
  gripper open fraction (1 open);
- the point cloud at ``cloud_key`` (default ``pointcloud``), (num_points, 3 or 6) float32, in
  the world frame: merged from the depth of ``cameras``, cropped to the task's workspace and
  (by default) to above the table top, optionally voxel downsampled, sampled to exactly
  ``num_points`` (xyz, then rgb in [0, 1] with ``use_color``). LeRobot 0.6+ pass it to the
  policy as ``observation.pointcloud``; for LeRobot 0.4.4, whose ``lerobot-eval`` keeps only
  four known keys, ``--env.type=panda_pointcloud`` sets ``cloud_key="environment_state"``
  and the policy's point-cloud input step moves it back (see :mod:`lerobot_pointflowmatch.compat`);
- with ``depth_images``: ``images.<camera>_depth`` per cloud camera, (1, H, W) uint16 z-depth in
  millimetres (0: no return), the depth the cloud is made from, in the format of a
  RealSense depth image as LeRobot 0.7's ``lerobot-eval`` passes it on
  (``observation.images.<camera>_depth``), so that a policy trained on a robot's depth
  recordings evaluates here;
- ``depth_noise`` (``none``, the default, or a level of
  :mod:`~lerobot_pointflowmatch.envs.depth_noise`): every cloud camera's depth as a RealSense
  D4xx-class sensor returns it, for the cloud and the depth images alike, as the simulated robot
  (``--robot.type=pfm_sim_panda --robot.depth_noise=...``) gives it, the same noise for the
  same ``reset`` seed;
- ``pixels`` (with ``image_cameras``, or ``video_in_observation``): {camera: (H, W, 3) uint8}.
  With ``video_in_observation`` the ``video_camera``'s frame comes first, since LeRobot 0.7
  makes its evaluation videos from the first RGB observation.

Action: (10,) absolute TCP target (xyz, rot6d, gripper open fraction), reached through
damped-least-squares IK on the joint position servos at no more than Franka's rated
joint speeds; one action per control tick (``control_hz``). An action of another shape or a
non-finite one raises ``ValueError``.

Episode: ``reset(seed=...)`` draws the object's pose from the seed (same seed, same scene,
same first observation); ``terminated`` on success, ``truncated`` by gymnasium's time limit
(``max_episode_steps`` of the registered id); ``info["is_success"]`` always present.
Reward: 1 on success, else 0. ``render()`` returns the ``video_camera``'s RGB frame, at
``metadata["render_fps"]`` (an integer: LeRobot's video writers need one).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings
from lerobot_pointflowmatch.envs.depth_images import UINT16_MAX, depth_image_key, depth_millimetres
from lerobot_pointflowmatch.envs.depth_noise import DEPTH_NOISE_STREAM, add_depth_noise, depth_noise_model
from lerobot_pointflowmatch.envs.panda import VIDEO_CAMERA
from lerobot_pointflowmatch.envs.panda.scene import SceneConfig
from lerobot_pointflowmatch.envs.panda.sim import TaskSim
from lerobot_pointflowmatch.envs.rendering import (
    MultiCameraRenderer,
    black_frame,
    check_video_episodes,
    stack_frames,
)
from lerobot_pointflowmatch.envs.spaces import pointcloud_observation_space
from lerobot_pointflowmatch.geometry import pointcloud as pc
from lerobot_pointflowmatch.geometry.layout import EE_DIM

REACH = 3.0  # metres: bound of TCP coordinates in the spaces (the scene spans about 2 m)


class PandaPointCloudEnv(gym.Env):
    """A Panda manipulation task with point-cloud observations.

    Args:
        task: task name (``open_drawer``, ``unplug_charger``, ``close_door``, ``open_box``).
        cloud: how the clouds are made (:class:`~lerobot_pointflowmatch.envs.cloud_settings.CloudSettings`,
            or its ``to_dict()``); None: the defaults.
        **cloud_fields: single CloudSettings fields instead (``num_points=256``), over ``cloud``.
        image_cameras: cameras returned as RGB ``pixels`` (for image-based baselines).
        image_size: (height, width) of those images.
        control_hz: actions per simulated second.
        render_mode: ``rgb_array`` (``render()`` returns the video camera's RGB frame) or None.
        cloud_key: the observation key of the point cloud.
        video_camera: the camera of ``render()`` and of ``video_in_observation``.
        video_size: (height, width) of its frames.
        video_in_observation: also return its frame in ``pixels`` every step (LeRobot 0.7's
            lerobot-eval records videos from the observation, not from ``render()``).
        video_episodes: render the video frame in the first this many episodes after the env is
            made only; later ones get a black frame of the same size, which costs nothing
            (lerobot-eval keeps the videos of its first 10 episodes). None: every episode.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str = "open_drawer",
        cloud: CloudSettings | Mapping[str, Any] | None = None,
        image_cameras: Sequence[str] = (),
        image_size: tuple[int, int] = (128, 128),
        control_hz: float = 10.0,
        render_mode: str | None = "rgb_array",
        scene_config: SceneConfig | None = None,
        cloud_key: str = "pointcloud",
        video_camera: str = VIDEO_CAMERA,
        video_size: tuple[int, int] = (256, 256),
        video_in_observation: bool = False,
        video_episodes: int | None = None,
        depth_images: bool = False,
        depth_noise: str = "none",
        **cloud_fields: Any,
    ):
        super().__init__()
        depth_noise_model(depth_noise)  # an unknown level, naming the known ones
        cloud = CloudSettings.of(cloud)
        if cloud_fields:
            cloud = CloudSettings.from_dict(cloud.to_dict() | cloud_fields)
        self.cloud = cloud
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}.")
        if cloud_key in ("agent_pos", "pixels"):
            raise ValueError(f"cloud_key {cloud_key!r} is taken by another observation.")
        if video_in_observation and video_camera in image_cameras:
            raise ValueError(
                f"video_camera {video_camera!r} is also an image camera; pick another for the video."
            )
        check_video_episodes(video_episodes)
        if not float(control_hz).is_integer():
            raise ValueError(f"control_hz must be a whole number of actions per second, got {control_hz}.")
        self.sim = TaskSim(task, scene_config, control_hz=control_hz)
        self.task_name = self.sim.task.info.name
        self.task_description = self.sim.task.info.instruction
        self.cameras = cloud.cameras
        self.num_points, self.voxel_size, self.use_color, self.sampling = (
            cloud.num_points,
            cloud.voxel_size,
            cloud.use_color,
            cloud.sampling,
        )
        num_points, use_color = cloud.num_points, cloud.use_color
        self.image_cameras = tuple(image_cameras)
        self.depth_images = depth_images
        self.depth_noise = depth_noise
        self._depth_rng = np.random.default_rng()  # reset() seeds it from the episode's seed
        self.render_mode = render_mode
        self.cloud_key = cloud_key
        self.video_camera, self.video_in_observation = video_camera, video_in_observation
        self.video_size, self.video_episodes = tuple(video_size), video_episodes
        self._episodes = 0  # started since the env was made (video_episodes counts them)
        self.metadata = {**self.metadata, "render_fps": int(control_hz)}
        workspace = self.sim.task.info.workspace
        crop_low, crop_high = np.array(workspace.low), np.array(workspace.high)
        if cloud.table_clearance is not None:
            crop_low[2] = max(crop_low[2], self.sim.scene.table_top_z + cloud.table_clearance)
        self.crop_low = torch.tensor(crop_low, dtype=torch.float32)
        self.crop_high = torch.tensor(crop_high, dtype=torch.float32)

        model = self.sim.model
        self._depth_renderer = MultiCameraRenderer(model, self.cameras, *cloud.camera_size, rgb=use_color)
        self._image_renderer = None
        if self.image_cameras:
            self._image_renderer = MultiCameraRenderer(model, self.image_cameras, *image_size, rgb=True)
        self._video_renderer = None
        if video_in_observation or render_mode == "rgb_array":
            self._video_renderer = MultiCameraRenderer(model, (video_camera,), *video_size, rgb=True)
        # Intrinsics are fixed per camera; extrinsics are read per frame (the wrist camera moves).
        self._intrinsics = torch.from_numpy(
            np.stack([self._depth_renderer.intrinsics[c] for c in self.cameras])
        ).float()

        # Bounds: TCP positions within REACH of the origin, rot6d entries in [-1, 1], the
        # gripper in [0, 1]; cloud points inside the crop box (colours in [0, 1]).
        ee_low = np.array([-REACH] * 3 + [-1.0] * 6 + [0.0], dtype=np.float32)
        ee_high = np.array([REACH] * 3 + [1.0] * 6 + [1.0], dtype=np.float32)
        sizes = {c: tuple(video_size) for c in self._video_cameras()} | {
            c: tuple(image_size) for c in self.image_cameras
        }
        self.observation_space = pointcloud_observation_space(
            spaces.Box(ee_low, ee_high, dtype=np.float32),
            cloud_key,
            num_points,
            crop_low,
            crop_high,
            use_color,
            sizes,
        )
        if depth_images:
            self.observation_space = spaces.Dict(
                dict(self.observation_space.spaces)
                | {
                    depth_image_key(c): spaces.Box(0, UINT16_MAX, (1, *cloud.camera_size), dtype=np.uint16)
                    for c in self.cameras
                }
            )
        self.action_space = spaces.Box(ee_low, ee_high, dtype=np.float32)
        self._torch_rng = torch.Generator()
        self._expert = None

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._episodes += 1
        scene_seed = int(self.np_random.integers(2**31))
        self._torch_rng.manual_seed(int(self.np_random.integers(2**31)))
        if self.depth_noise != "none":  # as the simulated robot draws it for this seed (unseeded:
            # from the env's stream, drawn only here so that exact depth keeps its episodes' scenes)
            noise_seed = seed if seed is not None else int(self.np_random.integers(2**31))
            self._depth_rng = np.random.default_rng([noise_seed, DEPTH_NOISE_STREAM])
        self.sim.reset(scene_seed)
        self._expert = None  # this episode's, made at its first expert_action()
        return self._observation(), {"is_success": False, "task": self.task_name}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape not in ((EE_DIM,), (1, EE_DIM)):  # checked before any reshape: (2, 5) is no action
            raise ValueError(
                f"action must be ({EE_DIM},) (xyz, rot6d, gripper) or (1, {EE_DIM}), got shape "
                f"{action.shape}."
            )
        action = action.reshape(-1)
        if not np.isfinite(action).all():
            raise ValueError(f"action contains NaN or inf: {action.tolist()}")
        self.sim.step(action)
        success = self.sim.is_success()
        return self._observation(), float(success), success, False, {"is_success": success}

    def advance(self, action: np.ndarray) -> bool:
        """Step the simulation by ``action`` (10,) without making an observation (no rendering:
        the chance level and the expert's success rate need only the physics); returns whether
        the task has succeeded."""
        self.sim.step(np.asarray(action, dtype=np.float64).reshape(EE_DIM))
        return self.sim.is_success()

    def expert_action(self) -> np.ndarray:
        """(10,) float32 the task's scripted expert's target for the current tick (the expert of
        this episode, made at its first call after a reset)."""
        sim = self.sim
        if self._expert is None:
            self._expert = sim.task.make_expert(sim.model, sim.data, sim.handles)
        return self._expert.act(sim.handles.tcp_pose(sim.data)[0]).astype(np.float32)

    @property
    def episode_steps(self) -> int:
        """The task's time limit in control ticks (the registered ids' default)."""
        return self.sim.task.info.max_episode_steps

    def render(self):
        if self._video_renderer is None:
            return None
        if self.video_episodes is not None and self._episodes > self.video_episodes:
            return black_frame(self.video_size)
        return self._video_renderer.render(self.sim.data)[self.video_camera].rgb

    def close(self):
        for renderer in (self._depth_renderer, self._image_renderer, self._video_renderer):
            if renderer is not None:
                renderer.close()

    # ------------------------------------------------------------------ observation

    def point_cloud(self) -> np.ndarray:
        """(num_points, 3 or 6) float32 cloud of the current state (see the module docstring)."""
        return self._cloud_from_frames(self._render_depth())

    def _render_depth(self) -> dict:
        """The cloud cameras' frames, their depth as the ``depth_noise`` model returns it."""
        frames = self._depth_renderer.render(self.sim.data)
        if self.depth_noise == "none":
            return frames
        return {
            camera: dataclasses.replace(
                frame, depth=add_depth_noise(frame.depth, frame.K, self.depth_noise, self._depth_rng)
            )
            for camera, frame in frames.items()
        }

    def _cloud_from_frames(self, frames: dict) -> np.ndarray:
        depth, cam_to_world, rgb = stack_frames(frames, self.cameras, rgb=self.use_color)
        cloud = pc.depth_to_cloud(
            depth,
            self._intrinsics,
            cam_to_world,
            [(self.crop_low, self.crop_high)],
            self.num_points,
            rgb=rgb,
            voxel_size=self.voxel_size,
            sampling=self.sampling,
            generator=self._torch_rng,
            where=f"the {self.task_name} workspace",
        )
        return cloud[0].numpy().astype(np.float32)

    def _video_cameras(self) -> tuple[str, ...]:
        return (self.video_camera,) if self.video_in_observation else ()

    def _observation(self) -> dict:
        frames = self._render_depth()
        obs = {"agent_pos": self.sim.agent_pos(), self.cloud_key: self._cloud_from_frames(frames)}
        if self.depth_images:
            obs |= {depth_image_key(c): depth_millimetres(frames[c].depth)[None] for c in self.cameras}
        pixels = {c: self.render() for c in self._video_cameras()}  # first: LeRobot 0.7's video
        if self.image_cameras:
            frames = self._image_renderer.render(self.sim.data, self.image_cameras)
            pixels |= {c: frames[c].rgb for c in self.image_cameras}
        if pixels:
            obs["pixels"] = pixels
        return obs
