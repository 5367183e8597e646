#!/usr/bin/env bash
# Train with LeRobot's own trainer. The policy type is found by plugin discovery.
set -euo pipefail
DATA=data/pfm_synthetic_reach

# The CPU preset is the config's defaults: nothing to set but the data and the budget.
# num_workers=0 is fastest on 2 cores (see the README).
lerobot-train --policy.type=pointflowmatch \
    --dataset.repo_id=local/pfm_synthetic_reach --dataset.root="$DATA" \
    --policy.device=cpu --policy.push_to_hub=false \
    --steps=1000 --batch_size=32 --num_workers=0 --save_freq=500 \
    --output_dir=outputs/train/pfm_synthetic_cpu

# The same from the preset file; anything stays overridable:
#   lerobot-train --config_path=configs/cpu.json --dataset.repo_id=... --dataset.root=... --steps=500
# The paper's sizes (for a GPU):
#   lerobot-train --config_path=configs/paper.json --dataset.repo_id=... --policy.device=cuda
