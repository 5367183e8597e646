"""The PointFlowMatch LeRobot policy: configuration, modeling and processors.

The three module names follow LeRobot's convention (``configuration_<type>``,
``modeling_<type>``, ``processor_<type>``) so its factory finds them from the type alone.
"""

from lerobot_pointflowmatch.policy.configuration_pointflowmatch import PointFlowMatchConfig

__all__ = ["PointFlowMatchConfig"]
