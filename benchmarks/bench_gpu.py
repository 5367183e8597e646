"""PointFlowMatch on a GPU, in one run of a few minutes: training speed of the paper preset,
one-call latency, and the point-cloud steps beside open3d.

    python benchmarks/bench_gpu.py                                        # on a CUDA machine
    python benchmarks/bench_gpu.py --json /tmp/gpu.json
    python benchmarks/bench_gpu.py --device cpu --quick --json /tmp/gpu.json  # smoke test, < 1 min

(a) Training: the paper preset (configs/paper.json) at its batch (128) and 4096 points, the
    Panda's 10-D end effector as state and action. Synthetic normalized batches of the right
    shapes already on the device (no data loading): state (B, n_obs_steps, 10), cloud
    (B, n_obs_steps, N, 3), action (B, horizon, 10). A step is what lerobot-train does: forward,
    backward, gradient clipping at the preset's norm, the preset's AdamW step (and the policy's
    EMA update, a no-op on LeRobot 0.7), in float32 with lerobot-train's defaults on CUDA
    (cudnn.benchmark, TF32 matmuls). ``--train-warmup`` untimed steps, then ``--train-steps``
    timed ones, each between ``torch.cuda.synchronize`` calls; steps/s = timed steps / their
    time. The learning-rate schedule is left out (its cost is nil).
(b) Latency: one policy call as a robot makes it (raw observation -> pre-processor ->
    ``select_action`` predicting a new chunk -> post-processor, batch 1), the paper preset at
    4096 points at k = 1 and the preset's k (50), on the device; measured by bench_latency.py's
    functions (its docstring says how; hooks synchronize the device around the PointNet and
    the U-Net). Medians in ms.
(c) Point cloud: crop, voxel downsampling and random sampling of simulator clouds, our
    processor steps on the device against open3d on the CPU (if importable), on one frame and
    on a batch of ``--pc-batch`` (64) frames; the clouds, the open3d pipeline and the timing
    come from bench_pointcloud.py (imported). Where the simulator cannot render (no OpenGL),
    uniform clouds around the workspace stand in, which the output says.

``--quick`` (the CI smoke test; with ``--device cpu`` well under a minute): 2 training steps at
batch 2 and 64 points, latency at k = 1 and 2 (the preset's 50 would take seconds per call on a
CPU) after 1 warm-up, clouds of 1 and 2 cameras at 32 x 32 px, a batch of 2. ``--json PATH``
writes every number with the command line, versions, CPU and GPU; nothing is written otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

sys.dont_write_bytecode = True  # importing the sibling scripts must not leave __pycache__ in the repo
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from bench_latency import (  # noqa: E402
    PANDA_DIM,
    REPO,
    CaseSpec,
    check_rows,
    environment,
    pointflowmatch_config,
    preset_policy,
    print_table,
    run_cases,
    with_features,
)

from lerobot_pointflowmatch import PointFlowMatchPolicy  # noqa: E402
from lerobot_pointflowmatch.geometry.layout import EE_SPEC  # noqa: E402


def device_sync(device: torch.device) -> Callable[[], None]:
    """``torch.cuda.synchronize`` for a CUDA device, else a no-op."""
    return torch.cuda.synchronize if device.type == "cuda" else (lambda: None)


# ----------------------------------------------------------------------------- (a) training
def training_speed(
    device: torch.device, batch_size: int, points: int, warmup: int, steps: int, seed: int = 0
) -> dict[str, Any]:
    """Training steps per second of the paper preset on synthetic batches (see the module
    docstring, (a)).

    Returns:
        ``steps_per_s``, ``ms_per_step`` (median), ``batch``, ``points``, ``steps``,
        ``params_m`` and, on CUDA, ``max_memory_gib`` (the peak allocated).
    """
    torch.manual_seed(seed)
    # with_features reads only the spec's dimensions, so the spec builds no config of its own.
    spec = CaseSpec("paper", "", "pointflowmatch", lambda: None, PANDA_DIM, PANDA_DIM, points=points)
    config = with_features(pointflowmatch_config(preset_policy("paper"), None, EE_SPEC, str(device)), spec)
    policy = PointFlowMatchPolicy(config).to(device)
    policy.train()
    optimizer = config.get_optimizer_preset().build(policy.get_optim_params())
    t, h = config.n_obs_steps, config.horizon
    batch = {
        "observation.state": torch.rand(batch_size, t, PANDA_DIM, device=device) * 2 - 1,
        "observation.pointcloud": torch.rand(batch_size, t, points, 3, device=device) * 2 - 1,
        "action": torch.rand(batch_size, h, PANDA_DIM, device=device) * 2 - 1,
        "action_is_pad": torch.zeros(batch_size, h, dtype=torch.bool, device=device),
    }
    sync = device_sync(device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)

    def step() -> None:
        loss, _ = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), config.optimizer_grad_clip_norm)
        optimizer.step()
        policy.update()

    for _ in range(warmup):
        step()
    sync()
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        step()
        sync()
        times.append(time.perf_counter() - start)
    out = {
        "batch": batch_size,
        "points": points,
        "steps": steps,
        "params_m": round(sum(p.numel() for p in policy.model.parameters()) / 1e6, 3),
        "steps_per_s": steps / sum(times),
        "ms_per_step": statistics.median(times) * 1e3,
    }
    if device.type == "cuda":
        out["max_memory_gib"] = torch.cuda.max_memory_allocated(device) / 2**30
    return out


# ----------------------------------------------------------------------------- (b) latency
def latency_rows(
    device: torch.device, points: int, ks: list[int], threads: int, warmup: int, calls: int
) -> list[dict[str, Any]]:
    """bench_latency.py's rows of the paper preset at each k in ``ks`` (see the module
    docstring, (b))."""
    paper = preset_policy("paper")
    specs = {
        f"pfm_paper_k{k}": CaseSpec(
            f"pfm_paper_k{k}",
            f"PointFlowMatch, paper preset, k={k}",
            "pointflowmatch",
            partial(pointflowmatch_config, paper, k, EE_SPEC, str(device)),
            PANDA_DIM,
            PANDA_DIM,
            points=points,
        )
        for k in ks
    }
    rows = run_cases(list(specs), [threads], warmup, calls, device=str(device), specs=specs)
    check_rows(rows)
    return rows


# ----------------------------------------------------------------------------- (c) point cloud
def clouds_for(task: str, frames: int, size: int) -> tuple[dict[int, torch.Tensor], tuple, tuple, str]:
    """bench_pointcloud's simulator clouds ({camera count: (frames, count * size^2, 3), NaN where
    no return}, crop low, crop high), or, where rendering fails, uniform stand-ins of the same
    shapes with a quarter of the points missing; the last item says which."""
    import bench_pointcloud

    try:
        clouds, low, high = bench_pointcloud.simulator_clouds(task, frames, size)
        return clouds, low, high, "simulator"
    except Exception as error:  # no OpenGL (EGL/OSMesa) on this machine: the steps' cost stays comparable
        print(f"  the simulator could not render ({type(error).__name__}: {error}); uniform clouds stand in")
    low, high = (0.1, -0.45, 0.755), (0.95, 0.45, 1.35)
    generator = torch.Generator().manual_seed(0)
    clouds = {}
    for count in range(1, len(bench_pointcloud.CAMERAS) + 1):
        box_low, box_high = torch.tensor(low) - 0.3, torch.tensor(high) + 0.3  # some points fall outside
        cloud = box_low + torch.rand(frames, count * size * size, 3, generator=generator) * (
            box_high - box_low
        )
        missing = torch.rand(frames, count * size * size, generator=generator) < 0.25
        clouds[count] = torch.where(missing[..., None], torch.full_like(cloud, float("nan")), cloud)
    return clouds, low, high, "uniform"


def pointcloud_speed(
    device: torch.device,
    cameras: list[int],
    size: int,
    frames: int,
    batch: int,
    voxel: float,
    points: int,
    repeats: int,
    task: str = "close_door",
) -> dict[str, Any]:
    """Our crop + voxel + sample steps on ``device`` against open3d (bench_pointcloud.py's
    pipeline, when open3d imports), on one frame and a batch of ``batch`` frames.

    Returns:
        ``{"source", "open3d" (its version or None), "rows": [{"cameras", "raw_points",
        "after_crop_voxel", "ours_ms_frame", "ours_ms_batch", "open3d_ms_frame",
        "open3d_ms_batch"}]}`` (open3d's None without it), milliseconds, medians of ``repeats``.
    """
    import bench_pointcloud

    from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig, pointcloud_steps

    try:
        import open3d as o3d
    except ImportError:
        o3d = None
    key = bench_pointcloud.KEY
    clouds, low, high, source = clouds_for(task, frames, size)
    config = PointCloudProcessingConfig(
        crop_low=low, crop_high=high, voxel_size=voxel, num_points=points, eval_sampling="random"
    )
    steps = pointcloud_steps(config, key, use_color=False)[1:]  # as bench_pointcloud: no key mapping
    sync = device_sync(device)
    rng = np.random.default_rng(0)

    def ours(cloud: torch.Tensor) -> torch.Tensor:
        observation = {key: cloud}
        for step in steps:
            observation = step.observation(observation)
        return observation[key]

    rows = []
    box = o3d.geometry.AxisAlignedBoundingBox(np.array(low), np.array(high)) if o3d is not None else None
    for count in cameras:
        index = torch.arange(batch) % frames
        on_device = clouds[count][index].to(device)
        kept = ours(on_device[:1])
        if tuple(kept.shape) != (1, points, 3) or not bool(torch.isfinite(kept).all()):
            raise RuntimeError(f"our steps gave a cloud of shape {tuple(kept.shape)} or non-finite points.")
        crop_voxel = steps[1].observation(steps[0].observation({key: clouds[count][:1]}))[key]
        # The steps never modify their input, so the same tensors serve every repeat.
        frame_s = bench_pointcloud.median_seconds(lambda x=on_device[:1]: ours(x), repeats * 3, sync)
        batch_s = bench_pointcloud.median_seconds(lambda x=on_device: ours(x), repeats, sync)
        row = {
            "cameras": count,
            "raw_points": int(clouds[count].shape[1]),
            "after_crop_voxel": int(torch.isfinite(crop_voxel).all(-1).sum()),
            "ours_ms_frame": frame_s * 1e3,
            "ours_ms_batch": batch_s * 1e3,
            "open3d_ms_frame": None,
            "open3d_ms_batch": None,
        }
        if o3d is not None:
            # open3d gets the same float32 clouds without their missing points (it has no notion of them).
            numpy_batch = [c[np.isfinite(c).all(-1)] for c in clouds[count][index].numpy()]

            def o3d_run(part: list[np.ndarray]) -> list[np.ndarray]:
                return bench_pointcloud.open3d_pipeline(o3d, part, box, voxel, points, rng)

            frame_s = bench_pointcloud.median_seconds(lambda x=numpy_batch[:1]: o3d_run(x), repeats * 3)
            batch_s = bench_pointcloud.median_seconds(lambda x=numpy_batch: o3d_run(x), repeats)
            row["open3d_ms_frame"], row["open3d_ms_batch"] = frame_s * 1e3, batch_s * 1e3
        rows.append(row)
    return {"source": source, "open3d": o3d.__version__ if o3d is not None else None, "rows": rows}


# ----------------------------------------------------------------------------- main
def positive_numbers(record: Any, path: str = "") -> list[str]:
    """The paths in ``record`` whose float is not positive and finite (ints, booleans and None are
    not checked, nor ``overhead``, a difference that may round to 0)."""
    bad = []
    if isinstance(record, dict):
        for key, value in record.items():
            if key != "overhead":
                bad += positive_numbers(value, f"{path}.{key}")
    elif isinstance(record, list):
        for i, value in enumerate(record):
            bad += positive_numbers(value, f"{path}[{i}]")
    elif isinstance(record, float) and not (math.isfinite(record) and record > 0):
        bad.append(f"{path} = {record}")
    return bad


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--device", choices=("cpu", "cuda"), default="cuda" if torch.cuda.is_available() else "cpu"
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes: the CI smoke test")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--train-batch", type=int, default=None, help="default: the preset's (128)")
    parser.add_argument("--train-points", type=int, default=4096)
    parser.add_argument("--train-warmup", type=int, default=10)
    parser.add_argument("--train-steps", type=int, default=50)
    parser.add_argument("--latency-points", type=int, default=4096)
    parser.add_argument("--latency-calls", type=int, default=100)
    parser.add_argument("--latency-warmup", type=int, default=10)
    parser.add_argument(
        "--threads", type=int, default=torch.get_num_threads(), help="torch CPU threads (default: torch's)"
    )
    parser.add_argument("--pc-batch", type=int, default=64, help="clouds per batch in (c)")
    parser.add_argument("--pc-cameras", type=int, nargs="+", default=[2, 5])
    parser.add_argument("--pc-repeats", type=int, default=7)
    args = parser.parse_args(argv)
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device here (--device cpu).")
    device = torch.device(args.device)
    paper = preset_policy("paper")
    preset_batch = json.loads((REPO / "configs" / "paper.json").read_text())["batch_size"]
    train_batch = args.train_batch or preset_batch
    ks = [1, int(paper["num_inference_steps"])]
    pc = dict(
        cameras=args.pc_cameras,
        size=128,
        frames=16,
        batch=args.pc_batch,
        points=1024,
        repeats=args.pc_repeats,
    )
    if args.quick:
        train_batch, args.train_points, args.train_warmup, args.train_steps = 2, 64, 1, 2
        args.latency_points, args.latency_warmup, args.latency_calls = 64, 1, 2
        ks = [1, 2]
        pc = dict(cameras=[1, 2], size=32, frames=2, batch=2, points=64, repeats=2)
    torch.set_num_threads(args.threads)
    if device.type == "cuda":  # lerobot-train's defaults
        torch.backends.cudnn.benchmark = True
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True

    env = environment(args.device)
    print(
        f"torch {env['torch']}, lerobot {env['lerobot']}, device {args.device}"
        f"{' (' + env['gpu'] + ')' if env['gpu'] else ''}, CPU {env['cpu']}, {args.threads} torch threads"
        f"{', --quick' if args.quick else ''}\n",
        flush=True,
    )
    began = time.perf_counter()
    record: dict[str, Any] = {"benchmark": "bench_gpu", **env, "threads": args.threads, "quick": args.quick}

    section = time.perf_counter()
    train = training_speed(device, train_batch, args.train_points, args.train_warmup, args.train_steps)
    record["training"] = train
    memory = f", peak {train['max_memory_gib']:.1f} GiB" if "max_memory_gib" in train else ""
    print(
        f"(a) training, paper preset ({train['params_m']:.1f} M parameters), batch {train['batch']}, "
        f"{train['points']} points: {train['steps_per_s']:.2f} steps/s, median {train['ms_per_step']:.1f} ms "
        f"per step over {train['steps']} steps{memory} [{time.perf_counter() - section:.0f} s]\n",
        flush=True,
    )

    section = time.perf_counter()
    record["latency"] = latency_rows(
        device, args.latency_points, ks, args.threads, args.latency_warmup, args.latency_calls
    )
    seconds = time.perf_counter() - section
    print(f"(b) one-call latency, paper preset, {args.latency_points} points, batch 1 [{seconds:.0f} s]")
    print_table(record["latency"])
    print(flush=True)

    section = time.perf_counter()
    record["pointcloud"] = pointcloud_speed(device, voxel=0.01, **pc)
    cloud = record["pointcloud"]
    open3d = f"open3d {cloud['open3d']} on the CPU" if cloud["open3d"] else "open3d not importable"
    print(
        f"(c) point-cloud steps (crop + 1 cm voxel + random {pc['points']} points), ours on {args.device}, "
        f"{open3d}; {cloud['source']} clouds of {pc['size']}x{pc['size']} px per camera, median of "
        f"{pc['repeats']} [{time.perf_counter() - section:.0f} s]"
    )
    b = pc["batch"]
    print(
        f"| cameras | raw points | after crop + voxel | ours ms/frame | open3d ms/frame | ours ms/batch {b} "
        f"| open3d ms/batch {b} | open3d / ours (batch) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for row in cloud["rows"]:
        o3d_frame, o3d_batch = row["open3d_ms_frame"], row["open3d_ms_batch"]
        ratio = f"{o3d_batch / row['ours_ms_batch']:.1f}x" if o3d_batch else "-"
        cells = [row["cameras"], row["raw_points"], row["after_crop_voxel"], f"{row['ours_ms_frame']:.2f}"]
        ours_batch = f"{row['ours_ms_batch']:.1f}"
        o3d_frame_cell = "-" if o3d_frame is None else f"{o3d_frame:.2f}"
        o3d_batch_cell = "-" if o3d_batch is None else f"{o3d_batch:.1f}"
        print("| " + " | ".join(map(str, [*cells, o3d_frame_cell, ours_batch, o3d_batch_cell, ratio])) + " |")
    record["total_s"] = time.perf_counter() - began
    print(f"\ntotal {record['total_s']:.0f} s")
    bad = positive_numbers({k: record[k] for k in ("training", "latency", "pointcloud")})
    if bad:
        raise RuntimeError("numbers that are not positive and finite: " + ", ".join(bad))
    if args.json is not None:
        args.json.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
