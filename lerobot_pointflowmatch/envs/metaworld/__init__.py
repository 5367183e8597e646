"""Meta-World (Yu et al., 2019; v3, the 50 MT50 tasks) observed through a depth point cloud, as
DP3 (Ze et al., 2024) observes it: ``--env.type=metaworld_pointcloud --env.task=<task>``.

Submodules (this package imports nothing heavy; ``metaworld`` loads only with :mod:`.env`):

- :mod:`.tasks`: the 50 task names, their instructions and experts (no Meta-World needed);
- :mod:`.defaults`: DP3's camera, crop boxes, state and action names, and
  :class:`~.defaults.MetaWorldCloudSettings`, the cloud defaults;
- :mod:`.compat`: importing Meta-World 3.0.0 and its patch for MuJoCo 4;
- :mod:`.env`: :class:`~.env.MetaWorldPointCloudEnv`, the gymnasium env;
- :mod:`.registration`: gym ids ``lerobot_pointflowmatch/MetaWorld-<task>``, registered on import;
- :mod:`.configs`: the LeRobot EnvConfig ``metaworld_pointcloud``.

Meta-World is an optional extra: ``pip install -e ".[metaworld]"``.
"""
