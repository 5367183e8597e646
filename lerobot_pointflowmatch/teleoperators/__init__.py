"""LeRobot teleoperators of the plugin, registered when the plugin is imported.

- ``pfm_sim_expert`` (:mod:`~lerobot_pointflowmatch.teleoperators.pfm_sim_expert`): the Panda
  tasks' scripted experts, teleoperating the simulated robot ``pfm_sim_panda`` as a person with a
  leader arm would.
"""

from lerobot_pointflowmatch.teleoperators import pfm_sim_expert  # noqa: F401  (registers pfm_sim_expert)
