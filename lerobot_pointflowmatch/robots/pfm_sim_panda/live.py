"""The simulated robots connected in this process, by ``--robot.id``: how a teleoperator reaches
the simulation it drives.

A person teleoperating a real arm sees the scene; the scripted expert
(``--teleop.type=pfm_sim_expert``) reads it from the simulator instead. LeRobot builds the robot
and the teleoperator from separate configs and hands neither to the other, so each robot
registers itself here at ``connect()`` and leaves at ``disconnect()``; the teleoperator looks it
up by id at each action (``lerobot-record`` connects the teleoperator before the robot).
"""

from __future__ import annotations

import threading

from lerobot.robots.robot import Robot

# Holds PfmSimPanda robots (not imported here: the robot module registers itself with this one).
_ROBOTS: dict[str | None, Robot] = {}
_LOCK = threading.Lock()


def register(robot: Robot) -> None:
    """Make the connecting ``robot`` findable under its id, which no other connected robot has."""
    with _LOCK:
        other = _ROBOTS.get(robot.id)
        if other is not None and other is not robot:
            raise ValueError(
                f"A simulated robot with id {robot.id!r} is already connected in this process; give each "
                "one its own --robot.id."
            )
        _ROBOTS[robot.id] = robot


def unregister(robot: Robot) -> None:
    with _LOCK:
        if _ROBOTS.get(robot.id) is robot:
            del _ROBOTS[robot.id]


def find(robot_id: str | None = None) -> Robot:
    """The connected simulated robot of ``robot_id``; None: the only one. A LookupError says what
    is connected instead."""
    with _LOCK:
        robots = dict(_ROBOTS)
    if robot_id is not None:
        if robot_id not in robots:
            raise LookupError(
                f"No simulated robot with id {robot_id!r} in this process (connected: "
                f"{sorted(map(str, robots))}); the pfm_sim_expert teleoperator drives a "
                "--robot.type=pfm_sim_panda robot of the same command."
            )
        return robots[robot_id]
    if len(robots) != 1:
        if not robots:
            raise LookupError(
                "No simulated robot is connected in this process: the pfm_sim_expert teleoperator drives the "
                "--robot.type=pfm_sim_panda robot of the same command (lerobot-record, lerobot-teleoperate)."
            )
        raise LookupError(
            f"{len(robots)} simulated robots are connected (ids {sorted(map(str, robots))}): pick one with "
            "--teleop.robot_id."
        )
    return next(iter(robots.values()))
