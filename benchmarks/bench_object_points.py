"""How many of a Meta-World cloud's points fall on the task's objects: the data behind the
hypothesis "too few points on small objects" for the tasks where the table trails DP3.

    python benchmarks/bench_object_points.py [--tasks coffee-pull-v3 sweep-v3 ...] [--episodes 5]

For each task the scripted expert runs ``--episodes`` episodes on the table's evaluation seeds
(100000 + i) with the table's cloud (``corner2`` depth, 128 x 128, 512 points by farthest-point
sampling, the workspace crop). Every point of every step's cloud is labelled by casting a ray from
the camera through it (MuJoCo's ``mj_ray``): the geom it hits first, within ``--tolerance`` of the
point, belongs to the robot (a body moved by the arm's or the gripper's joints), to a task object
(a body moved by any other joint: the puck, mug, handle, drawer, ...) or to the static scene
(table, walls, machine bodies); a point with no such hit is "other" (a drawn site such as the
goal marker, or a mixed depth edge). The table prints, per task, the medians over steps of the
points on task objects (at the first step and over the episodes) and on the robot.

Beside each task it prints the table's success by DP3's statistic (mean over the recorded seeds)
and DP3's published number, from ``docs/runs/metaworld.json`` / ``metaworld_mt50.json``.
"""

from __future__ import annotations

import os

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe render threads; must precede GL init
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lerobot_pointflowmatch.envs.metaworld.defaults import MetaWorldCloudSettings  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.env import MetaWorldPointCloudEnv  # noqa: E402
from lerobot_pointflowmatch.envs.metaworld.tasks import BENCHMARK_TASKS  # noqa: E402

# The table's cloud: Meta-World's defaults (corner2, 128 x 128, 512 points by farthest-point
# sampling), which its lerobot-eval commands spell out (docs/runs/metaworld.json).
CLOUD = MetaWorldCloudSettings()
EVAL_SEED = 100000  # the table's first evaluation episode
REPO = Path(__file__).resolve().parents[1]
RECORDS = (REPO / "docs/runs/metaworld.json", REPO / "docs/runs/metaworld_mt50.json")


ROBOT_JOINT_PREFIXES = ("right_j", "r_close", "l_close")  # the Sawyer's arm and gripper joints


def body_kinds(model) -> np.ndarray:
    """(nbody,) 0 static, 1 task object, 2 robot: by the joints of each body and its ancestors."""
    kinds = np.zeros(model.nbody, dtype=np.int8)
    for body in range(model.nbody):
        b = body
        while b > 0:
            for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
                name = model.joint(j).name
                kinds[body] = max(kinds[body], 2 if name.startswith(ROBOT_JOINT_PREFIXES) else 1)
            b = model.body_parentid[b]
    return kinds


def label_points(model, data, camera: str, cloud: np.ndarray, kinds: np.ndarray, tolerance: float):
    """(N,) labels of the (N, 3) world-frame points: 0 static, 1 task object, 2 robot, 3 other."""
    origin = data.cam(camera).xpos.copy()
    geom = np.array([-1], dtype=np.int32)
    labels = np.full(len(cloud), 3, dtype=np.int8)
    for i, point in enumerate(cloud.astype(np.float64)):
        direction = point - origin
        length = np.linalg.norm(direction)
        hit = mujoco.mj_ray(model, data, origin, direction / length, None, 1, -1, geom)
        if geom[0] >= 0 and abs(hit - length) <= tolerance:
            labels[i] = kinds[model.geom_bodyid[geom[0]]]
    return labels


def count_object_points(task: str, episodes: int, tolerance: float, max_steps: int) -> dict[str, float]:
    """Medians over the episodes' steps of the cloud's points on task objects (at the first step
    and over all steps), on the robot, on the static scene and unlabelled."""
    env = MetaWorldPointCloudEnv(task, cloud=CLOUD, render_mode=None)
    model, data = env.unwrapped_metaworld.model, env.unwrapped_metaworld.data
    kinds = body_kinds(model)
    camera = CLOUD.cameras[0]
    first, counts = [], {name: [] for name in ("object", "robot", "static", "other")}
    try:
        for episode in range(episodes):
            observation, _ = env.reset(seed=EVAL_SEED + episode)
            for step in range(max_steps):
                cloud = np.asarray(observation["pointcloud"])[:, :3]
                labels = label_points(model, data, camera, cloud, kinds, tolerance)
                for value, name in enumerate(("static", "object", "robot", "other")):
                    counts[name].append(int((labels == value).sum()))
                if step == 0:
                    first.append(counts["object"][-1])
                observation, _, terminated, truncated, info = env.step(env.expert_action())
                if terminated or truncated or info.get("is_success"):
                    break
    finally:
        env.close()
    row = {"object_first": _median(first)}
    row |= {name: _median(values) for name, values in counts.items()}
    row["object_min"] = float(min(counts["object"]))
    row["steps"] = len(counts["object"])
    return row


def _median(values: list[float]) -> float:
    return float(statistics.median(values)) if values else float("nan")


def table_success(task: str) -> tuple[float | None, float | None]:
    """(ours by DP3's statistic, mean over the recorded seeds; DP3 published) or Nones."""
    # The report's own definitions: DP3's statistic and DP3's column.
    from pfm_benchmark.report.numbers import best5_stats
    from pfm_benchmark.report.whole_table import published_table

    ours = None
    for path in RECORDS:
        if path.exists() and (ours := best5_stats(json.loads(path.read_text()), task, "pfm_cfm")):
            break
    published = published_table()["dp3"].get(task, {}).get("dp3")
    return (ours[0] if ours else None), (published[0] if published else None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(BENCHMARK_TASKS))
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--tolerance", type=float, default=0.005, help="ray hit to point (m)")
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()

    columns = ("object_first", "object", "object_min", "robot", "static", "other")
    print(
        f"points of {CLOUD.num_points} per cloud by what they lie on, medians over the steps of "
        f"{args.episodes} expert episodes (object_first: the first step; object_min: the fewest)"
    )
    print("| task | " + " | ".join(columns) + " | steps | ours (DP3's statistic) | DP3 |")
    print("|---" * (len(columns) + 4) + "|")
    rows = {}
    for task in args.tasks:
        row = count_object_points(task, args.episodes, args.tolerance, args.max_steps)
        ours, dp3 = table_success(task)
        row["ours_dp3_statistic"], row["dp3"] = ours, dp3
        rows[task] = row
        cells = [f"{row[c]:.0f}" for c in columns] + [str(row["steps"])]
        cells += ["–" if ours is None else f"{ours:.1f}", "–" if dp3 is None else f"{dp3:.0f}"]
        print(f"| `{task}` | " + " | ".join(cells) + " |", flush=True)
    if args.json:
        settings = {"cloud": CLOUD.to_dict(), "episodes": args.episodes, "tolerance_m": args.tolerance}
        args.json.write_text(json.dumps({"settings": settings, "rows": rows}, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
