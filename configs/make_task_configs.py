"""Write configs/tasks/<task>_<preset>.json: a full lerobot-train config per task and preset.

    python configs/make_task_configs.py

Each file is the preset's policy (configs/cpu.json or configs/paper.json) plus the task's
dataset (as `pfm-record --root data/<task>` writes it) and its simulator for evaluation.
Edit the presets or this script, not the generated files; tests/test_configs.py checks
that they agree.

The files hold only fields that every supported LeRobot line reads the same way: the
periodic-evaluation and tracking flags differ between lines (``--eval_freq`` / ``--wandb.*``
on 0.4.4, ``--env_eval_freq`` on 0.6+, ``--trackio.*`` on 0.7) and stay on the command line;
LeRobot's default evaluation frequency (every 20 000 steps) is the paper preset's. So does
the EMA's on/off switch on 0.7: there lerobot-train's ``--ema`` is the EMA (an ``ema`` field
would be refused by 0.4.4 and 0.6), and ``compat.ema_train_flags(use_ema,
ema_half_life_steps)`` gives its flags for the policy's EMA settings, which the files keep
(cpu: ``--ema.type=warmup --ema.power=1.0 --ema.inv_gamma=9.0 --ema.max_decay=0.99654``;
paper: the same with ``--ema.max_decay=0.99931``); the checkpoint to evaluate is then
``pretrained_model_ema/``.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_pointflowmatch.envs.panda.tasks import TASKS

HERE = Path(__file__).resolve().parent

PRESETS = {
    # preset: (policy overrides, env points, run overrides)
    "cpu": ({"device": "cpu", "push_to_hub": False}, 256, {"steps": 1000, "num_workers": 1}),
    # Our simulator records at 10 Hz, about the paper's effective rate (20 Hz subsampled by 3),
    # so the paper preset's frame_stride of 3 becomes 1 here.
    "paper": ({"device": "cuda", "push_to_hub": False, "frame_stride": 1}, 4096, {}),
}


def task_config(task: str, preset: str) -> dict:
    base = json.loads((HERE / f"{preset}.json").read_text())
    policy_overrides, points, run_overrides = PRESETS[preset]
    return {
        "dataset": {"repo_id": f"local/pfm_{task}", "root": f"data/{task}"},
        "env": {"type": "panda_pointcloud", "task": task, "cloud": {"num_points": points}},
        "policy": {**base["policy"], **policy_overrides},
        **{k: v for k, v in base.items() if k != "policy"},
        **run_overrides,
        "eval": {"n_episodes": 50, "batch_size": 1},
    }


def main() -> None:
    out = HERE / "tasks"
    out.mkdir(exist_ok=True)
    for task in sorted(TASKS):
        for preset in PRESETS:
            path = out / f"{task}_{preset}.json"
            path.write_text(json.dumps(task_config(task, preset), indent=2) + "\n")
            print(path)


if __name__ == "__main__":
    main()
