"""Discovery shim: LeRobot imports installed distributions named ``lerobot_policy_*``.

Importing it registers everything in :mod:`lerobot_pointflowmatch`.
"""

from lerobot_pointflowmatch import *  # noqa: F401,F403
from lerobot_pointflowmatch import __version__  # noqa: F401
