"""examples/05_depth_cameras.py runs: the policy gets a full cloud built from simulated RGB-D frames."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "05_depth_cameras.py"


def test_depth_camera_example_builds_the_policy_input():
    result = subprocess.run([sys.executable, str(EXAMPLE)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = {line.split()[0]: line for line in result.stdout.splitlines() if line.strip()}
    assert "policy input: (1, 1024, 6)" in result.stdout
    for step in (
        "DepthToPointCloudStep",
        "PointCloudCropStep",
        "VoxelDownsampleStep",
        "PointCloudSampleStep",
    ):
        assert step in lines, result.stdout
    assert "1024 real points" in lines["PointCloudSampleStep"]
