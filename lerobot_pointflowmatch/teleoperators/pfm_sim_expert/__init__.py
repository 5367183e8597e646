"""``--teleop.type=pfm_sim_expert``: the scripted experts of the Panda tasks as a LeRobot
teleoperator. Importing this package registers the config; the teleoperator
(:mod:`~lerobot_pointflowmatch.teleoperators.pfm_sim_expert.pfm_sim_expert`) is imported by LeRobot
when it makes one."""

from lerobot_pointflowmatch.teleoperators.pfm_sim_expert.config_pfm_sim_expert import PfmSimExpertConfig

__all__ = ["PfmSimExpertConfig"]
