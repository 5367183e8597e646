"""Depth as LeRobot 0.6+ record it (``lerobot-record`` with a depth camera): a dataset whose depth
feature is LeRobot's own depth image type (``is_depth_map``, uint16 millimetres in, 12-bit video
on disk, (1, H, W) millimetres out), trained on through ``lerobot-train`` with the cameras in a
config file, reloaded, and acting on a raw frame. The depth comes from our simulator's front
camera, so the clouds can be checked against the exact geometry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_helpers import run_cli

from lerobot_pointflowmatch import compat

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(compat.LINE == "0.4", reason="LeRobot 0.4.4 datasets have no depth features"),
]

TASK = "close_door"
SIZE = 48  # depth pixels per side
DEPTH_KEY = "observation.images.front_depth"
REPO_ID = "local/pfm_depth_close_door"
POINTS = 64
MAX_FRAMES = 30  # per episode: enough to train a few steps on


def record_depth_dataset(root: Path, episodes: int) -> dict:
    """Expert episodes of TASK with the front camera's depth stored as LeRobot stores a
    RealSense's; returns the camera's intrinsics, pose and the env's crop box, and the metric
    depth of the first frame (to check the clouds against)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_pointflowmatch.data.synthetic import dataset_features
    from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv
    from lerobot_pointflowmatch.envs.rendering import MultiCameraRenderer

    features = {k: v for k, v in dataset_features(8).items() if k != "observation.pointcloud"}
    features[DEPTH_KEY] = {
        "dtype": "video",
        "shape": (SIZE, SIZE, 1),
        "names": ["height", "width", "channels"],
        "info": {"is_depth_map": True},
    }
    dataset = LeRobotDataset.create(REPO_ID, fps=10, features=features, root=root, use_videos=True)
    env = PandaPointCloudEnv(TASK, cameras=("front",), num_points=8, render_mode=None)
    renderer = MultiCameraRenderer(env.sim.model, ("front",), SIZE, SIZE)
    first_depth = None
    try:
        for seed in range(episodes):
            obs, _ = env.reset(seed=seed)
            sim = env.sim
            expert = sim.task.make_expert(sim.model, sim.data, sim.handles)
            for _ in range(MAX_FRAMES):
                frame = renderer.render(sim.data)["front"]
                if first_depth is None:
                    first_depth, camera = frame.depth.copy(), frame
                millimetres = np.round(frame.depth * 1000).clip(0, 65535).astype(np.uint16)[..., None]
                action = expert.act(sim.handles.tcp_pose(sim.data)[0]).astype(np.float32)
                dataset.add_frame(
                    {
                        "observation.state": obs["agent_pos"],
                        DEPTH_KEY: millimetres,
                        "action": action,
                        "task": "x",
                    }
                )
                obs, _, terminated, _, _ = env.step(action)
                if terminated:
                    break
            dataset.save_episode()
    finally:
        dataset.finalize()
        renderer.close()
        env.close()
    return {
        "intrinsics": camera.K.tolist(),
        "cam_to_world": camera.T_world_cam.tolist(),
        "crop_low": env.crop_low.tolist(),
        "crop_high": env.crop_high.tolist(),
        "first_depth": first_depth,
    }


def test_lerobot_train_on_lerobot_depth_images_and_act(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_pointflowmatch import PointFlowMatchPolicy
    from lerobot_pointflowmatch.geometry import pointcloud as pc
    from lerobot_pointflowmatch.policy.features import model_input_features

    root = tmp_path / "data"
    scene = record_depth_dataset(root, episodes=2)
    info = json.loads((root / "meta" / "info.json").read_text())["features"][DEPTH_KEY]
    assert info["info"]["is_depth_map"] and info["dtype"] == "video"  # LeRobot's own depth type

    cloud = {
        "cameras": [
            {"depth_key": DEPTH_KEY, "intrinsics": scene["intrinsics"], "cam_to_world": scene["cam_to_world"]}
        ],
        "depth_scale": 0.001,  # LeRobot returns depth in millimetres by default
        "min_depth": 0.011,  # no return comes back as the video's depth_min, 10 mm
        "max_depth": 3.0,
        "crop_low": scene["crop_low"],
        "crop_high": scene["crop_high"],
        "num_points": POINTS,
    }
    config_file = tmp_path / "depth.json"
    config_file.write_text(
        json.dumps({"policy": {"type": "pointflowmatch", "horizon": 8, "cloud": cloud}, "batch_size": 4})
    )
    out = tmp_path / "train"
    run_cli(
        ["lerobot-train", f"--config_path={config_file}", f"--dataset.repo_id={REPO_ID}",
         f"--dataset.root={root}", "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=4",
         "--save_freq=4", "--num_workers=0", *compat.train_cli_flags(), f"--output_dir={out}"],
        tmp_path,
    )  # fmt: skip
    model = out / "checkpoints" / "last" / "pretrained_model"
    policy = PointFlowMatchPolicy.from_pretrained(model).eval()
    # The policy asks for the depth images (what lerobot-eval and a robot must give), its model
    # sees the cloud made of them.
    assert set(policy.config.input_features) == {"observation.state", DEPTH_KEY}
    assert policy.config.input_features[DEPTH_KEY].shape == (1, SIZE, SIZE)
    assert model_input_features(policy.config)["observation.pointcloud"].shape == (POINTS, 3)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model))
    (camera,) = next(s for s in pre.steps if type(s).__name__ == "DepthToPointCloudStep").cameras
    assert camera.depth_channel  # set from the dataset's (1, H, W) depth feature

    # A raw frame as the dataset gives it: depth (1, H, W) in millimetres, state (10,).
    frame = LeRobotDataset(REPO_ID, root=root)[0]
    assert frame[DEPTH_KEY].shape == (1, SIZE, SIZE) and frame[DEPTH_KEY].dtype == torch.float32
    processed = pre({"observation.state": frame["observation.state"], DEPTH_KEY: frame[DEPTH_KEY]})
    points = processed["observation.pointcloud"]
    assert points.shape == (1, POINTS, 3) and bool(torch.isfinite(points).all())
    action = post(policy.select_action(processed))
    assert action.shape == (1, 10) and bool(torch.isfinite(action).all())

    # The points lie on the scene: each within the video's quantization (a few mm) of the cloud
    # made from the exact metric depth of the same frame (read before the normalizer step).
    cloud_step = next(s for s in pre.steps if type(s).__name__ == "PointCloudSampleStep")
    exact_depth = torch.from_numpy(scene["first_depth"]).float()[None, None]
    exact, valid = pc.depth_to_points(
        exact_depth,
        torch.tensor(scene["intrinsics"])[None],
        torch.tensor(scene["cam_to_world"])[None],
    )
    low, high = torch.tensor(scene["crop_low"]), torch.tensor(scene["crop_high"])
    valid &= ((exact >= low) & (exact <= high)).all(-1)
    exact = exact[valid]
    seen = {"observation.state": frame["observation.state"], DEPTH_KEY: frame[DEPTH_KEY]}
    before_normalizer = next(
        t["observation"]["observation.pointcloud"]
        for step, t in zip(pre.steps, list(pre.step_through(seen))[1:], strict=True)
        if step is cloud_step
    )
    gaps = torch.cdist(before_normalizer[0], exact).amin(-1)
    assert float(gaps.max()) < 0.005, f"points up to {float(gaps.max()) * 1000:.1f} mm off the scene"
