"""Action layouts: the spelling, what a dataset's names declare, and the errors that name the problem."""

from __future__ import annotations

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from policy_helpers import tiny_config

from lerobot_pointflowmatch import PointFlowMatchConfig, PointFlowMatchPolicy
from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.flows import SO3CFMConfig
from lerobot_pointflowmatch.geometry.layout import (
    EE_LAYOUT,
    EE_NAMES,
    EE_SPEC,
    ActionLayout,
    LayoutError,
    action_names,
)
from lerobot_pointflowmatch.processor.steps import ActionLayoutStep

SO101_NAMES = [
    f"{j}.pos" for j in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
]
SO101_NAMES.append("gripper.pos")
ALOHA_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")
ALOHA_NAMES = [f"{side}_{joint}" for side in ("left", "right") for joint in ALOHA_JOINTS]
BIMANUAL_SPEC = ", ".join(
    f"{side}_xyz:3, {side}_rot6d:rot6d, {side}_gripper:gripper" for side in ("left", "right")
)


@pytest.mark.parametrize(
    "spec, widths, kinds",
    [
        (EE_SPEC, [3, 6, 1], ["euclidean", "rot6d", "gripper"]),
        ("joints:6", [6], ["euclidean"]),
        ("delta_xyz:3, gripper", [3, 1], ["euclidean", "gripper"]),
        (BIMANUAL_SPEC, [3, 6, 1] * 2, ["euclidean", "rot6d", "gripper"] * 2),
        ("xyz:3*10, rot6d*10, gripper*1", [3, 6, 1], ["euclidean", "rot6d", "gripper"]),
    ],
)
def test_spelling_round_trips(spec, widths, kinds):
    layout = ActionLayout.parse(spec)
    assert [b.width for b in layout.blocks] == widths and [b.kind for b in layout.blocks] == kinds
    assert layout.dim == sum(widths) and ActionLayout.parse(layout.spec()) == layout
    starts = [b.start for b in layout.blocks]
    assert starts == [sum(widths[:i]) for i in range(len(widths))]  # end to end, no gaps


def test_default_weights_are_the_papers_ratio_and_explicit_weights_win():
    # xyz : rot6d : gripper = 10 : 10 : 1 per dimension (the loss is a weighted mean: ratios matter).
    torch.testing.assert_close(EE_LAYOUT.weights(), torch.tensor([1.0] * 9 + [0.1]))
    weighted = ActionLayout.parse("xyz:3*2, rot6d*3, gripper*5")
    torch.testing.assert_close(weighted.weights(), torch.tensor([2.0] * 3 + [3.0] * 6 + [5.0]))
    assert weighted.spec() == "xyz:3*2, rot6d*3, gripper*5"


def test_two_bare_blocks_of_a_kind_get_distinct_names():
    layout = ActionLayout.parse("a:3, rot6d, gripper, b:3, rot6d, gripper")
    assert [b.name for b in layout.blocks] == ["a", "rot6d", "gripper", "b", "rot6d_2", "gripper_2"]


@pytest.mark.parametrize(
    "names, spec",
    [
        (EE_NAMES, EE_SPEC),
        (SO101_NAMES, "action:6"),  # no rotation, no gripper_open: every dim Euclidean
        (ALOHA_NAMES, "action:14"),
        ([f"left_{n}" for n in EE_NAMES] + [f"right_{n}" for n in EE_NAMES], BIMANUAL_SPEC),
        (["dx", "dy", "dz", "gripper_open"], "dxyz:3, gripper"),
        (["a", "b", "gripper_open", "c"], "euclidean0:2, gripper, euclidean1:1"),
    ],
)
def test_dataset_names_declare_the_layout(names, spec):
    assert ActionLayout.from_names(names).spec() == spec


def test_feature_names_in_lists_or_groups():
    assert action_names({"names": list(EE_NAMES)}) == list(EE_NAMES)
    assert action_names({"names": {"motors": SO101_NAMES}}) == SO101_NAMES
    assert action_names({"names": None}) is None


@pytest.mark.parametrize(
    "spec, message",
    [
        ("", "empty"),
        ("xyz", "Block 'xyz': expected 'NAME:WIDTH'"),
        (":3", "needs a name"),
        ("q:quat", "Block 'q:quat': expected"),
        ("a:3, a:2", "'a' is used twice"),
        ("a:0", "width 0"),
        ("rot6d*x", "weight 'x' is not a number"),
        ("a:3*-1", "loss weight -1.0"),
        ("a:3*0", "at least one must count"),
    ],
)
def test_bad_spellings_name_the_block(spec, message):
    with pytest.raises(LayoutError, match=message):
        ActionLayout.parse(spec)


def test_a_rot6d_block_must_be_6_wide():
    with pytest.raises(LayoutError, match="kind rot6d must be 6 wide, got 5"):
        ActionLayout.from_blocks([("r", "rot6d", 5, 1.0)])


# ------------------------------------------------------------------ policy config
def joint_config(action_dim: int = 6, **overrides) -> PointFlowMatchConfig:
    """tiny_config with a joint-space action and state of ``action_dim``."""
    config = tiny_config(**({"action_layout": ""} | overrides))
    config.input_features["observation.state"] = PolicyFeature(FeatureType.STATE, (action_dim,))
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (action_dim,))}
    return config


def test_an_undeclared_layout_is_all_euclidean():
    config = joint_config()
    config.validate_features()
    assert config.action_layout == ""  # validate_features only checks
    policy = PointFlowMatchPolicy(config)
    assert config.action_layout == "action:6"  # resolved when the policy is built, saved with it
    assert policy.model.velocity_net.final[-1].out_channels == 6


