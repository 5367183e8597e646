"""``pfm-synthetic``: record the synthetic reaching task as a LeRobotDataset v3.

Example::

    pfm-synthetic --root data/pfm_synthetic_reach --num-episodes 40 --points 256
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from lerobot_pointflowmatch.data.record import folder_size_mb
from lerobot_pointflowmatch.data.synthetic import write_synthetic_dataset


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True, help="dataset folder to create")
    parser.add_argument("--repo-id", default="local/pfm_synthetic_reach", help="dataset repo id")
    parser.add_argument("--num-episodes", type=int, default=40)
    parser.add_argument("--points", type=int, default=256, help="points per cloud")
    parser.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --root")
    return parser


def main(argv: list[str] | None = None) -> None:
    import datasets

    datasets.disable_progress_bars()  # one "Map" bar per saved episode drowns the output
    args = build_parser().parse_args(argv)
    if args.num_episodes < 1 or args.points < 1:
        raise SystemExit("--num-episodes and --points must be >= 1")
    start = time.perf_counter()
    try:
        dataset = write_synthetic_dataset(
            args.root, args.repo_id, args.num_episodes, args.points, args.seed, overwrite=args.overwrite
        )
    except FileExistsError as error:  # the writer refuses before touching anything
        raise SystemExit(str(error)) from None
    print(
        f"wrote {dataset.meta.total_episodes} episodes, {dataset.meta.total_frames} frames, "
        f"{folder_size_mb(args.root):.1f} MB to {args.root} in {time.perf_counter() - start:.1f} s"
    )


if __name__ == "__main__":
    main()
