"""LeRobot robots of the plugin, registered when the plugin is imported.

- ``pfm_sim_panda`` (:mod:`~lerobot_pointflowmatch.robots.pfm_sim_panda`): the simulated Panda
  driven by ``lerobot-record``, ``lerobot-teleoperate`` and ``lerobot-rollout`` like an arm with
  RealSense cameras (RGB and uint16 depth; the point cloud is the policy's to make).
"""

from lerobot_pointflowmatch.robots import pfm_sim_panda  # noqa: F401  (registers pfm_sim_panda, pfm_sim_camera)
