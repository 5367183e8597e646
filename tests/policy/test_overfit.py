"""The policy must use the point cloud.

Data: scenes of the synthetic reach task, all starting from the same state, each seen
through many independently sampled clouds; the target is the expert's first action
chunk, which depends only on where the cube sits. The policy must fit it, and must do
clearly worse when the clouds are shuffled across samples (so they carry no information).
The SO(3) CFM and DDIM objectives must fit the same target as well as the Euclidean CFM, and
the policy must learn a joint-space version of it (an SO-101-like arm's 5 joints in degrees and a
gripper in 0..100, no rotation block): a non-end-effector layout is learned, not just accepted.
"""

from __future__ import annotations

import pytest
import roma
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from policy_helpers import build, episode_samples, tiny_config, train

from lerobot_pointflowmatch.geometry.rotations import rot6d_to_matrix

SCENES = range(8)
STEPS = 700
# DDIM's epsilon regression converges more slowly than the CPU preset's sample-prediction
# CFM: after 700 steps it was at 3.5 cm.
STEPS_PER_OBJECTIVE = {"ddim": 2 * STEPS}
BATCH = 64
# After 700 steps the joint-space case was at 0.14 deg (mean chunk 10.4, shuffled clouds 12.5).
JOINT_STEPS = 300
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


def rotation_errors_deg(rot6d, truth_rot6d) -> tuple[float, float]:
    """Mean geodesic error (degrees) of ``rot6d`` against ``truth_rot6d`` (M, H, 6), and that
    of always predicting the truth's chordal mean chunk."""
    truth = rot6d_to_matrix(truth_rot6d.double())
    mean_chunk = roma.special_procrustes(truth.mean(0))

    def error(r):
        return torch.rad2deg(roma.rotmat_geodesic_distance(r, truth)).mean().item()

    return error(rot6d_to_matrix(rot6d.double())), error(mean_chunk.expand_as(truth))


def trained_error(shuffle_clouds: bool, objective: str = "cfm") -> tuple[float, float, float, float]:
    """Mean xyz error (metres) over the chunk after training, the error of always
    predicting the mean chunk, and the same two for the rotation (degrees)."""
    config = tiny_config(horizon=16, optimizer_lr=2e-3, objective=objective)
    data = first_chunk_data(config)
    policy, pre, post = build(config, data)
    processed = pre(dict(data))
    batches = {k: processed[k] for k in KEYS}
    if shuffle_clouds:
        perm = torch.randperm(len(batches["action"]), generator=torch.Generator().manual_seed(1))
        batches["observation.pointcloud"] = batches["observation.pointcloud"][perm]
    train(policy, batches, steps=STEPS_PER_OBJECTIVE.get(objective, STEPS), batch_size=BATCH)
    torch.manual_seed(0)
    chunk = policy.inference_model.generate(
        processed["observation.state"], processed["observation.pointcloud"], policy.config.num_inference_steps
    )
    actions = post(chunk)
    truth = data["action"][..., :3]
    error = (actions[..., :3] - truth).norm(dim=-1).mean().item()
    mean_error = (truth - truth.mean(0)).norm(dim=-1).mean().item()
    return error, mean_error, *rotation_errors_deg(actions[..., 3:9], data["action"][..., 3:9])


def test_fits_a_target_only_the_cloud_reveals():
    with_cloud, mean_error, _, _ = trained_error(shuffle_clouds=False)
    shuffled, _, _, _ = trained_error(shuffle_clouds=True)
    print(
        f"chunk xyz error: real clouds {with_cloud * 100:.2f} cm, shuffled {shuffled * 100:.2f} cm, "
        f"mean chunk {mean_error * 100:.2f} cm"
    )
    assert with_cloud < 0.025, f"did not fit: {with_cloud * 100:.2f} cm"
    assert shuffled > 2.5 * with_cloud, (
        f"shuffled clouds not clearly worse: {shuffled:.4f} vs {with_cloud:.4f}"
    )


