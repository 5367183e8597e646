#!/usr/bin/env bash
# Push a trained checkpoint to the Hugging Face Hub, then load it back by its repo id, in
# Python and with lerobot-eval. Needs a write token (`hf auth login`, or HF_TOKEN).
# HF_ENDPOINT points every client at another Hub-compatible server (a mirror, a private Hub,
# or the loopback server the tests use, tests/hub_server.py); nothing else changes.
#
#   examples/06_hub.sh <user>/<name> [checkpoint dir] [extra lerobot-eval flags...]
#
# lerobot-train can push at the end of training instead (weights, config.json,
# train_config.json, both processors and a model card, README.md):
#   lerobot-train --policy.type=pointflowmatch ... \
#       --policy.push_to_hub=true --policy.repo_id=<user>/<name>
set -euo pipefail
REPO_ID=${1:?usage: examples/06_hub.sh <user>/<name> [checkpoint dir] [lerobot-eval flags...]}
CKPT=${2:-outputs/train/open_drawer/checkpoints/last/pretrained_model}
TASK=${TASK:-open_drawer}
POINTS=${POINTS:-256}
EPISODES=${EPISODES:-10}

# 1. Push the checkpoint folder as it is: model.safetensors, config.json, train_config.json and
#    the policy_pre/postprocessor files (creates the repo if needed).
hf upload "$REPO_ID" "$CKPT" . --commit-message "Upload PointFlowMatch checkpoint"

# 2. Load it back in Python: the policy and its processors, from the repo id.
python - "$REPO_ID" <<'PY'
import sys

import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_pointflowmatch import PointFlowMatchPolicy

repo_id = sys.argv[1]
policy = PointFlowMatchPolicy.from_pretrained(repo_id).eval()
pre, post = make_pre_post_processors(policy.config, pretrained_path=repo_id)
features = policy.config.input_features
cloud_shape = features[policy.config.pointcloud_key].shape
obs = {"observation.state": torch.zeros(features["observation.state"].shape),
       policy.config.pointcloud_key: torch.rand(cloud_shape) * 0.3}
action = post(policy.select_action(pre(obs)))
print(f"{repo_id}: {policy.config.type}, inputs {dict((k, f.shape) for k, f in features.items())}, "
      f"action {tuple(action.shape)}")
PY

# 3. Evaluate it in the simulator straight from the Hub.
OMP_NUM_THREADS=1 lerobot-eval --policy.path="$REPO_ID" --policy.device=cpu \
    --env.type=panda_pointcloud --env.task="$TASK" --env.cloud.num_points="$POINTS" \
    --eval.n_episodes="$EPISODES" --eval.batch_size=1 \
    --output_dir="outputs/eval/hub_${REPO_ID//\//_}" "${@:3}"
