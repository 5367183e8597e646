"""Feed the policy RGB-D frames instead of a ready cloud: the point-cloud steps of its pre-processor.

Two simulated cameras stand in for real ones: a fixed ``front`` camera whose intrinsics and
pose go in the config (as for a calibrated tripod camera), and the ``wrist`` camera whose
pose moves with the arm and therefore comes with every observation. Depth arrives in
millimetres as integers, as a RealSense gives it. The script builds the policy's
pre-processor from the config, passes one observation through it step by step and prints
what each point-cloud step did.

    python examples/05_depth_cameras.py
"""

from __future__ import annotations

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_pointflowmatch import PointFlowMatchConfig, make_pointflowmatch_pre_post_processors
from lerobot_pointflowmatch.envs.panda.env import PandaPointCloudEnv
from lerobot_pointflowmatch.envs.rendering import MultiCameraRenderer
from lerobot_pointflowmatch.policy.features import model_input_features
from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig
from lerobot_pointflowmatch.processor.pointcloud_steps import DepthCamera

KEY = "observation.pointcloud"


def main() -> None:
    env = PandaPointCloudEnv("close_door", render_mode=None)
    env.reset(seed=0)
    renderer = MultiCameraRenderer(env.sim.model, ("front", "wrist"), 128, 128, rgb=True)
    frames = renderer.render(env.sim.data)
    front, wrist = frames["front"], frames["wrist"]

    def millimetres(depth: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.round(depth * 1000).astype(np.int32))

    observation = {
        "observation.state": torch.from_numpy(env.sim.agent_pos()),
        "observation.images.front_depth": millimetres(front.depth),
        "observation.images.front": torch.from_numpy(front.rgb),
        "observation.images.wrist_depth": millimetres(wrist.depth),
        "observation.images.wrist": torch.from_numpy(wrist.rgb),
        "observation.wrist_intrinsics": torch.from_numpy(wrist.K).float(),
        "observation.wrist_pose": torch.from_numpy(wrist.T_world_cam).float(),
    }
    cloud = PointCloudProcessingConfig(
        cameras=[
            DepthCamera(
                "observation.images.front_depth",
                intrinsics=front.K.tolist(),
                cam_to_world=front.T_world_cam.tolist(),
                color_key="observation.images.front",
            ),
            DepthCamera(
                "observation.images.wrist_depth",
                intrinsics_key="observation.wrist_intrinsics",
                cam_to_world_key="observation.wrist_pose",
                color_key="observation.images.wrist",
            ),
        ],
        depth_scale=0.001,
        max_depth=3.0,
        crop_low=tuple(env.crop_low.tolist()),
        crop_high=tuple(env.crop_high.tolist()),
        voxel_size=0.01,
        outlier_neighbors=20,
        outlier_std_ratio=2.0,
        num_points=1024,
        eval_sampling="fps",
    )
    config = PointFlowMatchConfig(device="cpu", use_color=True, cloud=cloud)
    config.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (10,))}
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    config.validate_features()
    print(f"policy cloud feature: {model_input_features(config)[KEY]}")  # what the depth steps make

    preprocessor, _ = make_pointflowmatch_pre_post_processors(config)  # no stats: no normalization
    transitions = list(preprocessor.step_through(observation))
    for step, transition in zip(preprocessor.steps, transitions[1:], strict=True):
        points = transition["observation"].get(KEY)
        if points is None or not step.__class__.__module__.startswith("lerobot_pointflowmatch"):
            continue
        real = int(torch.isfinite(points[..., 0]).sum())
        print(f"{type(step).__name__:32s} cloud {tuple(points.shape)}, {real} real points")
    out = transitions[-1]["observation"][KEY]
    low, high = out[0, :, :3].amin(0), out[0, :, :3].amax(0)
    print(f"policy input: {tuple(out.shape)}, xyz from {low.tolist()} to {high.tolist()}")
    renderer.close()
    env.close()


if __name__ == "__main__":
    main()
