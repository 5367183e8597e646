"""What RealSense-like depth noise does to the policy's cloud, and what the processor's crop, voxel
grid, statistical outlier removal and depth-edge filter do about it.

The simulated robot (``pfm_sim_panda``) is driven by its task's scripted expert through
``--scenes`` episodes and observed at the ticks ``--ticks``; one robot per depth-noise level steps in
lockstep with the noise-free one, so every level sees the same scene at the same tick. Each
observation (four uint16 depth images, as the robot gives them to LeRobot) goes through the policy's
own point-cloud steps (``processor.config.pointcloud_steps``) with the cameras' calibration file and
the crop box of ``bench_robot_path.py``, under each processing below, then to ``--points`` points
at random, as lerobot-train's batches are sampled, and by farthest-point sampling, as at inference.

Each point is compared with the exact scene: its distance to the nearest point of the noise-free
cloud of the whole view (no crop). A point farther than ``--stray-mm`` is *stray*: a flying pixel
or depth error beyond the threshold. Prints one row per level and processing (medians over the
observations): the points the processing keeps, the stray share of those, of the random sample and
of the FPS sample, the FPS sample's median and 95th-percentile distance (mm), and the share of
the exact cropped cloud that the noisy cloud covers (a point within ``--stray-mm``: holes lower
it)::

    python benchmarks/bench_depth_noise.py --json docs/runs/robot_path/depth_noise_clouds.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from bench_robot_path import FPS, crop_box  # this folder is on sys.path when a script of it runs
from scipy.spatial import cKDTree

from lerobot_pointflowmatch import compat
from lerobot_pointflowmatch.envs.depth_noise import LEVELS
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig, pointcloud_steps

KEY = "observation.pointcloud"


@dataclass(frozen=True)
class Processing:
    """One setting of the processor's optional steps after the crop."""

    name: str
    edge_jump: float | None = None
    voxel_size: float | None = None
    outlier_neighbors: int = 0
    outlier_std_ratio: float = 2.0


PROCESSINGS = (
    Processing("crop (the robot path's)"),
    Processing("crop + voxel 5 mm", voxel_size=0.005),
    Processing("crop + outliers (k 16, 2 std)", outlier_neighbors=16),
    Processing("crop + voxel 5 mm + outliers", voxel_size=0.005, outlier_neighbors=16),
    Processing("depth edges 3 % + crop", edge_jump=0.03),
    Processing("depth edges 3 % + crop + outliers", edge_jump=0.03, outlier_neighbors=16),
)


def observe(args: argparse.Namespace, calibration: Path) -> dict[str, list[dict[str, np.ndarray]]]:
    """{level: [observation's depth images {key: (H, W) uint16 mm}]}, the levels in lockstep."""
    from lerobot_pointflowmatch.robots.pfm_sim_panda.config_pfm_sim_panda import PfmSimPandaConfig
    from lerobot_pointflowmatch.robots.pfm_sim_panda.pfm_sim_panda import PfmSimPanda
    from lerobot_pointflowmatch.teleoperators.pfm_sim_expert.config_pfm_sim_expert import PfmSimExpertConfig
    from lerobot_pointflowmatch.teleoperators.pfm_sim_expert.pfm_sim_expert import PfmSimExpert

    robots = {}
    for level in args.levels:
        config = PfmSimPandaConfig(
            task=args.task, fps=FPS, seed=args.seed, depth_noise=level, id=f"noise_{level}"
        )
        robots[level] = PfmSimPanda(config)
        robots[level].connect(calibrate=False)
    reference = robots["none"]
    reference.write_camera_calibration(calibration)
    expert = PfmSimExpert(PfmSimExpertConfig(robot_id=reference.id))
    expert.connect()
    frames: dict[str, list[dict[str, np.ndarray]]] = {level: [] for level in args.levels}
    last_tick = max(args.ticks)
    for _ in range(args.scenes):
        for robot in robots.values():
            robot.start_episode()
        for tick in range(last_tick + 1):
            if tick in args.ticks:
                for level, robot in robots.items():
                    observation = robot.get_observation()
                    frames[level].append(
                        {
                            f"observation.images.{k}": v[..., 0]
                            for k, v in observation.items()
                            if k.endswith("_depth")
                        }
                    )
            if tick < last_tick:
                action = expert.get_action()
                for robot in robots.values():
                    robot.send_action(action)
    for robot in robots.values():
        robot.disconnect()
    return frames


def cloud_steps(calibration: Path, low, high, processing: Processing | None, points: int | None):
    """The pre-processor's point-cloud steps; ``processing`` None: depth to points only."""
    if processing is None:
        return pointcloud_steps(PointCloudProcessingConfig(calibration=str(calibration)), KEY, False)[:1]
    config = PointCloudProcessingConfig(
        calibration=str(calibration),
        crop_low=tuple(low),
        crop_high=tuple(high),
        edge_jump=processing.edge_jump,
        voxel_size=processing.voxel_size,
        outlier_neighbors=processing.outlier_neighbors,
        outlier_std_ratio=processing.outlier_std_ratio,
        num_points=points,
    )
    return pointcloud_steps(config, KEY, use_color=False)


