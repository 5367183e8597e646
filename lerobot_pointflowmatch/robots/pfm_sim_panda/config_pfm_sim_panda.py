"""Configs of the simulated Panda robot (``--robot.type=pfm_sim_panda``) and of its cameras
(``{type: pfm_sim_camera, ...}``), registered with LeRobot when the plugin is imported.

Cheap to import (no MuJoCo): the robot itself is in
:mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.pfm_sim_panda`, which LeRobot's
``make_robot_from_config`` finds from this module's name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot.cameras.configs import CameraConfig
from lerobot.robots.config import RobotConfig

from lerobot_pointflowmatch.envs.cloud_settings import DEFAULT_CAMERAS
from lerobot_pointflowmatch.envs.depth_noise import LEVELS as DEPTH_NOISE_LEVELS
from lerobot_pointflowmatch.envs.panda.tasks import check_task
from lerobot_pointflowmatch.errors import ConfigError

ROBOT_TYPE = "pfm_sim_panda"
CAMERA_TYPE = "pfm_sim_camera"
# The cameras of the Panda scene (envs/panda/scene.py default_cameras, then the hand's camera);
# tests/robots checks this list against the compiled scene.
SCENE_CAMERAS = ("front", "left_shoulder", "right_shoulder", "overhead", "overview", "wrist")
DEFAULT_CAMERA_SIZE = 128  # pixels: four cameras of RGB + depth render at > 10 Hz on a 2-core CPU


@CameraConfig.register_subclass(CAMERA_TYPE)
@dataclass
class PfmSimCameraConfig(CameraConfig):
    """One camera of the simulated Panda, configured as a RealSense is (``intelrealsense``), so
    that a robot's ``--robot.cameras`` entry swaps between the two.

    Every control tick it gives, like LeRobot's RealSense driver, an RGB image (H, W, 3) uint8
    under the camera's name and, with ``use_depth``, a depth image (H, W, 1) uint16 in
    millimetres (0: no return) under ``<name>_depth``. No intrinsics and no pose come with the
    images: the robot's calibration file holds them (``--robot.camera_calibration_path``).

    Attributes:
        scene_camera: which camera of the Panda scene renders (``front``, ``left_shoulder``,
            ``right_shoulder``, ``overhead``, ``overview`` or the hand's ``wrist``). None: the
            camera's key in ``--robot.cameras``.
        use_rgb, use_depth: the streams to give (at least one).
        width, height: image size in pixels (the scene's fields of view are vertical: a wider
            image sees more to the sides).
        fps: frames per second. The simulated cameras render once per control tick, so None
            (the default) takes the robot's ``fps`` and any other value is refused.
    """

    scene_camera: str | None = None
    use_rgb: bool = True
    use_depth: bool = False
    width: int | None = DEFAULT_CAMERA_SIZE
    height: int | None = DEFAULT_CAMERA_SIZE

    def __post_init__(self) -> None:
        if not (self.use_rgb or self.use_depth):
            raise ConfigError("A pfm_sim_camera needs at least one of use_rgb and use_depth.")
        if self.scene_camera is not None and self.scene_camera not in SCENE_CAMERAS:
            raise ConfigError(
                f"scene_camera {self.scene_camera!r} is not a camera of the Panda scene; choose one of "
                f"{list(SCENE_CAMERAS)}."
            )
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value > 0):
                raise ConfigError(
                    f"A pfm_sim_camera's {name} must be a positive number of pixels, got {value!r}."
                )


def default_cameras() -> dict[str, CameraConfig]:
    """The scene's four point-cloud cameras (the env's default cloud cameras), RGB and depth,
    128 x 128."""
    return {name: PfmSimCameraConfig(use_depth=True) for name in DEFAULT_CAMERAS}


@RobotConfig.register_subclass(ROBOT_TYPE)
@dataclass
class PfmSimPandaConfig(RobotConfig):
    """The simulated Franka Panda of this plugin, driven by LeRobot's robot CLIs like hardware.

    See :mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.pfm_sim_panda` for what it observes
    and does, and for its episodes.

    Attributes:
        task: the Panda task (``open_drawer``, ``unplug_charger``, ``close_door``, ``open_box``).
        fps: control ticks per second (the simulator's action rate); LeRobot's ``--dataset.fps``
            / ``--fps`` must equal it.
        cameras: {name: camera}; each a :class:`PfmSimCameraConfig` (a real robot's would be
            ``{type: intelrealsense, ...}``). Default: front, left_shoulder, right_shoulder and
            overhead with RGB and depth at 128 x 128.
        episode_length: an episode's time limit in control ticks; None: the task's own.
        seed: the seed of the first episode; episode k (counted from 0, only episodes that
            received an action count) has seed ``seed + k`` and shows the scene that
            ``PandaPointCloudEnv.reset(seed=seed + k)`` shows. None: random scenes.
        outcomes_path: a JSON-lines file that gets one line per finished episode (its seed,
            success, steps and how it ended); appended to, each run tagged.
        camera_calibration_path: where ``connect()`` (and ``lerobot-calibrate``) write the cameras'
            true intrinsics and poses, a calibration file of
            :mod:`~lerobot_pointflowmatch.calibration.calibration_file`. None: not written.
        depth_noise: what every camera's depth looks like: ``none`` (exact, the default) or the
            RealSense D4xx-class noise levels ``low``, ``medium``, ``high`` of
            :mod:`~lerobot_pointflowmatch.envs.depth_noise` (z^2 error, holes, stereo shadow,
            flying pixels), applied before the conversion to uint16 millimetres. Episode ``k``'s
            noise is drawn from a generator seeded with its seed (``seed + k``): the same seed
            gives the same noisy images; a None seed, random noise.

    An invalid setting raises :class:`~lerobot_pointflowmatch.errors.ConfigError` while LeRobot
    parses the command line, naming the field and the fix.
    """

    task: str = "open_drawer"
    fps: int = 10
    cameras: dict[str, CameraConfig] = field(default_factory=default_cameras)
    episode_length: int | None = None
    seed: int | None = 0
    outcomes_path: Path | None = None
    camera_calibration_path: Path | None = None
    depth_noise: str = "none"

    def __post_init__(self) -> None:
        try:
            check_task(self.task)
        except ValueError as error:  # an unknown task, naming the known ones
            raise ConfigError(str(error)) from error
        if isinstance(self.fps, bool) or not isinstance(self.fps, int) or self.fps < 1:
            raise ConfigError(
                f"fps must be a positive whole number of control ticks per second, got {self.fps!r}."
            )
        if self.depth_noise not in DEPTH_NOISE_LEVELS:
            raise ConfigError(
                f"depth_noise {self.depth_noise!r} is not a depth noise level; choose one of "
                f"{list(DEPTH_NOISE_LEVELS)}."
            )
        if self.episode_length is not None and self.episode_length < 1:
            raise ConfigError(
                f"episode_length must be >= 1 control tick (or null: the task's), got {self.episode_length}."
            )
        for key, camera in self.cameras.items():
            if not isinstance(camera, PfmSimCameraConfig):
                raise ConfigError(
                    f"camera '{key}' is of type {getattr(camera, 'type', type(camera).__name__)!r}; the "
                    f"simulated Panda renders its own cameras: give it {{type: {CAMERA_TYPE}, ...}} (a real "
                    "robot takes the intelrealsense entry)."
                )
            scene_camera = camera.scene_camera or key
            if scene_camera not in SCENE_CAMERAS:
                raise ConfigError(
                    f"camera '{key}' names no camera of the Panda scene; call it one of "
                    f"{list(SCENE_CAMERAS)} or set its scene_camera."
                )
            if camera.fps is None:
                camera.fps = self.fps
            elif camera.fps != self.fps:
                raise ConfigError(
                    f"camera '{key}' has fps {camera.fps} but the robot runs at {self.fps}: the simulated "
                    "cameras render once per control tick; leave their fps unset."
                )
        depth_keys = [f"{key}_depth" for key, c in self.cameras.items() if c.use_depth]
        clashes = sorted(set(depth_keys) & set(self.cameras))
        if clashes:
            raise ConfigError(f"camera names {clashes} clash with another camera's depth image: rename them.")
        super().__post_init__()

    @property
    def env(self):
        """What LeRobot's sim-robot code paths read as the robot's env: the env processors that
        ``lerobot-rollout`` runs before the policy's pre-processor (see
        :mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.lerobot_sim`). Not a LeRobot env:
        nothing builds one from it."""
        from lerobot_pointflowmatch.robots.pfm_sim_panda.lerobot_sim import RobotEnvView

        return RobotEnvView(
            task=self.task,
            fps=self.fps,
            depth_keys=tuple(
                f"observation.images.{key}_depth" for key, c in self.cameras.items() if c.use_depth
            ),
        )
