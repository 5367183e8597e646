"""What users and robots really pass: float64/float16 arrays with or without a batch dim are
accepted; wrong widths, empty clouds, impossible cameras and non-finite actions are errors that
name the key or the problem (never a crash deep inside torch or a silent wrong answer)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from policy_helpers import N_POINTS, build, episode_samples, tiny_config

from lerobot_pointflowmatch.geometry.pointcloud import EmptyPointCloudError
from lerobot_pointflowmatch.processor import pointcloud_steps as steps
from lerobot_pointflowmatch.processor.steps import PointCloudInputStep

KEY = "observation.pointcloud"


@pytest.fixture(scope="module")
def policy_and_processors():
    config = tiny_config()
    policy, pre, post = build(config, episode_samples(range(2), config))
    return policy.eval(), pre, post


def cloud_like(kind: str, dtype):
    cloud = np.random.default_rng(0).uniform(-0.3, 0.3, (N_POINTS, 3)).astype(dtype)
    return cloud if kind == "numpy" else torch.from_numpy(cloud)


@pytest.mark.parametrize("kind", ["numpy", "torch"])
@pytest.mark.parametrize("dtype", [np.float64, np.float16, np.float32])
@pytest.mark.parametrize("batched", [False, True])
def test_any_float_dtype_array_or_tensor_with_or_without_batch(policy_and_processors, kind, dtype, batched):
    policy, pre, post = policy_and_processors
    state, cloud = np.zeros(10, dtype=dtype), cloud_like("numpy", dtype)
    if batched:
        state, cloud = state[None], cloud[None]
    if kind == "torch":
        state, cloud = torch.from_numpy(state), torch.from_numpy(cloud)
    policy.reset()
    processed = pre({"observation.state": state, KEY: cloud})
    assert processed["observation.state"].dtype == processed[KEY].dtype == torch.float32
    action = post(policy.select_action(processed))
    assert action.shape == (1, 10) and action.dtype == torch.float32 and bool(torch.isfinite(action).all())


def test_a_state_of_the_wrong_width_names_the_key_and_both_shapes(policy_and_processors):
    _, pre, _ = policy_and_processors
    with pytest.raises(ValueError, match=r"'observation.state' has shape \(9,\); the policy expects \(10,\)"):
        pre({"observation.state": torch.zeros(9), KEY: cloud_like("torch", np.float32)})


def test_the_post_processor_rejects_non_finite_actions(policy_and_processors):
    _, _, post = policy_and_processors
    action = torch.zeros(2, 10)
    action[1, 4] = float("nan")
    with pytest.raises(ValueError, match=r"'action' has NaN or infinite values \(1 of 2 actions\)"):
        post(action)


def test_a_nan_in_a_training_batch_is_refused_by_the_pre_processor(policy_and_processors):
    """The pre-processor is the one check of the values: the policy's forward does not scan them."""
    _, pre, _ = policy_and_processors
    batch = {
        "observation.state": torch.zeros(2, 2, 10),
        KEY: torch.rand(2, 2, N_POINTS, 3) * 0.3,
        "action": torch.zeros(2, 8, 10),
    }
    for key, message in (
        ("observation.state", r"'observation.state' has NaN or infinite values \(1 of 4 frames"),
        (KEY, rf"'{KEY}' contains 1 points with NaN or infinite coordinates"),
        ("action", r"'action' has NaN or infinite values \(1 of 16 actions"),
    ):
        bad = {k: v.clone() for k, v in batch.items()}
        bad[key][1, 0, 3] = float("nan")
        with pytest.raises(ValueError, match=message):
            pre(bad)


LAYOUT_NAMED = r"the layout 'xyz:3, rot6d, gripper' \(10 wide: xyz 3 \+ rot6d 6 \+ gripper 1\)"


@pytest.mark.parametrize("width", [9, 11])
def test_an_action_of_the_wrong_width_is_refused_naming_the_layout(policy_and_processors, width):
    """Before LeRobot's (un)normalizer, which would say "The size of tensor a (9) must match ..."."""
    _, pre, post = policy_and_processors
    with pytest.raises(ValueError, match=rf"'action' has shape \(2, {width}\); .*{LAYOUT_NAMED}"):
        post(torch.zeros(2, width))
    training = {
        "observation.state": torch.zeros(2, 2, 10),
        KEY: torch.rand(2, 2, N_POINTS, 3),
        "action": torch.zeros(2, 8, width),
    }
    with pytest.raises(ValueError, match=rf"'action' has shape \(2, 8, {width}\); .*{LAYOUT_NAMED}"):
        pre(training)


@pytest.fixture(scope="module")
def so3_post():
    """A post-processor whose rot6d block reaches ActionLayoutStep as the network gives it
    (cfm_so3 leaves rotations unnormalized), so a zero network output is a zero rot6d."""
    config = tiny_config(objective="cfm_so3")
    return build(config, episode_samples(range(2), config))[2]


