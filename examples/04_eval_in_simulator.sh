#!/usr/bin/env bash
# Evaluate a checkpoint in the simulator with lerobot-eval: success rate in eval_info.json,
# videos under the output dir. k (integration steps) is an eval-time choice.
set -euo pipefail
CKPT=${1:-outputs/train/open_drawer/checkpoints/last/pretrained_model}
for K in 10 2; do
    OMP_NUM_THREADS=1 lerobot-eval --policy.path="$CKPT" --policy.device=cpu \
        --policy.num_inference_steps=$K \
        --env.type=panda_pointcloud --env.task=open_drawer --env.cloud.num_points=256 \
        --eval.n_episodes=20 --eval.batch_size=1 --output_dir=outputs/eval/open_drawer_k$K
done
