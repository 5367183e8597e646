"""What is particular to ``close_door``: the door starts open at a random angle.

The checks every task shares (model, seeded resets, workspace, success, expert, the door
staying shut once the expert backs off) are in ``test_tasks.py``.
"""

from __future__ import annotations

from lerobot_pointflowmatch.envs.sim import TaskSim
from lerobot_pointflowmatch.envs.tasks.close_door import OPEN_RANGE


def test_reset_opens_the_door_at_a_seeded_random_angle():
    sim = TaskSim("close_door")
    angles = []
    for seed in (7, 7, 8):
        sim.reset(seed)
        angles.append(sim.task.door_angle(sim.data))
        assert OPEN_RANGE[0] <= angles[-1] <= OPEN_RANGE[1]
        assert sim.task.initial_angle == angles[-1]
    assert angles[0] == angles[1] != angles[2]
