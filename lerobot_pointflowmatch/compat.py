"""Everything that differs between the LeRobot lines this plugin supports, in one place.

Supported: **0.7.x** (the primary line, Python >= 3.12), **0.6.x** (Python >= 3.12) and
**0.4.4** (the newest for Python 3.10/3.11). The rest of the package asks this module instead
of checking versions itself:

- :data:`LINE` names the installed line (``"0.4"``, ``"0.6"`` or ``"0.7"``);
- :data:`ENV_CLOUD_KEY`: the key under which our environments emit the point cloud so that
  ``lerobot-eval`` hands it to the policy (0.4.4 keeps only four known keys, so the cloud
  travels as ``environment_state``; 0.6+ forward any array key as ``observation.<key>``);
- :func:`train_cli_flags`: lerobot-train's flags for periodic evaluation and for turning
  experiment tracking off (``--eval_freq`` / ``--wandb.*`` on 0.4.4, ``--env_eval_freq`` and
  ``--wandb.*`` on 0.6, ``--env_eval_freq`` and ``--trackio.*`` on 0.7);
- :func:`dataset_reads`: the methods of LeRobot's dataset that ``PFM_FAST_DATASET`` wraps or
  replaces: the table's loader (every line) and the multi-frame query, which fetches whole rows
  on 0.4.4 and 0.6.x (0.7 reads single columns itself);
- :func:`gym_sim_settings`: the simulator description 0.7's ``make_env`` builds envs from;
- :func:`chunk_policy_spec`: 0.7's contract with callers of ``predict_action_chunk`` alone
  (its policy server, remote and RTC inference), which earlier lines do not have;
- the EMA of the weights (:data:`POLICY_EMA`, :func:`ema_train_flags`,
  :func:`inference_model_dir`): 0.7's lerobot-train has its own (``--ema.*``, saved as
  ``pretrained_model_ema/`` beside ``pretrained_model/``), which is the EMA there; on 0.4.4
  and 0.6 the policy keeps one itself, inside ``model.safetensors``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, NamedTuple

import lerobot
from packaging.version import Version

LEROBOT_VERSION = Version(lerobot.__version__)


def _line(version: Version) -> str:
    if version >= Version("0.7"):
        return "0.7"
    if version >= Version("0.6"):
        return "0.6"
    return "0.4"


LINE = _line(LEROBOT_VERSION)
if not (LEROBOT_VERSION == Version("0.4.4") or Version("0.6") <= LEROBOT_VERSION < Version("0.8")):
    logging.warning(
        "lerobot %s is not a supported line (0.4.4, 0.6.x, 0.7.x); treating it as %s.x.",
        LEROBOT_VERSION,
        LINE,
    )

# Where the env puts its cloud (see the module docstring); the policy reads it from
# ``observation.<ENV_CLOUD_KEY>`` (``observation.pointcloud`` on 0.6+).
ENV_CLOUD_KEY = "environment_state" if LINE == "0.4" else "pointcloud"
# 0.7's lerobot-eval makes videos from the first RGB observation; earlier lines call render().
VIDEO_FROM_OBSERVATION = LINE == "0.7"


def train_cli_flags(eval_freq: int | None = None) -> list[str]:
    """lerobot-train flags that turn experiment tracking off and, if given, set the periodic
    evaluation's frequency in steps (0 turns it off)."""
    tracking = "--trackio.enable=false" if LINE == "0.7" else "--wandb.enable=false"
    if eval_freq is None:
        return [tracking]
    freq = "--eval_freq" if LINE == "0.4" else "--env_eval_freq"
    return [tracking, f"{freq}={eval_freq}"]


class DatasetReads(NamedTuple):
    """Where LeRobot's dataset reads its table (:func:`dataset_reads`)."""

    owner: type  # the class holding the table as ``hf_dataset``
    loader: str  # its method that loads the table and sets LeRobot's transform on it
    chunk_query: str | None  # its multi-frame query when that fetches whole rows, else None
    meta: str  # its attribute holding the dataset's metadata


