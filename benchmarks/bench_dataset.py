"""Milliseconds per LeRobotDataset sample with PointFlowMatch's chunk queries, LeRobot's own
read against PFM_FAST_DATASET's tensor columns (lerobot_pointflowmatch/data/column_queries.py).

    python benchmarks/bench_dataset.py [--task open_drawer] [--episodes 5] [--points 256 1024]

Records small datasets in the simulator (with and without the 96 px front image the
benchmark's image baseline reads), then reads the same samples both ways, alternating the
two so machine noise hits both alike, on one thread (a data-loader worker), in batches of 32
where LeRobot reads batches (0.7's ``__getitems__``, which the DataLoader calls), else one by
one. Prints the median over repeats and the ratio, under a header that names the LeRobot version.
"""

from __future__ import annotations

import os

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe render threads; must precede GL init
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from lerobot_pointflowmatch import compat  # noqa: E402
from lerobot_pointflowmatch.data import column_queries  # noqa: E402
from lerobot_pointflowmatch.data.record import record_dataset  # noqa: E402
from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig  # noqa: E402

BATCH = 32


def ms_per_sample(dataset, picks: list[int]) -> float:
    start = time.perf_counter()
    if hasattr(dataset, "__getitems__"):  # how the DataLoader reads it
        for first in range(0, len(picks), BATCH):
            dataset.__getitems__(picks[first : first + BATCH])
    else:
        for i in picks:
            dataset[i]
    return (time.perf_counter() - start) / len(picks) * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="open_drawer")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--points", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--samples", type=int, default=64, help="samples per timing")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    import datasets
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    datasets.disable_progress_bars()

    config = PointFlowMatchConfig()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for points in args.points:
            for images in ((), ("front",)):
                root = Path(tmp) / f"{points}_{len(images)}"
                env = {"num_points": points, "image_cameras": images, "image_size": (96, 96)}
                record_dataset(root, args.task, args.episodes, env_kwargs=env, progress=False)
                repo_id = f"local/pfm_{args.task}"
                # What lerobot-train asks the dataset for with this policy config.
                deltas = resolve_delta_timestamps(config, LeRobotDatasetMetadata(repo_id, root=root))
                # The plugin's read applies to tables loaded while it is on (a PointFlowMatch config
                # turns it on): one dataset per mode.
                column_queries.disable_column_queries()
                dataset = {"lerobot": LeRobotDataset(repo_id, root=root, delta_timestamps=deltas)}
                column_queries.enable_column_queries()
                dataset["columns"] = LeRobotDataset(repo_id, root=root, delta_timestamps=deltas)
                column_queries.disable_column_queries()
                step = max(1, len(dataset["lerobot"]) // args.samples)
                picks = list(range(0, len(dataset["lerobot"]), step))[: args.samples]
                times = {"lerobot": [], "columns": []}
                for _ in range(args.repeats):
                    for mode in times:
                        if mode == "columns":
                            column_queries.enable_column_queries()
                        times[mode].append(ms_per_sample(dataset[mode], picks))
                        column_queries.disable_column_queries()
                lerobot_ms, columns_ms = (statistics.median(times[m]) for m in ("lerobot", "columns"))
                rows.append((points, "front 96 px" if images else "none", lerobot_ms, columns_ms))

    reads = compat.dataset_reads()
    patched = ", ".join(
        f"{reads.owner.__name__}.{name}" for name in (reads.loader, reads.chunk_query) if name
    )
    print(
        f"\nLeRobotDataset samples, lerobot {compat.LEROBOT_VERSION} ({column_queries.ENV_VAR} wraps "
        f"{patched}), {args.task}, horizon {config.horizon}, one thread, median of {args.repeats}"
    )
    print(f"| points | images | LeRobot's query (ms) | {column_queries.ENV_VAR}=1 (ms) | speed-up |")
    print("|---:|---|---:|---:|---:|")
    for points, images, lerobot_ms, columns_ms in rows:
        print(
            f"| {points} | {images} | {lerobot_ms:.1f} | {columns_ms:.1f} | {lerobot_ms / columns_ms:.1f}x |"
        )


if __name__ == "__main__":
    main()
