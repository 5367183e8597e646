"""``--robot.type=pfm_sim_panda``: the plugin's simulated Panda as a LeRobot robot, with
``pfm_sim_camera`` cameras. Importing this package registers both configs; the robot
(:mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda.pfm_sim_panda`, which loads MuJoCo) is
imported by LeRobot when it makes one."""

from lerobot_pointflowmatch.robots.pfm_sim_panda.config_pfm_sim_panda import (
    PfmSimCameraConfig,
    PfmSimPandaConfig,
)

__all__ = ["PfmSimCameraConfig", "PfmSimPandaConfig"]
