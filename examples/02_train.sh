#!/usr/bin/env bash
# Train with LeRobot's own trainer; the policy type is found by plugin discovery.
set -euo pipefail

# The CPU preset is the config's defaults. On 2 cores: one data worker, one torch thread.
OMP_NUM_THREADS=1 lerobot-train --policy.type=pointflowmatch \
    --dataset.repo_id=local/pfm_open_drawer --dataset.root=data/open_drawer \
    --policy.device=cpu --policy.push_to_hub=false \
    --steps=1000 --batch_size=32 --num_workers=1 --save_freq=500 \
    --output_dir=outputs/train/open_drawer

# With periodic evaluation in the simulator:
#   ... --env.type=panda_pointcloud --env.task=open_drawer --env.cloud.num_points=256 \
#       --env_eval_freq=500 --eval.n_episodes=10 --eval.batch_size=1   (LeRobot 0.4.4: --eval_freq)
# LeRobot 0.7 logs to trackio by default; add --trackio.enable=false to turn it off.
# The paper's sizes (for a GPU):
#   lerobot-train --config_path=configs/paper.json --dataset.repo_id=... --policy.device=cuda