@pytest.mark.parametrize("objective", ["cfm_so3", "ddim"])
def test_other_objectives_fit_the_same_target(objective):
    """The xyz bar of the Euclidean CFM test; the orientation (which only yaw varies, by
    scene) clearly better than the mean chunk's."""
    error, mean_error, rotation_error, mean_rotation_error = trained_error(False, objective)
    print(
        f"{objective}: chunk xyz error {error * 100:.2f} cm (mean chunk {mean_error * 100:.2f} cm), "
        f"rotation error {rotation_error:.2f} deg (mean chunk {mean_rotation_error:.2f} deg)"
    )
    assert error < 0.025, f"{objective} did not fit: {error * 100:.2f} cm"
    assert rotation_error < 0.75 * mean_rotation_error, (
        f"{objective} did not fit the orientation: {rotation_error:.2f} deg vs the mean chunk's "
        f"{mean_rotation_error:.2f} deg"
    )


def to_joint_space(ee: torch.Tensor) -> torch.Tensor:
    """A smooth, fixed map of (..., 10) end-effector poses to an SO-101-like (..., 6) joint
    vector: 5 joints in degrees (a random mixing of xyz and the yaw's cos / sin through tanh,
    as an inverse kinematics would be) and the gripper in 0..100."""
    weights = torch.randn(5, 5, generator=torch.Generator().manual_seed(7))
    features = torch.cat([(ee[..., :3] - torch.tensor([0.5, 0.0, 0.2])) * 4, ee[..., 3:5]], dim=-1)
    joints = 90 * torch.tanh(features @ weights.T / 2)
    return torch.cat([joints, 100 * ee[..., 9:]], dim=-1)


def trained_joint_error(shuffle_clouds: bool) -> tuple[float, float]:
    """Mean absolute joint error (degrees) over the chunk after training on the joint-space
    target, and that of always predicting the mean chunk."""
    config = tiny_config(horizon=16, optimizer_lr=2e-3, action_layout="")  # undeclared: all Euclidean
    config.input_features["observation.state"] = PolicyFeature(FeatureType.STATE, (6,))
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (6,))}
    ee = first_chunk_data(config)
    data = {
        "observation.state": to_joint_space(ee["observation.state"]),
        "observation.pointcloud": ee["observation.pointcloud"],
        "action": to_joint_space(ee["action"]),
    }
    policy, pre, post = build(config, data)
    assert config.action_layout == "action:6"
    processed = pre(dict(data))
    batches = {k: processed[k] for k in KEYS}
    if shuffle_clouds:
        perm = torch.randperm(len(batches["action"]), generator=torch.Generator().manual_seed(1))
        batches["observation.pointcloud"] = batches["observation.pointcloud"][perm]
    train(policy, batches, steps=JOINT_STEPS, batch_size=BATCH)
    torch.manual_seed(0)
    chunk = policy.inference_model.generate(
        processed["observation.state"], processed["observation.pointcloud"], policy.config.num_inference_steps
    )
    truth = data["action"][..., :5]
    error = (post(chunk)[..., :5] - truth).abs().mean().item()
    return error, (truth - truth.mean(0)).abs().mean().item()


def test_learns_a_joint_space_layout_from_the_cloud():
    with_cloud, mean_error = trained_joint_error(shuffle_clouds=False)
    shuffled, _ = trained_joint_error(shuffle_clouds=True)
    print(
        f"chunk joint error: real clouds {with_cloud:.2f} deg, shuffled {shuffled:.2f} deg, "
        f"mean chunk {mean_error:.2f} deg"
    )
    assert with_cloud < 0.25 * mean_error, (
        f"did not fit: {with_cloud:.2f} deg vs the mean chunk's {mean_error:.2f}"
    )
    assert shuffled > 2.5 * with_cloud, (
        f"shuffled clouds not clearly worse: {shuffled:.2f} vs {with_cloud:.2f} deg"
    )