def test_layout_widths_must_add_up_to_the_action():
    config = joint_config(action_layout="xyz:3, rot6d")
    with pytest.raises(ValueError, match=r"'xyz:3, rot6d' covers 9 dims \(3 \+ 6\) but 'action' has 6"):
        config.validate_features()


def test_a_bad_layout_is_a_config_time_error():
    with pytest.raises(ConfigError, match="action_layout='q:quat'"):
        PointFlowMatchConfig(action_layout="q:quat")


def test_cfm_so3_refuses_a_layout_without_rotations():
    with pytest.raises(ConfigError, match="cfm_so3 flows the rot6d blocks .* 'joints:6' has none"):
        PointFlowMatchConfig(objective="cfm_so3", action_layout="joints:6")
    config = joint_config(objective="cfm_so3")  # undeclared: all Euclidean, found when the features are
    with pytest.raises(ValueError, match="'action:6' has none"):
        config.validate_features()


def test_dataset_metadata_declares_the_layout_unless_the_config_does():
    features = {"action": {"dtype": "float32", "shape": (10,), "names": list(EE_NAMES)}}
    config = tiny_config(action_layout="")
    config.declare_layout_from_features(features)
    assert config.action_layout == EE_SPEC
    declared = tiny_config(action_layout="pose:10")
    declared.declare_layout_from_features(features)
    assert declared.action_layout == "pose:10"  # the user's declaration wins


@pytest.mark.parametrize(
    "objective, out_channels",
    [("cfm", 20), ("ddim", 20), ("cfm_so3", 20), ("cfm_so3_velocity", 14)],
)
def test_bimanual_layout_sizes_the_network_and_logs_each_block(objective, out_channels):
    """cfm_so3 predicting velocities outputs an angular velocity (3) per rot6d block (6)."""
    chosen = SO3CFMConfig(prediction_type="velocity") if objective == "cfm_so3_velocity" else objective
    config = joint_config(20, action_layout=BIMANUAL_SPEC, objective=chosen)
    policy = PointFlowMatchPolicy(config)
    assert policy.model.velocity_net.final[-1].out_channels == out_channels
    rot = torch.linalg.qr(torch.randn(2, 8, 2, 3, 3)).Q  # real rotations for cfm_so3's check
    rot6d = rot[..., :2].transpose(-1, -2).flatten(-2)  # (2, 8, 2, 6)
    actions = torch.cat(
        [torch.rand(2, 8, 3), rot6d[:, :, 0], torch.rand(2, 8, 4), rot6d[:, :, 1], torch.rand(2, 8, 1)], -1
    )
    batch = {
        "observation.state": torch.rand(2, 2, 20),
        "observation.pointcloud": torch.rand(2, 2, 128, 3),
        "action": actions,
    }
    loss, info = policy.forward(batch)
    rotation = "rotvec" if objective == "cfm_so3_velocity" else "rot6d"
    assert bool(torch.isfinite(loss))
    assert set(info) == {
        f"loss_{side}_{part}" for side in ("left", "right") for part in ("xyz", rotation, "gripper")
    }


# ------------------------------------------------------------------ post-processor
def test_post_processor_step_validates_every_block():
    step = ActionLayoutStep(layout=BIMANUAL_SPEC, gripper_ranges=[(0.0, 1.0), (-1.0, 1.0)])
    action = torch.randn(64, 20, generator=torch.Generator().manual_seed(0)) * 3
    out = step.action(action)
    layout = ActionLayout.parse(BIMANUAL_SPEC)
    for block in layout.blocks:
        part = out[:, block.dims]
        if block.kind == "euclidean":
            torch.testing.assert_close(part, action[:, block.dims])  # passed on as it is
        elif block.kind == "rot6d":
            a, b = part[:, :3], part[:, 3:]
            torch.testing.assert_close(a.norm(dim=-1), torch.ones(64))
            torch.testing.assert_close(b.norm(dim=-1), torch.ones(64))
            torch.testing.assert_close((a * b).sum(-1), torch.zeros(64), atol=1e-5, rtol=0)
    assert 0 <= out[:, 9].min() and out[:, 9].max() <= 1
    assert -1 <= out[:, 19].min() and out[:, 19].max() <= 1
    with pytest.raises(ValueError, match="has 2 gripper block"):
        ActionLayoutStep(layout=BIMANUAL_SPEC, gripper_ranges=[(0.0, 1.0)])
    with pytest.raises(ValueError, match="has 20 dims"):
        step.action(torch.zeros(1, 10))


def test_gripper_range_defaults_to_the_demos_range():
    from policy_helpers import build, episode_samples

    config = joint_config(4, action_layout="delta_xyz:3, gripper")
    samples = episode_samples(range(2), tiny_config())
    samples = {
        "observation.state": samples["observation.state"][..., :4],
        "observation.pointcloud": samples["observation.pointcloud"],
        "action": torch.cat([samples["action"][..., :3], samples["action"][..., 9:] * 2 - 1], -1),  # [-1, 1]
    }
    _, _, post = build(config, samples)
    out = post(torch.tensor([[0.0, 0.0, 0.0, 5.0], [0.0, 0.0, 0.0, -5.0]]))
    assert out[:, 3].tolist() == pytest.approx(
        [float(samples["action"][..., 3].max()), float(samples["action"][..., 3].min())]
    )
