"""Camera calibration on the simulated Panda, checked against the renderer's true camera poses.

The scene gets a ChArUco board on the hand (``SceneConfig.calibration_board``, its texture the
board image that ``cv2.aruco`` draws). For each camera, the arm is put by IK at
``views_per_camera`` poses that show the board to that camera (centred on the camera's optical
axis ``board_distance_m`` from the camera, facing the camera, then tilted up to ``max_tilt_deg``
about a random in-plane axis, turned up to ``max_spin_deg`` about its normal and moved up to
``spread_m``); a pose whose IK does not converge, that puts the board into the table, or whose
render shows fewer than ``min_corners`` corners is drawn again. The colour image is rendered
(optionally blurred and noised, as a real camera's), and the views go through the same
calibration as captured ones (:func:`~.views.calibrate_views`).

Frames: the robot's base frame is the Panda's base body (``link0``: the table top under the
robot, x forward, z up; or the simulator's world frame, ``base_frame="world"``), the end
effector is the TCP site; the true ``cam_to_base`` is the renderer's ``T_world_cam`` brought
into the base frame, the true ``board_to_ee`` the hand's ``calibration_board`` site in the TCP
frame.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import mujoco
import numpy as np

from lerobot_pointflowmatch.calibration.board import CharucoBoardSpec, detect_board, make_detector
from lerobot_pointflowmatch.calibration.poses import invert, make_pose, pose_error
from lerobot_pointflowmatch.calibration.streams import CameraStreams, StreamIntrinsics
from lerobot_pointflowmatch.calibration.views import CalibrationOutcome, View
from lerobot_pointflowmatch.envs.panda.ik import DampedLeastSquaresIK
from lerobot_pointflowmatch.envs.panda.scene import (
    BOARD_SITE,
    HOME_Q,
    HandBoard,
    PandaHandles,
    PandaScene,
    SceneConfig,
)
from lerobot_pointflowmatch.envs.rendering import MultiCameraRenderer, camera_extrinsics, camera_intrinsics

CAMERAS = ("front", "left_shoulder", "right_shoulder", "overhead")


@dataclass(frozen=True)
class SimCalibrationConfig:
    """The simulated calibration run.

    Attributes:
        cameras: the scene's fixed cameras to calibrate.
        views_per_camera: arm poses aimed at each camera (>= 3; 8-12 advised).
        width / height: colour render size (pixels), the image the board is detected in.
        depth_size: (width, height) of the depth stream in the file; None: the colour size.
        noise_std: Gaussian pixel noise (grey levels, 0-255) added to the colour images.
        blur_sigma: Gaussian blur (pixels) applied before the noise; 0 = none.
        seed: draws the poses and the noise.
        board: the board mounted on the hand (its texture is drawn by ``cv2.aruco``).
        min_corners: corners a view must show to be kept (of ``board.num_corners``).
        board_distance_m: distance from the camera of the board centre's nominal point, on the
            camera's optical axis (the nearer, the larger the markers in the image).
        max_tilt_deg / max_spin_deg / spread_m: the pose diversity (see the module docstring).
        base_frame: ``"world"``: the simulator's world frame, the one the simulated robot
            (``--robot.type=pfm_sim_panda``) reports its end effector in and the Panda env's
            clouds and actions use (the Panda's base body raised to the table top);
            ``"robot"``: the Panda's base body, what a real arm's driver reports poses in.
    """

    cameras: tuple[str, ...] = CAMERAS
    views_per_camera: int = 10
    width: int = 640
    height: int = 480
    depth_size: tuple[int, int] | None = None
    noise_std: float = 0.0
    blur_sigma: float = 0.0
    seed: int = 0
    board: CharucoBoardSpec = field(default_factory=CharucoBoardSpec)
    min_corners: int = 12
    board_distance_m: float = 0.7
    max_tilt_deg: float = 35.0
    max_spin_deg: float = 40.0
    spread_m: tuple[float, float, float] = (0.08, 0.08, 0.06)
    base_frame: str = "world"


@dataclass(frozen=True)
class SimCapture:
    """What the simulated robot captured, and the truth to check a calibration against.

    Attributes:
        cameras: each camera's streams (renderer intrinsics; depth aligned to colour).
        views: the views, named ``{camera}_{k:02d}``, each with the image of the camera it was aimed at.
        true_cam_to_base: (4, 4) per camera, the renderer's pose in the base frame.
        true_board_to_ee: (4, 4) the board frame in the TCP frame.
        base_to_world: (4, 4) the base frame (``SimCalibrationConfig.base_frame``) in the
            simulator's world frame.
        attempts: poses drawn per camera (kept + rejected).
    """

    cameras: dict[str, CameraStreams]
    views: list[View]
    true_cam_to_base: dict[str, np.ndarray]
    true_board_to_ee: np.ndarray
    base_to_world: np.ndarray
    attempts: dict[str, int]


def build_board_scene(board: CharucoBoardSpec, scene_config: SceneConfig | None = None):
    """The Panda scene with ``board`` on the hand: (scene, compiled model).

    The texture is the board's image (100 px per square) in a temporary PNG, read at compile time.
    """
    base = scene_config or SceneConfig()
    with tempfile.TemporaryDirectory(prefix="pfm_board_") as tmp:
        texture = Path(tmp) / "charuco.png"
        cv2.imwrite(str(texture), board.image(pixels_per_square=100))
        config = replace(base, calibration_board=HandBoard(str(texture), size=board.size_m))
        scene = PandaScene(config)
        model = scene.compile()
    return scene, model


def capture_sim_views(config: SimCalibrationConfig | None = None) -> SimCapture:
    """Render the views of :class:`SimCalibrationConfig` (module docstring)."""
    config = config or SimCalibrationConfig()
    if config.views_per_camera < 3:
        raise ValueError(f"views_per_camera must be >= 3, got {config.views_per_camera}")
    scene, model = build_board_scene(config.board)
    unknown = [c for c in config.cameras if c not in scene.camera_names or c == scene.names.wrist_camera]
    if unknown or not config.cameras:
        fixed = [c.name for c in scene.config.cameras]
        raise ValueError(
            f"cameras must be fixed cameras of the scene {fixed}, got unknown {unknown or '(none)'}"
        )
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    handles = PandaHandles.from_model(model, scene.names)
    base_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, scene.names.base_body)
    base_to_world = make_pose(data.xmat[base_id].reshape(3, 3), data.xpos[base_id])
    table_z = base_to_world[2, 3]  # the robot stands on the table top
    if config.base_frame == "world":
        base_to_world = np.eye(4)
    elif config.base_frame != "robot":
        raise ValueError(f"base_frame must be 'robot' or 'world', got {config.base_frame!r}")
    world_to_base = invert(base_to_world)
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, scene.names.prefix + BOARD_SITE)
    board_to_ee = invert(_site_pose(data, handles.tcp_site)) @ _site_pose(data, site_id)
    # The IK must reach the commanded orientation itself, not its half turn about the approach
    # axis (which the Panda's IK may pick for grasping): that would show the board's back.
    ik = DampedLeastSquaresIK(model, handles, use_symmetry=False, max_iters=200)
    rng = np.random.default_rng(config.seed)
    width_d, height_d = config.depth_size or (config.width, config.height)
    renderer = MultiCameraRenderer(model, config.cameras, config.height, config.width)
    detector = make_detector(config.board)
    cameras, views, truth, attempts = {}, [], {}, {}
    corners_local = _board_outline(config.board)
    try:
        for camera in config.cameras:
            cam_id = model.camera(camera).id
            color = StreamIntrinsics(config.width, config.height, renderer.intrinsics[camera])
            depth = None
            if (width_d, height_d) != (config.width, config.height):
                depth = StreamIntrinsics(
                    width_d, height_d, camera_intrinsics(model, cam_id, height_d, width_d)
                )
            cameras[camera] = CameraStreams(color, depth)
            cam_to_base = world_to_base @ camera_extrinsics(data, cam_id)
            truth[camera] = cam_to_base
            kept, tries = 0, 0
            while kept < config.views_per_camera:
                tries += 1
                if tries > 20 * config.views_per_camera:
                    raise RuntimeError(
                        f"camera {camera}: only {kept} of {config.views_per_camera} board poses were "
                        f"reachable and visible in {tries - 1} tries; lower views_per_camera, max_tilt_deg "
                        "or spread_m"
                    )
                board_to_base = _draw_board_pose(cam_to_base, board_to_ee, config, rng)
                ee_target = base_to_world @ board_to_base @ invert(board_to_ee)  # TCP target, world
                q = _reach(ik, ee_target, handles.arm_q(data))
                if q is None:
                    continue
                data.qpos[handles.arm_qpos] = q
                mujoco.mj_forward(model, data)
                ee_to_world = _site_pose(data, handles.tcp_site)
                outline = (base_to_world @ board_to_base @ corners_local)[2]  # plate corners' heights
                if outline.min() < table_z + 0.02:
                    continue
                rgb = _camera_image(renderer.render(data, [camera])[camera].rgb, config, rng)
                detection = detect_board(
                    rgb, config.board, color.intrinsics, min_corners=config.min_corners, detector=detector
                )
                if detection is None:
                    continue
                views.append(View(f"{camera}_{kept:02d}", world_to_base @ ee_to_world, {camera: rgb}))
                kept += 1
            attempts[camera] = tries
    finally:
        renderer.close()
    return SimCapture(cameras, views, truth, board_to_ee, base_to_world, attempts)


def _reach(ik: DampedLeastSquaresIK, ee_to_world: np.ndarray, q_now: np.ndarray) -> np.ndarray | None:
    """Joint angles putting the TCP at ``ee_to_world`` (warm start: now, then home), or None."""
    for q_init in (q_now, HOME_Q):
        q = ik.solve(ee_to_world[:3, 3], ee_to_world[:3, :3], q_init=q_init)
        result = ik.last_result
        if result is not None and result.pos_error < 1e-4 and result.rot_error < 1e-3:
            return q
    return None


def _site_pose(data: mujoco.MjData, site_id: int) -> np.ndarray:
    return make_pose(data.site_xmat[site_id].reshape(3, 3), data.site_xpos[site_id])


def _board_outline(board: CharucoBoardSpec) -> np.ndarray:
    """(4, 4) homogeneous columns: the board face's four corners in the board frame."""
    width, height = board.size_m
    return np.array([[0, width, width, 0], [0, 0, height, height], [0, 0, 0, 0], [1, 1, 1, 1]], dtype=float)


def _draw_board_pose(
    cam_to_base: np.ndarray, board_to_ee: np.ndarray, config: SimCalibrationConfig, rng: np.random.Generator
) -> np.ndarray:
    """A random ``board_to_base`` facing the camera (module docstring)."""
    width, height = config.board.size_m
    cam_pos, axis = cam_to_base[:3, 3], cam_to_base[:3, 2]
    nominal = cam_pos + axis * config.board_distance_m
    centre = nominal + rng.uniform(-1.0, 1.0, 3) * np.asarray(config.spread_m)
    z = centre - cam_pos  # board z (into the board) points away from the camera
    z /= np.linalg.norm(z)
    # Spin about z so that the hand's approach axis points as far down as it can (else forward).
    approach_in_board = board_to_ee[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    preferred = np.array([0.0, 0.0, -1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x0 = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x0 /= np.linalg.norm(x0)
    rotation = np.stack([x0, np.cross(z, x0), z], axis=1)
    local = rotation.T @ preferred
    if np.linalg.norm(approach_in_board[:2]) > 1e-6:
        spin = math.atan2(local[1], local[0]) - math.atan2(approach_in_board[1], approach_in_board[0])
        rotation = rotation @ _rot_z(spin)
    tilt_axis = rotation @ np.array([*_unit_circle(rng), 0.0])
    tilt = math.radians(config.max_tilt_deg) * math.sqrt(rng.uniform())
    spin = math.radians(config.max_spin_deg) * rng.uniform(-1.0, 1.0)
    rotation = cv2.Rodrigues(tilt_axis * tilt)[0] @ rotation @ _rot_z(spin)
    half = np.array([width / 2, height / 2, 0.0])
    return make_pose(rotation, centre - rotation @ half)


def _unit_circle(rng: np.random.Generator) -> np.ndarray:
    angle = rng.uniform(0.0, 2 * math.pi)
    return np.array([math.cos(angle), math.sin(angle)])


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _camera_image(rgb: np.ndarray, config: SimCalibrationConfig, rng: np.random.Generator) -> np.ndarray:
    """The render as a camera would deliver it: blurred by ``blur_sigma``, then ``noise_std`` noise."""
    image = rgb.astype(np.float32)
    if config.blur_sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), config.blur_sigma)
    if config.noise_std > 0:
        image = image + rng.normal(0.0, config.noise_std, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def truth_errors(outcome: CalibrationOutcome, capture: SimCapture) -> dict[str, tuple[float, float]]:
    """Per camera: (translation error in mm, rotation error in deg) of the calibrated depth pose
    against the renderer's true pose (depth and colour are one camera in the simulator)."""
    return {
        name: pose_error(camera.cam_to_frame, capture.true_cam_to_base[name])
        for name, camera in outcome.calibration.cameras.items()
    }
