"""benchmarks/bench_object_points.py: the ray labels of a Meta-World cloud's points."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("metaworld.env_dict", reason="Meta-World is not installed (the [metaworld] extra)")

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_object_points.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_object_points", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def drawer(bench):
    env = bench.MetaWorldPointCloudEnv("drawer-open-v3", cloud=bench.CLOUD, render_mode=None)
    observation, _ = env.reset(seed=bench.EVAL_SEED)
    yield env, np.asarray(observation["pointcloud"])[:, :3]
    env.close()


def test_bodies_are_robot_object_or_static(bench, drawer):
    env, _ = drawer
    model = env.unwrapped_metaworld.model
    kinds = bench.body_kinds(model)
    kind = {model.body(i).name: int(kinds[i]) for i in range(model.nbody)}
    assert kind["world"] == kind["tablelink"] == kind["drawercase_link"] == 0
    assert kind["drawer_link"] == 1  # on the drawer's slide joint
    assert kind["right_l3"] == kind["hand"] == kind["rightpad"] == 2


def test_points_are_labelled_by_what_the_camera_ray_hits(bench, drawer):
    env, cloud = drawer
    mw = env.unwrapped_metaworld
    kinds = bench.body_kinds(mw.model)
    labels = bench.label_points(mw.model, mw.data, "corner2", cloud, kinds, 0.005)
    assert labels.shape == (512,) and set(np.unique(labels)) <= {0, 1, 2, 3}
    assert (labels == 1).sum() > 10 and (labels == 2).sum() > 100  # the drawer and the arm are seen
    # A point moved 5 cm towards the camera lies on nothing (but where another surface is there).
    origin = mw.data.cam("corner2").xpos
    towards = cloud + 0.05 * (origin - cloud) / np.linalg.norm(origin - cloud, axis=1, keepdims=True)
    moved = bench.label_points(mw.model, mw.data, "corner2", towards, kinds, 0.005)
    assert (moved == 3).mean() > 0.95, np.bincount(moved, minlength=4)
