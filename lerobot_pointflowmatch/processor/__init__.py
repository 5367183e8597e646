"""LeRobot processor steps for point-cloud observations and laid-out actions.

Importing this package registers the steps in LeRobot's ``ProcessorStepRegistry`` under
names prefixed ``pointflowmatch_``, so saved pipelines can be loaded again.
"""

from lerobot_pointflowmatch.processor.checks import check_pointcloud
from lerobot_pointflowmatch.processor.steps import ActionLayoutStep, PointCloudInputStep

__all__ = ["ActionLayoutStep", "PointCloudInputStep", "check_pointcloud"]