def run_steps(steps, depth: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 3) float64 finite points of one observation through ``steps``."""
    observation: dict = {k: torch.from_numpy(v.astype(np.float32))[None] for k, v in depth.items()}
    for step in steps:
        observation = step.observation(observation)
    points = observation[KEY][0].double().numpy()
    return points[np.isfinite(points).all(axis=1)]


def measure(args: argparse.Namespace) -> list[dict]:
    """One row per (processing, level): medians over the observations (module docstring)."""
    stray_m = args.stray_mm / 1000
    with tempfile.TemporaryDirectory() as tmp:
        calibration = Path(tmp) / "calibration.json"
        start = time.perf_counter()
        frames = observe(args, calibration)
        print(f"rendered {len(frames['none'])} observations x {len(args.levels)} levels "
              f"in {time.perf_counter() - start:.0f} s")  # fmt: skip
        low, high = crop_box(args.task)
        whole_view = cloud_steps(calibration, low, high, None, None)
        # The exact scene: its whole view to measure against, what the crop box holds of it to
        # measure coverage of.
        references = []
        for depth in frames["none"]:
            everything = run_steps(whole_view, depth)
            inside = ((everything >= low) & (everything <= high)).all(axis=1)
            references.append((cKDTree(everything), everything[inside]))
        rows = []
        for processing in PROCESSINGS:
            *kept_steps, sample_step = cloud_steps(calibration, low, high, processing, args.points)
            # What training batches get (lerobot-train samples at random) beside inference's FPS.
            random_step = dataclasses.replace(sample_step, eval_sampling="random")
            for level in args.levels:
                values: dict[str, list[float]] = {}
                for depth, (exact_tree, exact_cropped) in zip(frames[level], references, strict=True):
                    kept = run_steps(kept_steps, depth)
                    sampled = run_steps([sample_step], {KEY: kept})
                    distance_kept, distance_sampled = exact_tree.query(kept)[0], exact_tree.query(sampled)[0]
                    distance_random = exact_tree.query(run_steps([random_step], {KEY: kept}))[0]
                    for name, value in (
                        ("points_kept", len(kept)),
                        ("stray_kept", np.mean(distance_kept > stray_m)),
                        ("stray_random", np.mean(distance_random > stray_m)),
                        ("stray_sampled", np.mean(distance_sampled > stray_m)),
                        ("median_mm", 1000 * np.median(distance_sampled)),
                        ("p95_mm", 1000 * np.percentile(distance_sampled, 95)),
                        ("exact_covered", np.mean(cKDTree(kept).query(exact_cropped)[0] <= stray_m)),
                    ):
                        values.setdefault(name, []).append(float(value))
                rows.append(
                    {"level": level, "processing": processing.name}
                    | {name: float(np.median(v)) for name, v in values.items()}
                )
    return rows


COLUMNS = (
    ("level", "level", "{}"),
    ("processing", "processing", "{}"),
    ("points_kept", "points kept", "{:.0f}"),
    ("stray_kept", "stray, kept", "{:.1%}"),
    ("stray_random", "stray, random", "{:.1%}"),
    ("stray_sampled", "stray, FPS", "{:.1%}"),
    ("median_mm", "median mm", "{:.2f}"),
    ("p95_mm", "p95 mm", "{:.1f}"),
    ("exact_covered", "exact covered", "{:.1%}"),
)


def table(rows: list[dict]) -> str:
    """A Markdown table of ``rows``, one line each."""
    lines = ["| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
             "|" + "|".join("---" if i < 2 else "---:" for i in range(len(COLUMNS))) + "|"]  # fmt: skip
    for row in rows:
        lines.append("| " + " | ".join(fmt.format(row[key]) for key, _, fmt in COLUMNS) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="open_drawer")
    parser.add_argument("--scenes", type=int, default=10, help="episodes (scene seeds from --seed)")
    parser.add_argument("--ticks", type=int, nargs="+", default=[0, 20, 40], help="control ticks observed")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), choices=list(LEVELS))
    parser.add_argument("--points", type=int, default=256, help="points of the sampled cloud")
    parser.add_argument(
        "--stray-mm", type=float, default=10.0, help="a point this far from the scene is stray"
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", type=Path, help="write the rows and the settings there")
    args = parser.parse_args(argv)
    if compat.LINE != "0.7":
        raise SystemExit(f"needs LeRobot 0.7's simulated robot; this is LeRobot {compat.LEROBOT_VERSION}.")
    if "none" not in args.levels:
        args.levels = ["none", *args.levels]  # the exact scene every level is measured against
    torch.set_num_threads(args.threads)
    rows = measure(args)
    print(table(rows))
    if args.json:
        settings = {k: v for k, v in vars(args).items() if k != "json"}
        args.json.write_text(json.dumps({"settings": settings, "rows": rows}, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
