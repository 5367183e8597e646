"""Point-cloud processing speed: our processor steps beside open3d, on the same simulator clouds.

    python benchmarks/bench_pointcloud.py [--device cpu|cuda] [--cameras 2 4 5] [--batch 64]
    python benchmarks/bench_pointcloud.py --threads 1 2 --repeats 15 --json docs/speed/pointcloud_cpu.json

For each camera count, clouds are back-projected from depth rendered by our simulator
(128x128 per camera, ``--frames`` different scenes), then both pipelines do the same
work: crop to the task's workspace, voxel downsampling (``--voxel``), with ``--outliers K``
statistical outlier removal (k neighbours, 2 standard deviations), random sampling to
``--points``. Ours runs the registered steps (``pointflowmatch_pointcloud_crop``,
``_voxel_downsample``, ``_pointcloud_sample``) on one frame and on a batch of ``--batch``
frames at once, on ``--device`` (on the CPU the crop, the voxel grid and the sampling run
their compiled loops, ``geometry/cpu_kernels.py``); open3d (CPU only) runs its ``crop``,
``voxel_down_sample`` and an exact-count random choice per cloud, as it processes one cloud
at a time, converting each float32 cloud to the float64 it stores. Times are medians over
``--repeats``, one table per ``--threads`` count (torch's threads; open3d's crop and voxel grid
run on one); the last
column is open3d's time over ours. ``--json`` writes the rows and what they ran on.
Requires the ``open3d`` extra (``pip install -e ".[open3d]"``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from bench_latency import environment  # this folder is on sys.path when a script of it runs

from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv
from lerobot_pointflowmatch.geometry import pointcloud as pc
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig, pointcloud_steps
from lerobot_pointflowmatch.processor.pointcloud_steps import join_missing

CAMERAS = ("front", "left_shoulder", "right_shoulder", "overhead", "wrist")
KEY = "observation.pointcloud"
OUTLIER_STD_RATIO = 2.0


def simulator_clouds(task: str, frames: int, size: int) -> tuple[dict[int, torch.Tensor], tuple, tuple]:
    """{camera count: (frames, count * size^2, 3) float32 world points, NaN where no return}, crop box."""
    env = PandaPointCloudEnv(task, cameras=CAMERAS, camera_height=size, camera_width=size, render_mode=None)
    depth, extrinsics = [], []
    for seed in range(frames):
        env.reset(seed=seed)
        rendered = env._depth_renderer.render(env.sim.data)
        depth.append(np.stack([rendered[c].depth for c in CAMERAS]))
        extrinsics.append(np.stack([rendered[c].T_world_cam for c in CAMERAS]))
    env.close()
    depth = torch.from_numpy(np.stack(depth))
    extrinsics = torch.from_numpy(np.stack(extrinsics)).float()
    clouds = {}
    for count in range(1, len(CAMERAS) + 1):
        points, valid = pc.depth_to_points(depth[:, :count], env._intrinsics[:count], extrinsics[:, :count])
        clouds[count] = join_missing(points, valid, (frames,))
    return clouds, tuple(env.crop_low.tolist()), tuple(env.crop_high.tolist())


def median_seconds(fn, repeats: int, sync=lambda: None) -> float:
    fn()  # warm-up
    sync()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def open3d_pipeline(
    o3d, clouds: list[np.ndarray], box, voxel: float, points: int, rng, outliers: int = 0
) -> list[np.ndarray]:
    out = []
    for cloud in clouds:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.astype(np.float64)))
        pcd = pcd.crop(box).voxel_down_sample(voxel)
        if outliers:
            pcd = pcd.remove_statistical_outlier(outliers, OUTLIER_STD_RATIO)[0]
        kept = np.asarray(pcd.points)
        out.append(kept[rng.choice(len(kept), points, replace=len(kept) < points)])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="close_door")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--cameras", type=int, nargs="+", default=[2, 4, 5])
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument(
        "--frames", type=int, default=16, help="distinct scenes (the batch cycles through them)"
    )
    parser.add_argument("--voxel", type=float, default=0.01)
    parser.add_argument("--points", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, nargs="+", default=[2])
    parser.add_argument(
        "--outliers",
        type=int,
        default=0,
        help="k of statistical outlier removal after the voxel grid (0: none)",
    )
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = parser.parse_args()

    import open3d as o3d

    device = torch.device(args.device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    clouds, low, high = simulator_clouds(args.task, args.frames, args.size)
    config = PointCloudProcessingConfig(
        crop_low=low,
        crop_high=high,
        voxel_size=args.voxel,
        outlier_neighbors=args.outliers,
        outlier_std_ratio=OUTLIER_STD_RATIO,
        num_points=args.points,
        eval_sampling="random",
    )
    steps = pointcloud_steps(config, KEY, use_color=False)[1:]  # crop, voxel, (outliers,) sample
    box = o3d.geometry.AxisAlignedBoundingBox(np.array(low), np.array(high))
    rng = np.random.default_rng(0)

    def o3d_run(batch: list[np.ndarray]) -> list[np.ndarray]:
        return open3d_pipeline(o3d, batch, box, args.voxel, args.points, rng, args.outliers)

    def ours(batch: torch.Tensor) -> torch.Tensor:
        observation = {KEY: batch}
        for step in steps:
            observation = step.observation(observation)
        return observation[KEY]

    outliers = f"outlier removal (k {args.outliers}) + " if args.outliers else ""
    rows = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        print(
            f"\ntask {args.task}, {args.size}x{args.size} depth per camera, crop + {args.voxel * 100:g} cm "
            f"voxel + {outliers}random {args.points} points; ours on {device} (torch {torch.__version__}, "
            f"{torch.get_num_threads()} threads), open3d {o3d.__version__} on the CPU; median of "
            f"{args.repeats}\n"
        )
        b = args.batch
        print(
            "| cameras | raw points | after crop + voxel | ours ms/frame | open3d ms/frame | "
            f"ours ms/batch {b} | open3d ms/batch {b} | open3d / ours (batch) |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|---:|")
        for count in args.cameras:
            frames = clouds[count]
            index = torch.arange(args.batch) % len(frames)
            batch = frames[index].to(device)
            # open3d gets the same float32 clouds without their missing points (it has no notion of them).
            numpy_batch = [c[np.isfinite(c).all(-1)] for c in frames[index].numpy()]
            kept = ours(frames[:1])
            assert kept.shape == (1, args.points, 3) and bool(torch.isfinite(kept).all())
            voxels = steps[1].observation(steps[0].observation({KEY: frames[:1]}))[KEY]
            n_voxels = int(torch.isfinite(voxels).all(-1).sum())
            # The steps never modify their input, so the same tensors are reused across repeats.
            ms = {
                "ours_frame": median_seconds(lambda x=batch[:1]: ours(x), args.repeats * 3, sync),
                "ours_batch": median_seconds(lambda x=batch: ours(x), args.repeats, sync),
                "open3d_frame": median_seconds(lambda x=numpy_batch[:1]: o3d_run(x), args.repeats * 3),
                "open3d_batch": median_seconds(lambda x=numpy_batch: o3d_run(x), args.repeats),
            }
            ms = {k: 1e3 * v for k, v in ms.items()}
            ratio = ms["open3d_batch"] / ms["ours_batch"]
            rows.append(
                {"threads": threads, "cameras": count, "raw_points": frames.shape[1], "voxels": n_voxels}
                | {f"{k}_ms": round(v, 2) for k, v in ms.items()}
                | {"open3d_over_ours_batch": round(ratio, 2)}
            )
            print(
                f"| {count} | {frames.shape[1]} | {n_voxels} | {ms['ours_frame']:.1f} | "
                f"{ms['open3d_frame']:.1f} | {ms['ours_batch']:.0f} | {ms['open3d_batch']:.0f} | "
                f"{ratio:.1f}x |"
            )
    if args.json:
        settings = {k: v for k, v in vars(args).items() if k != "json"}
        record = {"benchmark": "bench_pointcloud", **environment(args.device), "open3d": o3d.__version__}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record | {"settings": settings, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