DEGENERATE_ROT6D = {
    "zero": [0.0] * 6,
    "first vector zero": [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    "second vector zero": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "parallel": [1.0, 0.0, 0.0, -2.0, 0.0, 0.0],
    "nearly parallel": [0.0, 1.0, 0.0, 0.0, 1.0, 1e-6],
}


@pytest.mark.parametrize("rot6d", DEGENERATE_ROT6D.values(), ids=DEGENERATE_ROT6D.keys())
def test_a_degenerate_rot6d_never_leaves_the_post_processor(so3_post, rot6d):
    action = torch.zeros(2, 10)
    action[:, 3:9] = torch.tensor([[1.0, 0, 0, 0, 1, 0], rot6d])
    with pytest.raises(
        ValueError, match=r"'action' block 'rot6d' \(rot6d, dims 3..8\) is not a rotation in 1 of 2"
    ):
        so3_post(action)
    action[1, 3:9] = torch.tensor([1.0, 0, 0, 0, 1, 0]) * 1e-3  # short but well formed: a rotation
    out = so3_post(action)
    torch.testing.assert_close(out[:, 3:9], torch.tensor([[1.0, 0, 0, 0, 1, 0]] * 2))


EMPTY_STEPS = [
    PointCloudInputStep(allow_missing_points=True),
    steps.PointCloudCropStep(low=(-1, -1, -1), high=(1, 1, 1)),
    steps.VoxelDownsampleStep(voxel_size=0.01),
    steps.StatisticalOutlierRemovalStep(num_neighbors=4),
    steps.PointCloudSampleStep(num_points=8),
]


@pytest.mark.parametrize("step", EMPTY_STEPS, ids=lambda s: type(s).__name__)
def test_every_step_on_its_own_refuses_an_empty_cloud(step):
    with pytest.raises(ValueError, match=rf"'{KEY}' is an empty point cloud \(shape \(1, 0, 3\)\)") as error:
        step.observation({KEY: torch.zeros(1, 0, 3)})
    if not isinstance(step, PointCloudInputStep):
        assert isinstance(error.value, EmptyPointCloudError)


K = [[100.0, 0, 16], [0, 100.0, 16], [0, 0, 1]]
POSE = np.eye(4).tolist()


@pytest.mark.parametrize(
    "shape, channel",
    [((0, 0), False), ((0, 32), False), ((32, 0), False), ((1, 0, 0), True), ((4, 0, 0), False)],
)
def test_an_empty_depth_image_names_the_camera(shape, channel):
    camera = steps.DepthCamera(
        "observation.images.front_depth", intrinsics=K, cam_to_world=POSE, depth_channel=channel
    )
    step = steps.DepthToPointCloudStep(cameras=[camera])
    with pytest.raises(
        EmptyPointCloudError, match=r"camera 'observation.images.front_depth' gave an empty depth image"
    ):
        step.observation({"observation.images.front_depth": torch.zeros(shape)})


def test_a_depth_feature_without_pixels_is_refused_by_the_config_naming_the_camera():
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_pointflowmatch import PointFlowMatchConfig
    from lerobot_pointflowmatch.processor.config import PointCloudProcessingConfig

    camera = steps.DepthCamera("observation.images.front_depth", intrinsics=K, cam_to_world=POSE)
    config = PointFlowMatchConfig(cloud=PointCloudProcessingConfig(cameras=[camera], num_points=32))
    config.input_features = {
        "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
        "observation.images.front_depth": PolicyFeature(FeatureType.VISUAL, (1, 0, 0)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    with pytest.raises(
        ValueError, match=r"camera 'observation.images.front_depth': its depth feature has shape"
    ):
        config.validate_features()


@pytest.mark.parametrize(
    "intrinsics, cam_to_world, message",
    [
        ([[0.0, 0, 16], [0, 100.0, 16], [0, 0, 1]], POSE, "positive focal lengths"),
        ([[100.0, 0, 16], [0, -5.0, 16], [0, 0, 1]], POSE, "positive focal lengths"),
        (K, (np.eye(4) * 2).tolist(), "must be a rigid transform"),  # a scaled "rotation"
        (K, np.diag([1.0, 1.0, -1.0, 1.0]).tolist(), "must be a rigid transform"),  # a reflection
        (K, [[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "must be a rigid transform"),
    ],
)
def test_impossible_cameras_are_refused_by_name(intrinsics, cam_to_world, message):
    with pytest.raises(ValueError, match=rf"camera 'observation.depth' .*{message}"):
        steps.DepthCamera("observation.depth", intrinsics=intrinsics, cam_to_world=cam_to_world)
    # The same check applies to matrices that arrive with the observation (a moving camera).
    step = steps.DepthToPointCloudStep(
        cameras=[
            steps.DepthCamera(
                "observation.depth", intrinsics_key="observation.K", cam_to_world_key="observation.T"
            )
        ]
    )
    observation = {
        "observation.depth": torch.ones(32, 32),
        "observation.K": torch.tensor(intrinsics),
        "observation.T": torch.tensor(cam_to_world),
    }
    with pytest.raises(ValueError, match=message):
        step.observation(observation)
