#!/usr/bin/env bash
# Record 50 scripted-expert demos of open_drawer in the simulator as a LeRobotDataset v3
# (256-point clouds from the four default cameras). Refuses to overwrite unless --overwrite.
set -euo pipefail
pfm-record --task open_drawer --num-episodes 50 --root data/open_drawer --points 256
# With RGB images for an image-based baseline, and the paper's cloud size:
#   pfm-record --task open_box --num-episodes 20 --root data/open_box --points 4096 --images front wrist
# Without the simulator: a synthetic point-cloud task
#   pfm-synthetic --root data/pfm_synthetic_reach --num-episodes 40 --points 256
