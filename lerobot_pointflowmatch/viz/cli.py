"""``pfm-view``: look at what the policy sees and plans, in rerun.

A dataset episode (the depth and RGB it recorded, the cloud the policy's pre-processor makes of
them, and with a checkpoint the chunks the policy predicts on them)::

    pfm-view --dataset.root data/pfm_sim_demos --episode 0 \\
        --calibration calibration.json --save episode0.rrd
    pfm-view --dataset.root data/pfm_sim_demos --episode 0 --policy.path outputs/.../pretrained_model

A live rollout of the simulated Panda, driven by a checkpoint or by the scripted expert::

    pfm-view --rollout --robot.task open_drawer --policy.path outputs/.../pretrained_model \\
        --robot.depth_noise medium --steps 80 --save rollout.rrd
    pfm-view --rollout --robot.task close_door --expert --steps 40 --save expert.rrd

Without ``--save`` a viewer is spawned (that needs a display); ``--save out.rrd`` writes a file
to open later with ``rerun out.rrd``. The entity tree is in
:mod:`~lerobot_pointflowmatch.viz.recording`.

Where the cloud comes from: the checkpoint's pre-processor (the points after its last cloud
step, before normalization: exactly what the policy was given) when ``--policy.path`` is set;
else the dataset's own ``observation.pointcloud`` (``pfm-record`` datasets); else the depth
images back-projected with the calibration file's cameras and cropped to ``--crop`` (or to the
simulated task's workspace the calibration names). The crop box drawn is the one used.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_pointflowmatch.envs.depth_noise import LEVELS as DEPTH_NOISE_LEVELS
from lerobot_pointflowmatch.viz.recording import (
    EpisodeRecorder,
    cameras_from_calibration,
    cameras_from_steps,
    to_numpy,
    uncalibrated_cameras,
)

logger = logging.getLogger(__name__)

NO_RETURN_BELOW_M = 0.011  # LeRobot's depth video gives "no return" back as its depth_min, 10 mm
STATE = "observation.state"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pfm-view",
        description="Look at what the policy sees and plans, in rerun.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n", 1)[1],
    )
    source = parser.add_argument_group("dataset episode")
    source.add_argument("--dataset.root", dest="dataset_root", type=Path, help="a LeRobotDataset folder")
    source.add_argument(
        "--dataset.repo_id", dest="repo_id", default=None, help="its id (default local/<folder>)"
    )
    source.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    live = parser.add_argument_group("live rollout of the simulated Panda (pfm_sim_panda)")
    live.add_argument("--rollout", action="store_true", help="run the simulated robot instead of a dataset")
    live.add_argument("--robot.task", dest="task", default="open_drawer")
    live.add_argument("--robot.seed", dest="seed", type=int, default=0)
    live.add_argument(
        "--robot.cameras",
        dest="cameras",
        nargs="+",
        default=None,
        help="scene cameras with RGB and depth (default: the policy's depth cameras, else the four "
        "point-cloud cameras)",
    )
    live.add_argument("--robot.camera_size", dest="camera_size", type=int, default=128, help="pixels")
    live.add_argument("--robot.depth_noise", dest="depth_noise", default="none", choices=DEPTH_NOISE_LEVELS)
    live.add_argument("--steps", type=int, default=None, help="control ticks (default: the episode's limit)")
    live.add_argument("--expert", action="store_true", help="drive with the scripted expert (no checkpoint)")
    common = parser.add_argument_group("both")
    common.add_argument("--policy.path", dest="policy_path", type=Path, default=None, help="a checkpoint")
    common.add_argument("--policy.device", dest="device", default="cpu")
    common.add_argument("--calibration", type=Path, default=None, help="a camera calibration file")
    common.add_argument(
        "--crop",
        type=float,
        nargs=6,
        default=None,
        metavar=("LX", "LY", "LZ", "HX", "HY", "HZ"),
        help="crop box low and high (metres, world frame) for a cloud made from the calibration",
    )
    common.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    common.add_argument(
        "--save", type=Path, default=None, help="write this .rrd instead of spawning a viewer"
    )
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.rollout == (args.dataset_root is not None):
        parser.error("give one of --dataset.root (a dataset episode) and --rollout (the simulated robot).")
    if args.rollout and (args.policy_path is None) == (not args.expert):
        parser.error("a rollout is driven by --policy.path (a checkpoint) or --expert, one of them.")
    try:
        import rerun as rr
    except ImportError:
        parser.error(
            "pfm-view needs rerun-sdk: pip install 'lerobot_policy_pointflowmatch[viz]' "
            "(or 'rerun-sdk>=0.38.1,<0.46')."
        )
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    name = f"pfm_view_{args.task}" if args.rollout else f"pfm_view_{args.dataset_root.name}_{args.episode}"
    stream = rr.RecordingStream(name)
    if args.save is not None:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        stream.save(args.save)
    else:
        stream.spawn()
    try:
        frames = view_rollout(stream, args) if args.rollout else view_dataset(stream, args)
    finally:
        stream.flush()
        stream.disconnect()
    where = f"wrote {args.save}" if args.save is not None else "sent to the viewer"
    logger.info("pfm-view: %d frames %s", frames, where)


# --------------------------------------------------------------------------- the cloud and the policy


class PolicyRunner:
    """A checkpoint run as LeRobot runs it (pre-processor, ``select_action``, post-processor),
    recording what the viewer shows: the cloud before normalization and each predicted chunk."""

    def __init__(self, path: Path, device: str = "cpu"):
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        import lerobot_pointflowmatch  # noqa: F401  (registers the policy and its processor steps)

        config = PreTrainedConfig.from_pretrained(path)
        config.device = device
        self.policy = get_policy_class(config.type).from_pretrained(path, config=config).eval()
        self.pre, self.post = make_pre_post_processors(
            self.policy.config,
            pretrained_path=str(path),
            preprocessor_overrides={"device_processor": {"device": device}},
        )
        self.cloud_key = getattr(self.policy.config, "pointcloud_key", "observation.pointcloud")
        names = [type(s).__name__ for s in self.pre.steps]
        self.normalizer_index = (
            names.index("NormalizerProcessorStep") if "NormalizerProcessorStep" in names else None
        )
        crop = next((s for s in self.pre.steps if type(s).__name__ == "PointCloudCropStep"), None)
        self.crop_box = None if crop is None else (crop.low, crop.high)
        self._chunks: list[torch.Tensor] = []
        predict = self.policy.predict_action_chunk

        def capture(batch, *args, **kwargs):  # select_action predicts through this attribute
            chunk = predict(batch, *args, **kwargs)
            self._chunks.append(chunk)
            return chunk

        self.policy.predict_action_chunk = capture

    @property
    def action_layout(self):
        from lerobot_pointflowmatch.geometry.layout import ActionLayout

        try:
            from lerobot_pointflowmatch.policy.features import action_layout

            return action_layout(self.policy.config)
        except (AttributeError, ValueError):
            action = self.policy.config.output_features["action"]
            return ActionLayout.euclidean(action.shape[0])

    def reset(self) -> None:
        self.policy.reset()

    def act(self, observation: dict[str, Any]):
        """(action (A,), cloud (N, C) world frame or None, chunk (H, A) or None) for one frame."""
        transitions = list(self.pre.step_through(dict(observation)))
        cloud = None
        if self.normalizer_index is not None:
            before = transitions[self.normalizer_index]  # the input of the normalizer step
            cloud = (before.get("observation") or {}).get(self.cloud_key)
        processed = self.pre.to_output(transitions[-1])
        self._chunks.clear()
        with torch.no_grad():
            action = self.post(self.policy.select_action(processed))
        chunk = self.post(self._chunks[-1]) if self._chunks else None
        return (
            to_numpy(action).reshape(-1),
            None if cloud is None else to_numpy(cloud)[0],
            None if chunk is None else to_numpy(chunk)[0],
        )


class CalibrationCloud:
    """The cloud of the calibration's cameras: their depth back-projected (world frame), cropped."""

    def __init__(self, calibration, crop_box=None, keys=None):
        from lerobot_pointflowmatch.processor.config import calibration_cameras
        from lerobot_pointflowmatch.processor.pointcloud_steps import (
            DepthToPointCloudStep,
            PointCloudCropStep,
        )

        cameras = [
            dataclasses.replace(camera, depth_channel=True)  # LeRobot's (1, H, W) depth images
            for camera in calibration_cameras(calibration)
            if keys is None or camera.depth_key in keys
        ]
        units = {c.depth_unit_m for c in calibration.cameras.values()}
        self.steps = []
        if cameras:
            self.steps.append(
                DepthToPointCloudStep(cameras=cameras, depth_scale=units.pop(), min_depth=NO_RETURN_BELOW_M)
            )
            if crop_box is not None:
                self.steps.append(PointCloudCropStep(low=tuple(crop_box[0]), high=tuple(crop_box[1])))

    def __call__(self, observation: dict[str, Any]) -> np.ndarray | None:
        if not self.steps:
            return None
        data = {k: torch.as_tensor(v) for k, v in observation.items() if k.startswith("observation.images.")}
        for step in self.steps:
            data = step.observation(data)
        return to_numpy(data["observation.pointcloud"])[0]


