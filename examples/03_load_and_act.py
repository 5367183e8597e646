"""Load a trained checkpoint with its saved processors and act on an observation.

python examples/03_load_and_act.py outputs/train/pfm_synthetic_cpu/checkpoints/last/pretrained_model
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_pointflowmatch import PointFlowMatchPolicy
from lerobot_pointflowmatch.data.synthetic import expert_states, sample_cloud, sample_scene


def main(path: str) -> None:
    policy = PointFlowMatchPolicy.from_pretrained(path).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=path)

    rng = np.random.default_rng(123)
    centre, yaw = sample_scene(rng)
    n_points = policy.config.input_features[policy.config.pointcloud_key].shape[0]
    observation = {
        "observation.state": torch.from_numpy(expert_states(centre, yaw)[0]),  # (10,)
        "observation.pointcloud": torch.from_numpy(sample_cloud(rng, centre, yaw, n_points)),  # (N, 3)
    }
    # k (integration steps) is an inference-time choice: no retraining needed.
    for k in (1, 4, 10):
        policy.config.num_inference_steps = k
        policy.reset()
        torch.manual_seed(0)
        start = time.perf_counter()
        with torch.no_grad():
            action = post(policy.select_action(pre(dict(observation))))  # (1, 10)
        ms = (time.perf_counter() - start) * 1e3
        print(f"k={k:2d}: xyz {action[0, :3].numpy().round(3)}, gripper {action[0, 9]:.2f} ({ms:.0f} ms)")


if __name__ == "__main__":
    main(sys.argv[1])
