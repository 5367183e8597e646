"""``pfm-record``: record scripted-expert demos of a simulated task as a LeRobotDataset.

Example::

    pfm-record --task open_drawer --num-episodes 50 --root data/open_drawer
    pfm-record --task open_box --num-episodes 20 --root data/open_box --images front wrist
    pfm-record --suite metaworld --task assembly --num-episodes 10 --root data/assembly --images corner2

The cloud options default to the suite's own settings (the Panda's four cameras and 256 points;
DP3's ``corner2`` at 128 x 128 and 512 points for Meta-World).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lerobot_pointflowmatch.envs.cloud_settings import TABLE_CLEARANCE, add_cloud_arguments, cloud_from_args
from lerobot_pointflowmatch.envs.suites import SUITES
from lerobot_pointflowmatch.errors import ConfigError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Tasks:\n" + "\n".join(f"  {name}: {', '.join(s.tasks)}" for name, s in SUITES.items()),
    )
    parser.add_argument("--suite", default="panda", choices=sorted(SUITES), help="default panda")
    parser.add_argument("--task", required=True, help="a task of the suite (see below)")
    parser.add_argument("--num-episodes", type=int, required=True, help="successful episodes to keep")
    parser.add_argument("--root", type=Path, required=True, help="dataset folder to create")
    parser.add_argument("--repo-id", default=None, help="dataset id (default local/pfm_<task>)")
    parser.add_argument("--seed", type=int, default=0, help="attempt i uses seed + i")
    add_cloud_arguments(
        parser, {name: suite.cloud_type for name, suite in SUITES.items()}
    )  # --cameras, --num-points (--points), --voxel-size, --sampling, ...
    parser.add_argument(
        "--camera-size",
        type=int,
        nargs=2,
        default=None,
        metavar=("H", "W"),
        help="--camera-height H --camera-width W",
    )
    parser.add_argument(
        "--keep-table",
        action="store_true",
        help=f"keep the table top in the cloud, --table-clearance none (default: points within "
        f"{TABLE_CLEARANCE * 1000:g} mm of it are dropped)",
    )
    parser.add_argument("--images", nargs="*", default=(), metavar="CAMERA", help="also store RGB images")
    parser.add_argument("--image-size", type=int, nargs=2, default=(128, 128), metavar=("H", "W"))
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --root")
    return parser


def env_kwargs(args: argparse.Namespace) -> dict:
    """The arguments of the suite's env that ``args`` (from :func:`build_parser`) record with:
    their :class:`CloudSettings` (unset fields: the suite's defaults) and the images."""
    overrides = {}
    if args.camera_size is not None:
        overrides["camera_height"], overrides["camera_width"] = args.camera_size
    if args.keep_table:
        overrides["table_clearance"] = None
    return {
        "cloud": cloud_from_args(args, SUITES[args.suite].cloud_type, **overrides),
        "image_cameras": tuple(args.images),
        "image_size": tuple(args.image_size),
    }


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.task = SUITES[args.suite].check_task(args.task)  # names the suite's tasks
        kwargs = env_kwargs(args)
    except (ValueError, ConfigError) as error:  # the suite names its tasks, CloudSettings the bad field
        parser.error(str(error))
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
            kwargs,
            overwrite=args.overwrite,
            suite=args.suite,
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
