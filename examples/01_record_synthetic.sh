#!/usr/bin/env bash
# Record 40 expert episodes (256 points per cloud) as a LeRobotDataset v3.
# Refuses to overwrite an existing folder unless --overwrite is given.
set -euo pipefail
pfm-synthetic --root data/pfm_synthetic_reach --repo-id local/pfm_synthetic_reach \
    --num-episodes 40 --points 256 --seed 0
