"""How the Meta-World env sees and is driven, following DP3 (Ze et al., 2024), readable without
importing ``metaworld`` or MuJoCo (the EnvConfig reads it on plugin import).

- The cloud: the depth of Meta-World's ``corner2`` camera moved to DP3's position, 128 x 128,
  cropped to :data:`CROP_BOXES` in the world frame, 512 points by farthest-point sampling
  (:class:`MetaWorldCloudSettings`).
- The state: DP3's 9-D ``agent_pos`` (:data:`STATE_NAMES`).
- The action: Meta-World's own 4-D command in [-1, 1] (:data:`ACTION_NAMES`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_pointflowmatch.envs.cloud_settings import CloudSettings

# DP3 moves corner2 (fovy 60) here, orientation unchanged, so that it sees the whole table.
CLOUD_CAMERA = "corner2"
DP3_CAMERA_POS = (0.6, 0.295, 0.8)
TABLE_TOP_Z = 0.0  # Meta-World's table top is the world's z = 0 plane

# The workspace crop, world frame (metres): a point is kept when it lies in any of the boxes.
# The first box is the table's working area from 2 mm above its top: it keeps the robot, the
# objects and the goal and drops the table, the floor and the walls around the table. The
# second reaches further back (y up to 1.1) but only above 0.125 m, for the tall objects
# standing at the back of the table (coffee machine, shelf, basket) without the back wall's
# base. Measured over 12 tasks and their experts' episodes: the robot's pixels kept 100 %,
# the objects' 99.6 %, the goal's 100 %; 969 to 4153 points remain per 128 x 128 frame.
CROP_BOXES: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((-0.67, 0.225, 0.002), (0.67, 0.975, 0.8)),
    ((-0.67, 0.225, 0.125), (0.67, 1.1, 0.8)),
)

# DP3's agent_pos: the hand body's position and the two finger pads' sites.
STATE_NAMES = (
    "hand_x",
    "hand_y",
    "hand_z",
    "right_pad_x",
    "right_pad_y",
    "right_pad_z",
    "left_pad_x",
    "left_pad_y",
    "left_pad_z",
)
# Meta-World's action: the hand's mocap target moves by 1 cm per unit (clipped to [-1, 1]) each
# step, and the gripper's effort (-1 opens, +1 closes).
ACTION_NAMES = ("dx", "dy", "dz", "gripper")
STATE_DIM, ACTION_DIM = len(STATE_NAMES), len(ACTION_NAMES)

EPISODE_STEPS = 200  # DP3's episode length; a success at any step counts
FPS = 80  # Meta-World's control rate: 5 physics steps of 2.5 ms per action (LeRobot uses 80 too)


@dataclass(frozen=True)
class MetaWorldCloudSettings(CloudSettings):
    """:class:`~lerobot_pointflowmatch.envs.cloud_settings.CloudSettings` with DP3's Meta-World
    defaults: ``corner2`` at 128 x 128, 512 points by farthest-point sampling, no table clearance
    (the crop boxes already drop the table).

    A subclass rather than a CloudSettings instance as default, because draccus rebuilds a
    nested dataclass from its class defaults when one field is given on the command line:
    ``--env.cloud.num_points=256`` on a ``CloudSettings`` field would bring back the Panda's
    cameras. Its fields, their meaning and validation are CloudSettings' own.

    ``table_clearance`` (metres above the table top, z = 0) raises the floor of every crop box
    to that height when it is higher than the box's own floor; None keeps the boxes as they are
    (whose floor, 2 mm above the top, already drops the table).
    """

    cameras: tuple[str, ...] = (CLOUD_CAMERA,)
    num_points: int = field(default=512, metadata={"aliases": ("--points",)})
    table_clearance: float | None = None
    sampling: str = "fps"