def task_crop_box(calibration) -> tuple[list[float], list[float]] | None:
    """The simulated task's cloud crop (its workspace, floor raised to clear the table) when the
    calibration file was written by ``pfm_sim_panda`` (its ``method`` names the task)."""
    task = (calibration.method or {}).get("task") if calibration is not None else None
    if not task:
        return None
    from lerobot_pointflowmatch.envs.cloud_settings import TABLE_CLEARANCE
    from lerobot_pointflowmatch.envs.panda.scene import SceneConfig
    from lerobot_pointflowmatch.envs.panda.tasks import make_task

    workspace = make_task(task).info.workspace
    low, high = list(map(float, workspace.low)), list(map(float, workspace.high))
    low[2] = max(low[2], SceneConfig().table_top_z + TABLE_CLEARANCE)
    return low, high


def crop_from_args(args) -> tuple[list[float], list[float]] | None:
    return None if args.crop is None else (list(args.crop[:3]), list(args.crop[3:]))


# --------------------------------------------------------------------------- dataset episode


def view_dataset(stream, args) -> int:
    """Log one dataset episode; returns the frames logged."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_pointflowmatch.calibration.calibration_file import load_calibration
    from lerobot_pointflowmatch.geometry.layout import ActionLayout, action_names

    root = args.dataset_root
    dataset = LeRobotDataset(args.repo_id or f"local/{root.name}", root=root, episodes=[args.episode])
    features = dataset.meta.features
    keys = list(features)
    calibration = load_calibration(args.calibration) if args.calibration else None
    runner = PolicyRunner(args.policy_path, args.device) if args.policy_path else None

    cameras = cameras_from_calibration(calibration, keys) if calibration else []
    if runner is not None and not cameras:
        cameras = [c for c in cameras_from_steps(runner.pre.steps, keys) if c.depth_key in keys]
    cameras += uncalibrated_cameras([k for k in keys if k.startswith("observation.images.")], cameras)
    if runner is not None:
        crop_box, cloud_of = runner.crop_box, None
    else:
        crop_box = crop_from_args(args) or task_crop_box(calibration)
        recorded = "observation.pointcloud" in keys
        cloud_of = None if recorded or calibration is None else CalibrationCloud(calibration, crop_box, keys)
        if recorded:
            crop_box = crop_from_args(args)  # the recorded cloud is already cropped
    state_names = action_names(features.get(STATE, {}))
    names = action_names(features.get("action", {}))
    recorder = EpisodeRecorder(
        stream,
        cameras,
        action_layout=runner.action_layout if runner else (ActionLayout.from_names(names) if names else None),
        state_layout=ActionLayout.from_names(state_names) if state_names else None,
    )
    recorder.log_static(crop_box)
    if runner is not None:
        runner.reset()
    count = len(dataset) if args.max_frames is None else min(len(dataset), args.max_frames)
    actions = []
    for i in range(count):
        item = dataset[i]
        if "action" in item:
            actions.append(to_numpy(item["action"]))
        observation = {k: v for k, v in item.items() if k.startswith("observation.")}
        chunk = None
        if runner is not None:
            _, cloud, chunk = runner.act(observation | {"task": item.get("task", "")})
        elif cloud_of is not None:
            cloud = cloud_of(observation)
        else:
            cloud = observation.get("observation.pointcloud")
        recorder.log_frame(int(item["frame_index"]), observation, cloud=cloud, chunk=chunk)
    if actions:
        recorder.log_recorded_actions(np.stack(actions))
    return count


# --------------------------------------------------------------------------- live rollout


def robot_frame(observation: dict[str, Any], robot) -> dict[str, torch.Tensor]:
    """A robot observation in a dataset frame's layout: ``observation.state`` (10,), RGB (3, H, W)
    in [0, 1], depth (1, H, W) float millimetres."""
    from lerobot_pointflowmatch.geometry.layout import EE_NAMES

    frame = {STATE: torch.tensor([observation[n] for n in EE_NAMES], dtype=torch.float32)}
    for key, shape in robot.observation_features.items():
        if not isinstance(shape, tuple):
            continue
        image = np.asarray(observation[key])
        if shape[-1] == 1:
            frame[f"observation.images.{key}"] = torch.from_numpy(image.astype(np.float32)).permute(2, 0, 1)
        else:
            frame[f"observation.images.{key}"] = torch.from_numpy(image).permute(2, 0, 1).float() / 255
    return frame


def rollout_cameras(args, runner: PolicyRunner | None) -> list[str]:
    if args.cameras:
        return list(args.cameras)
    if runner is not None:
        from lerobot_pointflowmatch.viz.recording import camera_name

        names = [camera_name(c.depth_key) for c in cameras_from_steps(runner.pre.steps)]
        if names:
            return names
    from lerobot_pointflowmatch.envs.cloud_settings import DEFAULT_CAMERAS

    return list(DEFAULT_CAMERAS)


def view_rollout(stream, args) -> int:
    """Run the simulated Panda for one episode (or ``--steps``) and log every tick."""
    from lerobot.robots import make_robot_from_config

    from lerobot_pointflowmatch.geometry.layout import EE_LAYOUT, EE_NAMES
    from lerobot_pointflowmatch.robots.pfm_sim_panda import PfmSimCameraConfig, PfmSimPandaConfig

    runner = PolicyRunner(args.policy_path, args.device) if args.policy_path else None
    size = args.camera_size
    cameras = {
        name: PfmSimCameraConfig(width=size, height=size, use_depth=True)
        for name in rollout_cameras(args, runner)
    }
    config = PfmSimPandaConfig(task=args.task, cameras=cameras, seed=args.seed, depth_noise=args.depth_noise)
    robot = make_robot_from_config(config)
    teleop = None
    try:
        robot.connect()
        calibration = robot.camera_calibration()
        crop_box = (
            runner.crop_box if runner is not None else crop_from_args(args) or task_crop_box(calibration)
        )
        cloud_of = None if runner is not None else CalibrationCloud(calibration, crop_box)
        views = cameras_from_calibration(calibration)
        moving = [f"observation.images.{k}" for k in cameras if k not in calibration.cameras]
        moving += [f"observation.images.{k}_depth" for k in cameras if k not in calibration.cameras]
        recorder = EpisodeRecorder(
            stream,
            views + uncalibrated_cameras(moving),
            action_layout=runner.action_layout if runner else EE_LAYOUT,
            state_layout=EE_LAYOUT,
        )
        recorder.log_static(crop_box)
        if runner is None:
            from lerobot.teleoperators import make_teleoperator_from_config

            from lerobot_pointflowmatch.teleoperators.pfm_sim_expert import PfmSimExpertConfig

            teleop = make_teleoperator_from_config(PfmSimExpertConfig(robot_id=robot.id))
            teleop.connect()
        else:
            runner.reset()
        steps = args.steps if args.steps is not None else robot.episode_length
        if args.max_frames is not None:
            steps = min(steps, args.max_frames)
        tick = 0
        while tick < steps and not robot.episode_ended:
            frame = robot_frame(robot.get_observation(), robot)
            chunk = None
            if runner is not None:
                action, cloud, chunk = runner.act(frame | {"task": robot.task_description})
                command = dict(zip(EE_NAMES, map(float, action), strict=True))
            else:
                cloud = cloud_of(frame)
                command = teleop.get_action()
            recorder.log_frame(tick, frame, cloud=cloud, chunk=chunk)
            robot.send_action(command)
            tick += 1
        outcome = robot.episode_outcome
        logger.info("pfm-view: %s after %d ticks (success: %s)", outcome.end, outcome.steps, outcome.success)
        return tick
    finally:
        if teleop is not None:
            teleop.disconnect()
        robot.disconnect()


if __name__ == "__main__":
    main(sys.argv[1:])
