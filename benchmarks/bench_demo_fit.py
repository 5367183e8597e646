"""How closely trained checkpoints reproduce their own demos' actions, open loop: each episode's
recorded observations are fed in order to the policy's ``select_action`` (with its
pre- and post-processor, as ``lerobot-eval`` does) and the action it returns is compared with
the recorded one. Any LeRobot policy: PointFlowMatch, LeRobot's ``diffusion``, ...

    python benchmarks/bench_demo_fit.py --dataset-root DATA CHECKPOINT [CHECKPOINT ...]
        [--episodes 0 1] [--seed 0]

CHECKPOINT is a ``pretrained_model`` folder (or a training's output dir, whose
``checkpoints/last/pretrained_model`` is taken). The table gives, per action dimension, the mean
absolute error in units of that dimension's standard deviation over the episodes (0: the demos
reproduced; about 0.8 for the mean action, constant, on Gaussian-like actions). The policies
sample (seeded by ``--seed``), so a multimodal demo keeps the error above 0 even when fit.
Latency is ``bench_policy.py``'s and the benchmark's job, not this one's.

Why: a policy that fails every closed-loop episode is either under-fit (it does not reproduce
its training data) or fits but drifts off the demos' states; this tells the two apart. Measured
on Meta-World assembly (10 demos, 3000 steps at batch 32, seed 1, episodes 0-1, 2-core CPU):
mean over the 4 dimensions 0.021 for PointFlowMatch (CFM / clean chunk, 96 % success), 0.129 for
its DDIM / noise (74 %), 0.271 for LeRobot's diffusion on the corner2 image (0 %): the image
baseline is under-fit at that budget (its env and dataset images match: same pixels at reset).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def pretrained_dir(path: str) -> Path:
    """The ``pretrained_model`` folder a CLI argument names (itself, or a training's last)."""
    path = Path(path)
    for candidate in (path, path / "checkpoints" / "last" / "pretrained_model"):
        if (candidate / "config.json").is_file():
            return candidate
    raise SystemExit(f"{path}: no config.json there nor in checkpoints/last/pretrained_model")


def demo_fit(checkpoint: Path, dataset, episodes: list[int], seed: int) -> list[float]:
    """Mean |action error| / action std per dimension of one checkpoint over ``episodes``."""
    import numpy as np
    import torch

    from pfm_benchmark.measure import load_policy  # the benchmark harness (benchmarking/, make setup)

    torch.manual_seed(seed)
    policy, preprocessor, postprocessor = load_policy(checkpoint, "cpu")
    bounds = dataset.meta.episodes
    errors, actions = [], []
    for episode in episodes:
        policy.reset()
        for index in range(bounds["dataset_from_index"][episode], bounds["dataset_to_index"][episode]):
            frame = dataset[index]
            observation = {k: v.unsqueeze(0) for k, v in frame.items() if k.startswith("observation.")}
            observation["task"] = [frame.get("task", "")]
            with torch.inference_mode():
                action = postprocessor(policy.select_action(preprocessor(observation)))
            errors.append((action.squeeze(0).float() - frame["action"]).abs().numpy())
            actions.append(frame["action"].numpy())
    scale = np.maximum(np.std(actions, axis=0), 1e-8)
    return list(np.mean(errors, axis=0) / scale)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--dataset-root", required=True, help="the LeRobotDataset the checkpoints trained on")
    parser.add_argument("--episodes", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--seed", type=int, default=0, help="seeds the policies' sampling noise")
    args = parser.parse_args()

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(args.dataset_root)
    if not (root / "meta" / "info.json").is_file():
        raise SystemExit(f"{root}: not a LeRobotDataset (no meta/info.json)")
    dataset = LeRobotDataset(f"local/{root.name}", root=root)
    count = dataset.meta.total_episodes
    if not all(0 <= episode < count for episode in args.episodes):
        raise SystemExit(f"--episodes {args.episodes}: the dataset has episodes 0 to {count - 1}")
    rows = [
        (path, demo_fit(pretrained_dir(path), dataset, args.episodes, args.seed)) for path in args.checkpoints
    ]
    dims = len(rows[0][1])
    print(f"episodes {args.episodes} of {root}: mean |action error| / action std, per dimension")
    print("| checkpoint | " + " | ".join(f"dim {d}" for d in range(dims)) + " | mean |")
    print("|---|" + "---:|" * (dims + 1))
    for path, error in rows:
        cells = " | ".join(f"{e:.3f}" for e in error)
        print(f"| {path} | {cells} | {sum(error) / dims:.3f} |")


if __name__ == "__main__":
    main()
