"""PointFlowMatch: point-cloud manipulation policies by conditional flow matching, for LeRobot.

Importing this package registers the ``pointflowmatch`` policy type and its processor
steps with LeRobot, the ``panda_pointcloud`` and ``metaworld_pointcloud`` environment configs,
and the gymnasium ids ``lerobot_pointflowmatch/Panda<Task>-v0`` and
``lerobot_pointflowmatch/MetaWorld-<task>-v3`` (MuJoCo and Meta-World load only when an env is
made; Meta-World is the optional extra ``[metaworld]``). With
``PFM_FAST_DATASET=1`` it also speeds up LeRobotDataset's reads for every policy
(:mod:`lerobot_pointflowmatch.data.column_queries`; a PointFlowMatch config turns them on itself).
"""

from lerobot_pointflowmatch import processor, robots, teleoperators  # noqa: F401  (registers them)
from lerobot_pointflowmatch.data.column_queries import enable_from_environment
from lerobot_pointflowmatch.envs.metaworld import configs as _metaworld_configs  # noqa: F401  (metaworld_pointcloud)
from lerobot_pointflowmatch.envs.metaworld import registration as _metaworld_registration  # noqa: F401
from lerobot_pointflowmatch.envs.panda import configs as _panda_configs  # noqa: F401  (panda_pointcloud)
from lerobot_pointflowmatch.envs.panda import registration as _panda_registration  # noqa: F401  (gym ids)
from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig
from lerobot_pointflowmatch.policy.modeling_pointflowmatch import PointFlowMatchPolicy
from lerobot_pointflowmatch.policy.processor_pointflowmatch import make_pointflowmatch_pre_post_processors

__version__ = "0.1.0"

enable_from_environment()  # PFM_FAST_DATASET=1: faster LeRobotDataset reads (column_queries.py)

__all__ = ["PointFlowMatchConfig", "PointFlowMatchPolicy", "make_pointflowmatch_pre_post_processors"]
