"""The simulated Franka Panda as a LeRobot robot (``--robot.type=pfm_sim_panda``): what a real arm
with RealSense cameras gives LeRobot, from the plugin's MuJoCo tasks.

Observation (``get_observation()``, keys as ``observation_features``):

- the end effector, one float per name of :data:`~lerobot_pointflowmatch.geometry.layout.EE_NAMES`
  (TCP xyz in metres, rot6d, gripper open fraction; ``observation.state`` in a dataset, as in
  ``pfm-record``'s);
- per camera ``<name>``: (H, W, 3) uint8 RGB, row 0 at the top, with ``use_rgb``;
- per camera with ``use_depth``: ``<name>_depth``, (H, W, 1) uint16 z-depth in millimetres, 0 where
  nothing is within the far plane (5 m): what ``RealSenseCamera.read_depth`` returns. Exact, or
  with ``--robot.depth_noise=low|medium|high`` as a RealSense D4xx's
  (:mod:`~lerobot_pointflowmatch.envs.depth_noise`; drawn per camera in ``cameras`` order, from a
  generator seeded per episode).

No point cloud, intrinsics or pose: as on hardware, the policy's pre-processor makes the cloud
from the depth images and a calibration file. :meth:`PfmSimPanda.camera_calibration` holds the cameras'
true intrinsics and poses, written at ``connect()`` to ``--robot.camera_calibration_path``.

Action (``send_action``): the same 10 names, the absolute TCP target, reached through the
simulator's IK at no more than the Panda's joint speeds. One action advances the simulation by one
control tick (1 / ``fps`` s).

Frame: state, actions and calibrated poses are in the scene's world frame (z up, the floor at 0),
the frame of the env's clouds and of the tasks' crop boxes. The Panda's base stands at (0, 0,
0.75) in it, axes aligned (facing +x): the calibration file's ``base`` frame is this one, the frame
the robot's actions are expressed in.

Episodes: a LeRobot ``SimRobot``
--------------------------------
LeRobot 0.7.1 gives episode boundaries to sim robots only: ``start_episode(robot)`` and
``episode_ended(robot)`` (``lerobot/robots/utils.py``) act for ``isinstance(robot, SimRobot)``.
With them

- ``lerobot-record`` resets the scene before each dataset episode and ends the episode on the
  frame where the task succeeds or its time limit passes: one demo per sim episode;
- ``lerobot-rollout --strategy.type=base`` starts a new sim episode, with a fresh policy (its
  queues and inference engine reset), whenever one ends; ``episodic`` records one dataset episode
  per sim episode and resets the policy at each start.

So this robot is a ``SimRobot`` subclass, with the ``SimRobot`` contract: each action advances
the simulation by one tick; once the episode has ended the robot keeps its final state and ignores
actions until ``start_episode()``; ``latest`` (a ``lerobot.sim.StepResult``) keeps the last
reward, termination and success. It does not run ``SimRobot.__init__``, which builds a LeRobot env
from an ``EnvConfig``: it simulates itself and overrides every method that would use that env.

Being a ``SimRobot`` has three more effects in ``lerobot-rollout``, met in
:mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.lerobot_sim`: ``--fps`` is checked against
``descriptor.fps``; the checkpoint is validated against ``descriptor`` and ``config.env``'s
processors; and every state and action component is kept (a real robot keeps only names ending
in ``.pos`` / ``.vel``, which would drop all ten of ours).

Trade-offs: a plain ``Robot`` would need nothing of the kind but gets real-robot semantics, which
a simulator cannot serve: episodes by wall-clock time and no reset, so a recorded episode would
hold part of one sim episode or several, and rollout would drop our state and actions. The price
of the subclass: it follows ``SimRobot``'s internals (a LeRobot release that gives ``SimRobot``
new methods may need overrides here); LeRobot refuses the rollout strategies that cannot restart
sim episodes (sentry, highlight, dagger) only for ``--robot.type=sim``, so with this robot they
run its first episode and then hold; and LeRobot's wall-clock limits still apply: pass a
``--dataset.episode_time_s`` longer than ``episode_length / fps`` (plus the loop's slack) and
``--dataset.reset_time_s=0`` (in the reset phase the ended episode ignores actions). Only LeRobot
0.7 has these hooks: on 0.6.1 (no ``SimRobot``; ``lerobot-record`` without a policy, and a
rollout that keeps only ``.pos`` / ``.vel`` names) the robot refuses to start.

Success: ``latest.is_success``, :attr:`PfmSimPanda.episode_outcome`, a log line per episode and,
with ``--robot.outcomes_path``, a JSON line per episode
(:mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.outcomes`), from which
``summarize(path)`` gives a rollout's success rate. An episode that took no action (the one
``connect()`` starts before ``lerobot-record`` starts its own) is not counted and its seed is used
again.

The teleoperator ``--teleop.type=pfm_sim_expert`` reaches this robot's simulation through
:mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.live` (by ``--robot.id``).

Speed: one render per camera gives RGB and depth together
(:class:`~lerobot_pointflowmatch.envs.rendering.MultiCameraRenderer`, one per image size), made at
the first observation in the thread that observes; an observation is rendered once per tick.
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
from functools import cached_property
from pathlib import Path

import numpy as np
from gymnasium.utils import seeding
from lerobot.robots.robot import Robot
from lerobot.utils.constants import OBS_STATE
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.calibration.calibration_file import Calibration, CameraCalibration
from lerobot_pointflowmatch.envs.depth_images import MM_PER_M, depth_millimetres
from lerobot_pointflowmatch.envs.depth_noise import DEPTH_NOISE_STREAM, add_depth_noise
from lerobot_pointflowmatch.envs.panda.sim import TaskSim
from lerobot_pointflowmatch.envs.rendering import (
    MultiCameraRenderer,
    camera_extrinsics,
    camera_intrinsics,
)
from lerobot_pointflowmatch.geometry.layout import EE_DIM, EE_NAMES
from lerobot_pointflowmatch.robots.pfm_sim_panda import live
from lerobot_pointflowmatch.robots.pfm_sim_panda.config_pfm_sim_panda import ROBOT_TYPE, PfmSimPandaConfig
from lerobot_pointflowmatch.robots.pfm_sim_panda.outcomes import EpisodeOutcome, append_outcome

if compat.LINE == "0.7":
    from lerobot.robots.sim_robot import SimRobot as RobotBase
    from lerobot.sim import StepResult

    from lerobot_pointflowmatch.robots.pfm_sim_panda.lerobot_sim import describe
else:  # no SimRobot: the class exists for LeRobot's factory to find, and refuses to start
    RobotBase = Robot

logger = logging.getLogger(__name__)

MOVING_CAMERAS = ("wrist",)  # on the hand: no fixed pose for a calibration file


def scene_seed(seed: int | None) -> int | None:
    """The task's scene seed for episode seed ``seed``: the one ``PandaPointCloudEnv.reset(seed)``
    draws, so the robot's episode ``seed`` shows the env's scene of that seed."""
    return None if seed is None else int(seeding.np_random(seed)[0].integers(2**31))


class PfmSimPanda(RobotBase):
    """The simulated Panda; see the module docstring for its contract.

    Attributes:
        sim: the task's physics (:class:`~lerobot_pointflowmatch.envs.panda.sim.TaskSim`), which
            the scripted-expert teleoperator reads.
        episode_length: the time limit in control ticks.
        episode_index: the current episode, counted from 0 over episodes that took an action.
        reset_count: resets so far (a teleoperator remakes its expert when it changes).
        latest: the last reset's or step's ``StepResult`` (batch of one), as a ``SimRobot``'s.
    """

    config_class = PfmSimPandaConfig
    name = ROBOT_TYPE
    supports_command_hold = True

    def __init__(self, config: PfmSimPandaConfig):
        if compat.LINE != "0.7":
            raise RuntimeError(
                f"--robot.type={ROBOT_TYPE} needs LeRobot 0.7's sim-robot episodes "
                "(lerobot.robots.sim_robot: scene resets and episode ends in lerobot-record and "
                f"lerobot-rollout); this is LeRobot {compat.LEROBOT_VERSION}, which records by wall-clock "
                "time only. Record demos with pfm-record."
            )
        Robot.__init__(self, config)  # not SimRobot.__init__: it would build a LeRobot env
        self.config = config
        self.sim = TaskSim(config.task, control_hz=config.fps)
        self.task_description = self.sim.task.info.instruction
        self.episode_length = config.episode_length or self.sim.task.info.max_episode_steps
        self.scene_cameras = {key: camera.scene_camera or key for key, camera in config.cameras.items()}
        self.descriptor = describe(
            ROBOT_TYPE,
            config.task,
            config.fps,
            self.episode_length,
            {key: shape for key, shape in self.observation_features.items() if isinstance(shape, tuple)},
        )
        self.latest: StepResult | None = None
        self.episode_index = 0
        self.reset_count = 0
        self._connected = False
        self._steps = 0
        self._seed: int | None = None
        self._success = False
        self._reported = False
        self._run = ""
        self._renderers = None
        self._cached: tuple[tuple[int, int], dict] | None = None
        self._depth_rng = np.random.default_rng()

    # ------------------------------------------------------------------ features

    @property
    def cameras(self) -> dict:
        """{name: camera config}, as a hardware robot's ``cameras`` (LeRobot sizes its image
        writers by their number)."""
        return dict(self.config.cameras)

    @cached_property
    def observation_features(self) -> dict[str, type | tuple[int, ...]]:
        features: dict[str, type | tuple[int, ...]] = dict.fromkeys(EE_NAMES, float)
        for key, camera in self.config.cameras.items():
            if camera.use_rgb:
                features[key] = (camera.height, camera.width, 3)
            if camera.use_depth:
                features[f"{key}_depth"] = (camera.height, camera.width, 1)
        return features

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(EE_NAMES, float)

    # ------------------------------------------------------------------ connection

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Write the cameras' true calibration to ``camera_calibration_path`` (``lerobot-calibrate``)."""
        if self.config.camera_calibration_path is None:
            raise ValueError(
                f"Set --robot.camera_calibration_path: {ROBOT_TYPE} calibrates by writing its cameras' true "
                "intrinsics and poses there."
            )
        self.write_camera_calibration(self.config.camera_calibration_path)

    def configure(self) -> None:
        pass

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Start the first episode (so there is a state to observe) and, with ``calibrate``, write
        the calibration file when ``camera_calibration_path`` is set (``lerobot-calibrate``
        connects without and calls :meth:`calibrate`)."""
        self._run = datetime.datetime.now().isoformat(timespec="seconds")
        self.start_episode()
        if calibrate and self.config.camera_calibration_path is not None:
            self.write_camera_calibration(self.config.camera_calibration_path)
        live.register(self)  # findable by a teleoperator while connected
        self._connected = True

    def disconnect(self) -> None:
        """Report an episode in progress, free the renderers, leave the live registry. Also for a
        robot that was made but never connected (LeRobot closes sim robots so)."""
        if self._steps and not self._reported:
            self._report("interrupted")
        if self._renderers is not None:
            for renderer in self._renderers:
                renderer.close()
            self._renderers = None
        self._cached = None
        live.unregister(self)
        self._connected = False

    # ------------------------------------------------------------------ episodes

    def start_episode(self, seed: int | None = None) -> None:
        """Reset the scene for a new episode: of ``seed`` when given, else of the config's
        ``seed + episode_index`` (random when the config's seed is None). An episode in progress
        is reported as interrupted; one that took no action is not counted (its seed is reused)."""
        if self._steps:
            if not self._reported:
                self._report("interrupted")
            self.episode_index += 1
        if seed is None and self.config.seed is not None:
            seed = self.config.seed + self.episode_index
        self._seed = seed
        # The depth noise of this episode: from its seed (its own stream), random without one.
        self._depth_rng = np.random.default_rng(None if seed is None else [seed, DEPTH_NOISE_STREAM])
        self.sim.reset(scene_seed(seed))
        self.reset_count += 1
        self._steps, self._success, self._reported = 0, False, False
        self._cached = None
        self.latest = self._step_result()

    @property
    def episode_ended(self) -> bool:
        """Whether the episode has ended: the task succeeded or ``episode_length`` ticks passed."""
        return self._success or self._steps >= self.episode_length

    @property
    def episode_outcome(self) -> EpisodeOutcome:
        """The current episode so far (``end`` is ``interrupted`` while it runs)."""
        end = "success" if self._success else "time_limit" if self.episode_ended else "interrupted"
        return EpisodeOutcome(
            run=self._run,
            episode=self.episode_index,
            task=self.config.task,
            seed=self._seed,
            success=self._success,
            steps=self._steps,
            end=end,
        )

    def hold(self) -> None:
        """Nothing to do: the simulation advances only on ``send_action()``."""

    # ------------------------------------------------------------------ observe and act

    @check_if_not_connected
    def get_observation(self) -> dict:
        """The observation of the current tick (see the module docstring); rendered once per tick."""
        tick = (self.reset_count, self._steps)
        if self._cached is not None and self._cached[0] == tick:
            return dict(self._cached[1])
        observation: dict = dict(zip(EE_NAMES, self.sim.agent_pos().astype(float).tolist(), strict=True))
        frames = {}
        for renderer in self._ensure_renderers():
            frames |= renderer.render(self.sim.data)
        for key, camera in self.config.cameras.items():
            frame = frames[self.scene_cameras[key]]
            if camera.use_rgb:
                observation[key] = frame.rgb
            if camera.use_depth:
                depth = frame.depth
                if self.config.depth_noise != "none":
                    depth = add_depth_noise(depth, frame.K, self.config.depth_noise, self._depth_rng)
                observation[f"{key}_depth"] = depth_millimetres(depth)[..., None]  # (H, W, 1)
        self._cached = (tick, observation)
        return dict(observation)

    @check_if_not_connected
    def send_action(self, action: dict) -> dict:
        """Step the simulation by ``action`` ({name: float} for every name of ``action_features``)
        for one tick; ignored once the episode has ended. Returns the action as floats."""
        missing = [name for name in EE_NAMES if name not in action]
        unknown = sorted(set(action) - set(EE_NAMES))
        if missing or unknown:
            raise ValueError(
                f"{ROBOT_TYPE} takes exactly the actions {list(EE_NAMES)}; missing {missing}, unknown "
                f"{unknown}."
            )
        values = np.array([float(action[name]) for name in EE_NAMES], dtype=np.float64)
        if not np.isfinite(values).all():
            bad = [name for name, value in zip(EE_NAMES, values, strict=True) if not np.isfinite(value)]
            raise ValueError(f"{ROBOT_TYPE} got a non-finite action for {bad}: {values.tolist()}.")
        if not self.episode_ended:
            self.sim.step(values.reshape(EE_DIM))
            self._steps += 1
            self._success = self.sim.is_success()
            self.latest = self._step_result()
            if self.episode_ended:
                self._report("success" if self._success else "time_limit")
        return dict(zip(EE_NAMES, values.tolist(), strict=True))

    # ------------------------------------------------------------------ calibration

    def camera_calibration(self) -> Calibration:
        """The true intrinsics and world-frame poses (the frame of the actions) of the fixed
        cameras; the hand's moving camera has no fixed pose and is left out."""
        cameras = {}
        for key, camera in self.config.cameras.items():
            scene_camera = self.scene_cameras[key]
            if scene_camera in MOVING_CAMERAS:
                continue
            cam_id = self.sim.model.camera(scene_camera).id
            cameras[key] = CameraCalibration(
                width=camera.width,
                height=camera.height,
                intrinsics=camera_intrinsics(self.sim.model, cam_id, camera.height, camera.width),
                cam_to_frame=camera_extrinsics(self.sim.data, cam_id),
                depth_unit_m=1.0 / MM_PER_M,
            )
        if not cameras:
            raise ValueError(
                f"{ROBOT_TYPE} has no fixed camera to calibrate (moving: {list(MOVING_CAMERAS)})."
            )
        return Calibration(
            cameras=cameras,
            frame="base",
            method={
                "source": f"{ROBOT_TYPE} simulator ground truth (no estimation)",
                "task": self.config.task,
                "frame": "the scene's world frame, that of the robot's end-effector state and actions (the "
                "Panda's base at (0, 0, 0.75), axes aligned)",
                "left_out": sorted(k for k, v in self.scene_cameras.items() if v in MOVING_CAMERAS),
            },
        )

    def write_camera_calibration(self, path: Path) -> None:
        """Write :meth:`camera_calibration` to ``path`` (replacing the file: it is the ground truth)."""
        self.camera_calibration().save(path, overwrite=True)
        logger.info("%s wrote its cameras' true calibration to %s", ROBOT_TYPE, path)

    # ------------------------------------------------------------------ internals

    def _ensure_renderers(self) -> list:
        if self._renderers is None:
            by_size: dict[tuple[int, int], list[str]] = {}
            for key, camera in self.config.cameras.items():
                names = by_size.setdefault((camera.height, camera.width), [])
                if self.scene_cameras[key] not in names:
                    names.append(self.scene_cameras[key])
            self._renderers = [
                MultiCameraRenderer(self.sim.model, names, height, width, rgb=True)
                for (height, width), names in by_size.items()
            ]
        return self._renderers

    def _step_result(self) -> StepResult:
        state = self.sim.agent_pos()[None].astype(np.float32)
        return StepResult(
            obs={OBS_STATE: state},
            task=(self.task_description,),
            reward=np.array([float(self._success)], dtype=np.float32),
            terminated=np.array([self._success]),
            truncated=np.array([not self._success and self._steps >= self.episode_length]),
            is_success=np.array([self._success]),
            elapsed_steps=np.array([self._steps], dtype=np.int64),
        )

    def _report(self, end: str) -> None:
        self._reported = True
        outcome = dataclasses.replace(self.episode_outcome, end=end)
        logger.info(
            "%s %s episode %d (seed %s): %s after %d steps",
            ROBOT_TYPE,
            self.config.task,
            outcome.episode,
            outcome.seed,
            end,
            outcome.steps,
        )
        if self.config.outcomes_path is not None:
            append_outcome(self.config.outcomes_path, outcome)
