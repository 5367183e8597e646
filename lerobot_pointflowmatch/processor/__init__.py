"""LeRobot processor steps for point-cloud observations and end-effector actions.

Importing this package registers the steps in LeRobot's ``ProcessorStepRegistry`` under
names prefixed ``pointflowmatch_``, so saved pipelines can be loaded again.
"""

from lerobot_pointflowmatch.processor.checks import check_pointcloud
from lerobot_pointflowmatch.processor.steps import EndEffectorActionStep, PointCloudInputStep

__all__ = ["EndEffectorActionStep", "PointCloudInputStep", "check_pointcloud"]
