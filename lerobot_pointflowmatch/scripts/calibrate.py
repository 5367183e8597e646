"""``pfm-calibrate``: each fixed depth camera's pose in the robot's base frame (the calibration file).

Modes (one per call)::

    pfm-calibrate --print-board board.png --dpi 300          # the board to print (then measure a square)
    pfm-calibrate --views capture/ --output calibration.json # from captured views (protocol below)
    pfm-calibrate --sim --output calibration.json            # end to end on the simulated Panda
    pfm-calibrate --camera-frame cameras.json --camera front --output calibration.json

``--views``: eye-to-hand calibration from a capture folder: ``cameras.json`` (each camera's colour
stream intrinsics, and for a camera whose depth is not aligned to colour the depth stream's
intrinsics and the factory ``depth_to_color`` extrinsic), an optional ``board.json``, and one
folder per arm pose with ``ee_pose.json`` (the end-effector pose in the base frame:
``{"ee_to_base": 4x4}`` or ``{"xyz": [3], "rot6d": [6]}``) and one image per camera,
``<camera>.png``. Capture protocol: mount the board rigidly on the gripper; move the arm to
8-15 poses where each camera sees the board, tilting it 20-40 degrees about different axes
between poses and spreading the poses over the working volume; at each pose, with the arm
still, record the end-effector pose and one colour image per camera. Details:
:mod:`lerobot_pointflowmatch.calibration.views`; the RealSense numbers:
:mod:`lerobot_pointflowmatch.calibration.streams`.

``--sim``: the same on the simulated Panda (a ChArUco plate on its hand, the views rendered),
and the result compared with the renderer's true camera poses (``--save-views`` keeps the
views as a capture folder). ``--camera-frame``: no extrinsics, one camera, the cloud in that
camera's own frame (the trade-off:
:func:`~lerobot_pointflowmatch.calibration.streams.camera_frame_calibration`).

The file (``--output``) is never overwritten unless ``--overwrite``; its ``method`` records the
views and residuals per camera. Use it with ``--policy.cloud.calibration=<file>``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lerobot_pointflowmatch.calibration.board import CharucoBoardSpec, write_board_png
from lerobot_pointflowmatch.calibration.calibration_file import Calibration
from lerobot_pointflowmatch.calibration.hand_eye import HandEyeError
from lerobot_pointflowmatch.calibration.streams import camera_frame_calibration, parse_camera_streams

BOARD_DEFAULTS = CharucoBoardSpec()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--sim", action="store_true", help="calibrate the simulated Panda's cameras")
    mode.add_argument("--views", type=Path, metavar="DIR", help="calibrate from a capture folder")
    mode.add_argument(
        "--camera-frame", type=Path, metavar="CAMERAS_JSON", help="no extrinsics: a frame 'camera' file"
    )
    mode.add_argument("--print-board", type=Path, metavar="PNG", help="write the board image to print")
    parser.add_argument("--output", type=Path, help="the calibration file to write (JSON)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --output")

    board = parser.add_argument_group("board (default: 5x7 squares of 40 mm, 30 mm markers, DICT_4X4_50)")
    board.add_argument("--board-squares", metavar="XxY", help="squares along the width x height, e.g. 5x7")
    board.add_argument("--board-square-mm", type=float, help="square side as printed and measured (mm)")
    board.add_argument("--board-marker-mm", type=float, help="marker side (mm; default 3/4 of the square)")
    board.add_argument("--board-dictionary", help="cv2.aruco dictionary name, e.g. DICT_4X4_50")
    board.add_argument("--dpi", type=float, default=300.0, help="--print-board resolution (default 300)")

    solve = parser.add_argument_group("solve")
    solve.add_argument("--cameras", nargs="+", help="cameras to calibrate (default: all)")
    solve.add_argument("--min-corners", type=int, default=8, help="corners a view needs (default 8)")
    solve.add_argument("--no-refine", action="store_true", help="closed form only (no joint refinement)")

    sim = parser.add_argument_group("--sim")
    sim.add_argument("--views-per-camera", type=int, default=10, help="arm poses per camera (default 10)")
    sim.add_argument(
        "--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"), help="colour render"
    )
    sim.add_argument(
        "--depth-size", type=int, nargs=2, metavar=("W", "H"), help="depth stream (default: --size)"
    )
    sim.add_argument("--noise-std", type=float, default=0.0, help="Gaussian pixel noise, grey levels")
    sim.add_argument("--blur-sigma", type=float, default=0.0, help="Gaussian blur before the noise, pixels")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument(
        "--base-frame",
        choices=("robot", "world"),
        default="world",
        help="world: the simulator's world frame, the simulated robot's end-effector frame (default); "
        "robot: the Panda's base body",
    )
    sim.add_argument(
        "--save-views", type=Path, metavar="DIR", help="also write the views as a capture folder"
    )

    frame = parser.add_argument_group("--camera-frame")
    frame.add_argument("--camera", help="the camera of CAMERAS_JSON to write (needed when it has several)")
    return parser


def board_from_args(args: argparse.Namespace, base: CharucoBoardSpec = BOARD_DEFAULTS) -> CharucoBoardSpec:
    """The board: ``base`` with the --board-* options that were given."""
    fields = base.to_dict()
    if args.board_squares:
        try:
            x, y = (int(v) for v in args.board_squares.lower().split("x"))
        except ValueError:
            raise SystemExit(f"--board-squares must look like 5x7, got {args.board_squares!r}") from None
        fields.update(squares_x=x, squares_y=y)
    if args.board_square_mm is not None:
        # The markers keep the base board's proportion unless given.
        fields["marker_length_m"] *= args.board_square_mm / 1000.0 / fields["square_length_m"]
        fields["square_length_m"] = args.board_square_mm / 1000.0
    if args.board_marker_mm is not None:
        fields["marker_length_m"] = args.board_marker_mm / 1000.0
    if args.board_dictionary:
        fields["dictionary"] = args.board_dictionary
    try:
        return CharucoBoardSpec(**fields)
    except ValueError as error:
        raise SystemExit(f"board: {error}") from None


def _board_options_given(args: argparse.Namespace) -> bool:
    return any(
        v is not None
        for v in (args.board_squares, args.board_square_mm, args.board_marker_mm, args.board_dictionary)
    )


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    if args.print_board is not None:
        board = board_from_args(args)
        try:
            path = write_board_png(board, args.print_board, dpi=args.dpi)
        except ValueError as error:
            raise SystemExit(str(error)) from None
        width, height = board.size_m
        print(
            f"wrote {path}: {_describe(board)} ({width * 1000:g} x {height * 1000:g} mm) at "
            f"{args.dpi:g} DPI. Print at 100 % (no fit to page), then measure a square and pass "
            "--board-square-mm if it differs."
        )
        return
    if args.output is None:
        raise SystemExit("--output (the calibration file to write) is required")
    if args.output.exists() and not args.overwrite:
        raise SystemExit(f"{args.output} exists; pass --overwrite (or another --output) to replace it.")

    if args.camera_frame is not None:
        calibration = _camera_frame(args)
    elif args.sim:
        calibration = _sim(args)
    else:
        calibration = _views(args)
    calibration.save(args.output, overwrite=args.overwrite)
    print(f"wrote {args.output} (frame '{calibration.frame}', cameras {', '.join(calibration.cameras)})")


def _camera_frame(args: argparse.Namespace) -> Calibration:
    try:
        raw = json.loads(args.camera_frame.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SystemExit(f"cannot read {args.camera_frame}: {error}") from None
    if not isinstance(raw, dict) or not raw:
        raise SystemExit(f"{args.camera_frame} must map camera names to their streams (see --views)")
    name = args.camera
    if name is None:
        if len(raw) != 1:
            raise SystemExit(f"{args.camera_frame} has cameras {sorted(raw)}: pick one with --camera")
        (name,) = raw
    if name not in raw:
        raise SystemExit(f"camera {name!r} is not in {args.camera_frame} ({sorted(raw)})")
    try:
        streams = parse_camera_streams(raw[name], f"{args.camera_frame}: '{name}'")
    except ValueError as error:
        raise SystemExit(str(error)) from None
    calibration = camera_frame_calibration({name: streams}, note=f"intrinsics from {args.camera_frame}")
    print(
        f"camera frame for '{name}': the cloud and the crop box are in this camera's frame (x right, y down, "
        "z forward); a camera that is moved or bumped silently breaks a policy trained this way."
    )
    return calibration


def _views(args: argparse.Namespace) -> Calibration:
    from lerobot_pointflowmatch.calibration.views import calibrate_views, read_capture

    try:
        capture = read_capture(args.views)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    if capture.board is not None and _board_options_given(args):
        raise SystemExit(f"{args.views} has board.json: drop the --board-* options (or the file)")
    board = capture.board or board_from_args(args)
    cameras = _select(capture.cameras, args.cameras)
    print(f"{len(capture.views)} views of {', '.join(cameras)} from {args.views}; board {_describe(board)}")
    try:
        outcome = calibrate_views(
            board,
            cameras,
            capture.views,
            min_corners=args.min_corners,
            refine=not args.no_refine,
            source=str(args.views),
        )
    except HandEyeError as error:
        raise SystemExit(f"calibration failed: {error}") from None
    _print_table(outcome)
    return outcome.calibration


def _sim(args: argparse.Namespace) -> Calibration:
    from lerobot_pointflowmatch.calibration.sim import (
        CAMERAS,
        SimCalibrationConfig,
        capture_sim_views,
        truth_errors,
    )
    from lerobot_pointflowmatch.calibration.views import calibrate_views, write_capture

    board = board_from_args(args)
    config = SimCalibrationConfig(
        cameras=tuple(args.cameras or CAMERAS),
        views_per_camera=args.views_per_camera,
        width=args.size[0],
        height=args.size[1],
        depth_size=tuple(args.depth_size) if args.depth_size else None,
        noise_std=args.noise_std,
        blur_sigma=args.blur_sigma,
        seed=args.seed,
        board=board,
        base_frame=args.base_frame,
    )
    try:
        capture = capture_sim_views(config)
    except (ValueError, RuntimeError) as error:
        raise SystemExit(f"simulated capture failed: {error}") from None
    print(
        f"simulated {len(capture.views)} views ({config.width}x{config.height}, noise {config.noise_std:g}, "
        f"blur {config.blur_sigma:g} px; poses drawn per camera: {capture.attempts})"
    )
    if args.save_views is not None:
        try:
            write_capture(args.save_views, capture.cameras, capture.views, board, overwrite=args.overwrite)
        except FileExistsError as error:
            raise SystemExit(str(error)) from None
        print(f"views saved to {args.save_views} (replay: pfm-calibrate --views {args.save_views})")
    outcome = calibrate_views(
        board,
        capture.cameras,
        capture.views,
        min_corners=args.min_corners,
        refine=not args.no_refine,
        source=f"simulated Panda (seed {config.seed}, base frame '{config.base_frame}')",
    )
    errors = truth_errors(outcome, capture)
    _print_table(outcome, errors)
    method = dict(outcome.calibration.method)
    method["sim"] = {
        "base_frame": config.base_frame,
        "size": [config.width, config.height],
        "noise_std": config.noise_std,
        "blur_sigma": config.blur_sigma,
        "seed": config.seed,
        "error_vs_truth": {
            name: {"translation_mm": round(mm, 4), "rotation_deg": round(deg, 5)}
            for name, (mm, deg) in errors.items()
        },
    }
    return Calibration(outcome.calibration.cameras, outcome.calibration.frame, method)


def _select(cameras: dict, names: list[str] | None) -> dict:
    if not names:
        return cameras
    unknown = [n for n in names if n not in cameras]
    if unknown:
        raise SystemExit(f"--cameras {unknown} not in cameras.json ({sorted(cameras)})")
    return {n: cameras[n] for n in names}


def _describe(board: CharucoBoardSpec) -> str:
    return (
        f"{board.squares_x}x{board.squares_y} squares of {board.square_length_m * 1000:g} mm, "
        f"markers {board.marker_length_m * 1000:g} mm, {board.dictionary}"
    )


def _print_table(outcome, errors: dict[str, tuple[float, float]] | None = None) -> None:
    header = (
        f"{'camera':<16} {'views':>5} {'reproj px':>9} {'resid mm rms/max':>17} {'resid deg rms/max':>18}"
    )
    if errors is not None:
        header += f" {'err mm':>7} {'err deg':>8}"
    print(header)
    for name, result in outcome.results.items():
        summary = result.summary()
        t, r = summary["residual_translation_mm"], summary["residual_rotation_deg"]
        line = (
            f"{name:<16} {result.num_views:>5} {result.reprojection_rms_px:>9.3f} "
            f"{t['rms']:>8.2f}/{t['max']:<8.2f} {r['rms']:>9.3f}/{r['max']:<8.3f}"
        )
        if errors is not None:
            line += f" {errors[name][0]:>7.2f} {errors[name][1]:>8.3f}"
        if outcome.missed.get(name):
            line += f"  (board not found in {len(outcome.missed[name])} views)"
        print(line)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
