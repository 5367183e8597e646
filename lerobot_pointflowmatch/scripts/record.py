"""``pfm-record``: record scripted-expert demos of a simulated Panda task as a LeRobotDataset.

Example::

    pfm-record --task open_drawer --num-episodes 50 --root data/open_drawer
    pfm-record --task open_box --num-episodes 20 --root data/open_box --images front wrist
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_pointflowmatch.envs.tasks import TABLE_CLEARANCE, TASKS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True, choices=sorted(TASKS))
    parser.add_argument("--num-episodes", type=int, required=True, help="successful episodes to keep")
    parser.add_argument("--root", type=Path, required=True, help="dataset folder to create")
    parser.add_argument("--repo-id", default=None, help="dataset id (default local/pfm_<task>)")
    parser.add_argument("--seed", type=int, default=0, help="attempt i uses seed + i")
    parser.add_argument("--cameras", nargs="+", default=None, help="cameras whose depth forms the cloud")
    parser.add_argument("--camera-size", type=int, nargs=2, default=(128, 128), metavar=("H", "W"))
    parser.add_argument("--points", type=int, default=1024, help="points per cloud")
    parser.add_argument("--voxel-size", type=float, default=None, help="metres; default: no voxel grid")
    parser.add_argument(
        "--keep-table",
        action="store_true",
        help=f"keep the table top in the cloud (default: points within {TABLE_CLEARANCE * 1000:g} mm of "
        "it are dropped; evaluate with --env.table_clearance=null then)",
    )
    parser.add_argument(
        "--sampling", choices=("random", "fps"), default="random", help="how the cloud is cut to --points"
    )
    parser.add_argument("--color", action="store_true", help="store xyz + rgb per point")
    parser.add_argument("--images", nargs="*", default=(), metavar="CAMERA", help="also store RGB images")
    parser.add_argument("--image-size", type=int, nargs=2, default=(128, 128), metavar=("H", "W"))
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --root")
    return parser


def env_kwargs(args: argparse.Namespace) -> dict:
    """The :class:`PandaPointCloudEnv` arguments that ``args`` (from :func:`build_parser`) record with."""
    from lerobot_pointflowmatch.envs.panda_env import DEFAULT_CAMERAS

    return {
        "cameras": tuple(args.cameras or DEFAULT_CAMERAS),
        "camera_size": tuple(args.camera_size),
        "num_points": args.points,
        "voxel_size": args.voxel_size,
        "table_clearance": None if args.keep_table else TABLE_CLEARANCE,
        "use_color": args.color,
        "sampling": args.sampling,
        "image_cameras": tuple(args.images),
        "image_size": tuple(args.image_size),
    }


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    import datasets

    from lerobot_pointflowmatch.data.record import record_dataset
    from lerobot_pointflowmatch.data.recording_settings import eval_env_flags, read_recording_settings

    datasets.disable_progress_bars()  # one "Map" bar per saved episode drowns the output
    try:
        summary = record_dataset(
            args.root,
            args.task,
            args.num_episodes,
            args.repo_id,
            args.seed,
            env_kwargs(args),
            overwrite=args.overwrite,
        )
    except FileExistsError as error:  # the recorder refuses before touching anything
        raise SystemExit(str(error)) from None
    print(summary)
    # The evaluation env must make its clouds as these were made (recording_settings.py).
    flags = eval_env_flags(read_recording_settings(args.root)["env"])
    print("evaluate a policy trained on it with the same clouds:")
    print("  lerobot-eval --policy.path=<checkpoint> " + " ".join(flags))


if __name__ == "__main__":
    main()
