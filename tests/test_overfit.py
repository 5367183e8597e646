"""The policy must use the point cloud.

Data: scenes of the synthetic reach task, all starting from the same state, each seen
through many independently sampled clouds; the target is the expert's first action
chunk, which depends only on where the cube sits. The policy must fit it, and must do
clearly worse when the clouds are shuffled across samples (so they carry no information).
"""

from __future__ import annotations

import pytest
import torch
from policy_helpers import build, episode_samples, tiny_config, train

SCENES = range(8)
STEPS = 700
BATCH = 64
KEYS = ("observation.state", "observation.pointcloud", "action")

pytestmark = pytest.mark.slow


def first_chunk_data(config) -> dict[str, torch.Tensor]:
    """Every cloud of a scene paired with the scene's first-frame state and action chunk."""
    samples = episode_samples(SCENES, config)
    first = samples["frame"] == 0
    episode = samples["episode"]
    return {
        "observation.state": samples["observation.state"][first][episode],
        "observation.pointcloud": samples["observation.pointcloud"],
        "action": samples["action"][first][episode],
    }


def trained_error(shuffle_clouds: bool) -> tuple[float, float]:
    """Mean xyz error (metres) over the chunk after training, and the error of always
    predicting the mean chunk."""
    config = tiny_config(horizon=16, optimizer_lr=2e-3)
    data = first_chunk_data(config)
    policy, pre, post = build(config, data)
    processed = pre(dict(data))
    batches = {k: processed[k] for k in KEYS}
    if shuffle_clouds:
        perm = torch.randperm(len(batches["action"]), generator=torch.Generator().manual_seed(1))
        batches["observation.pointcloud"] = batches["observation.pointcloud"][perm]
    train(policy, batches, steps=STEPS, batch_size=BATCH)
    torch.manual_seed(0)
    chunk = policy.inference_model.generate(
        processed["observation.state"], processed["observation.pointcloud"], policy.config.num_inference_steps
    )
    truth = data["action"][..., :3]
    error = (post(chunk)[..., :3] - truth).norm(dim=-1).mean().item()
    mean_error = (truth - truth.mean(0)).norm(dim=-1).mean().item()
    return error, mean_error


def test_fits_a_target_only_the_cloud_reveals():
    with_cloud, mean_error = trained_error(shuffle_clouds=False)
    shuffled, _ = trained_error(shuffle_clouds=True)
    print(
        f"chunk xyz error: real clouds {with_cloud * 100:.2f} cm, shuffled {shuffled * 100:.2f} cm, "
        f"mean chunk {mean_error * 100:.2f} cm"
    )
    assert with_cloud < 0.025, f"did not fit: {with_cloud * 100:.2f} cm"
    assert shuffled > 2.5 * with_cloud, (
        f"shuffled clouds not clearly worse: {shuffled:.4f} vs {with_cloud:.4f}"
    )