def dataset_reads() -> DatasetReads:
    """The methods of LeRobot's dataset that ``PFM_FAST_DATASET`` wraps or replaces
    (:mod:`lerobot_pointflowmatch.data.column_queries`): 0.4.4's ``LeRobotDataset``, 0.6's and
    0.7's ``DatasetReader``; the whole-row multi-frame query (LeRobot #2895) on 0.4.4 and 0.6."""
    if LINE == "0.4":
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        return DatasetReads(LeRobotDataset, "load_hf_dataset", "_query_hf_dataset", "meta")
    from lerobot.datasets.dataset_reader import DatasetReader

    query = "_query_hf_dataset" if LINE == "0.6" else None
    return DatasetReads(DatasetReader, "_load_hf_dataset", query, "_meta")


def gym_sim_settings(
    gym_id: str,
    gym_kwargs: dict[str, Any],
    task: str,
    fps: float,
    control_mode: str,
    semantics: str,
    state_names: tuple[str, ...],
    action_names: tuple[str, ...],
) -> dict[str, Any]:
    """0.7's ``EnvConfig.sim_settings()``: a Gymnasium env built by ``gym.make(gym_id, **gym_kwargs)``,
    with its control mode and the names of its state and action components."""
    return {
        "type": "gym",
        "task": task,
        "fps": fps,
        "control_mode": control_mode,
        "semantics": semantics,
        "state_names": state_names,
        "action_names": action_names,
        "kwargs": {
            "gym_id": gym_id,
            "gym_kwargs": gym_kwargs,
            "disable_env_checker": True,
        },
    }


# Whether the policy keeps its own EMA of the weights (``use_ema``, ``ema_half_life_steps``):
# on 0.4.4 and 0.6, which have none; on 0.7 lerobot-train's ``--ema`` is the EMA.
POLICY_EMA = LINE != "0.7"
# Where 0.7's lerobot-train writes a checkpoint's EMA weights, beside ``pretrained_model/``
# (LeRobot's ``PRETRAINED_MODEL_EMA_DIR``).
EMA_MODEL_DIR = "pretrained_model_ema"
# The policy's EMA warms up as decay_n = (1 + n) / (10 + n) at its n-th update (from 0); 0.7's
# "warmup" EMA with power 1 and inv_gamma 9 gives (s - 1) / (s + 8) at its s-th update (from
# 1, which copies the weights): the same schedule one update later.
EMA_WARMUP_INV_GAMMA = 9.0


def ema_decay_cap(half_life_steps: float) -> float:
    """The EMA's decay once warmed up: an old weight's share halves every ``half_life_steps``
    optimizer steps."""
    return 0.5 ** (1.0 / half_life_steps)


def ema_train_flags(use_ema: bool = True, half_life_steps: float = 200.0) -> list[str]:
    """lerobot-train flags for the policy's EMA settings (``use_ema``, ``ema_half_life_steps``).

    On 0.7 they turn on LeRobot's EMA with the policy's schedule: ``min(2 ** (-1 / half_life),
    warm-up)``, the warm-up of :data:`EMA_WARMUP_INV_GAMMA`. On 0.4.4 and 0.6 none are needed
    (the policy averages its weights itself) and none exist.
    """
    if POLICY_EMA or not use_ema:
        return []
    return [
        "--ema.type=warmup",
        "--ema.power=1.0",
        f"--ema.inv_gamma={EMA_WARMUP_INV_GAMMA}",
        f"--ema.max_decay={ema_decay_cap(half_life_steps)!r}",
    ]


def inference_model_dir(checkpoint_dir: Path) -> Path:
    """The folder of a checkpoint (``.../checkpoints/<step>``) whose weights act: 0.7's
    ``pretrained_model_ema/`` when lerobot-train kept an EMA, else ``pretrained_model/`` (on
    0.4.4 and 0.6 the policy's EMA is inside it)."""
    ema = Path(checkpoint_dir) / EMA_MODEL_DIR
    return ema if ema.is_dir() else Path(checkpoint_dir) / "pretrained_model"


def chunk_policy_spec(prediction_steps: int, execution_steps: int) -> Any:
    """0.7's ``ChunkPolicySpec`` for a policy served chunk by chunk on the current observation:
    ``prediction_steps`` actions per chunk, the first ``execution_steps`` executed. Only 0.7
    asks for it (``PreTrainedPolicy.chunk_inference_spec``)."""
    if LINE != "0.7":
        raise NotImplementedError(f"LeRobot {LEROBOT_VERSION} has no chunk serving contract.")
    from lerobot.policies import ChunkPolicySpec

    return ChunkPolicySpec(prediction_steps=prediction_steps, execution_steps=execution_steps)
