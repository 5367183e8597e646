"""Refuse ``--robot.type=sim --robot.env.type=panda_pointcloud`` while LeRobot parses it.

LeRobot 0.7's ``SimRobot`` passes only an env's state and its RGB images (``kind == "rgb"``) to the
policy; the Panda env's point cloud is dropped, so a point-cloud policy would fail on its first
tick. The plugin's own simulated robot observes what a real arm with RealSense cameras gives
(RGB and uint16 depth) and lets the policy's pre-processor make the cloud: the error names it.
"""

from __future__ import annotations

from lerobot_pointflowmatch.errors import ConfigError
from lerobot_pointflowmatch.robots.pfm_sim_panda.config_pfm_sim_panda import CAMERA_TYPE, ROBOT_TYPE


def refuse_lerobot_sim_robot(env_type: str) -> None:
    """Raise :class:`ConfigError` when the command line drives ``env_type`` through LeRobot's
    sim robot (``--robot.type=sim --robot.env.type=<env_type>``); called by the env config while
    LeRobot builds it, so the refusal is the CLI's last line."""
    try:
        from lerobot.configs.parser import parse_arg
    except ImportError:  # a LeRobot without this parser helper has no sim robot either
        return
    if parse_arg("robot.type") == "sim" and parse_arg("robot.env.type") == env_type:
        raise ConfigError(
            f"--robot.type=sim cannot drive --robot.env.type={env_type}: LeRobot's sim robot passes only "
            "the state and RGB images, not the point cloud. Use the plugin's simulated robot, which gives "
            f"RGB and depth like a RealSense: --robot.type={ROBOT_TYPE} --robot.task=<task> "
            f"--robot.cameras='{{front: {{type: {CAMERA_TYPE}, use_depth: true}}}}' (the policy's "
            "--policy.cloud.cameras make the cloud from the depth)."
        )
