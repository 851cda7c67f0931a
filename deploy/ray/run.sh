#!/bin/bash
# One writer on a Ray cluster: one Ray task per work unit, the shards written by this
# (driver) process into OUT as they complete, the same bytes as a local run.
#
#   # on the head node:    ray start --head --port=6379
#   # on every other node: ray start --address=HEAD:6379   (demon-data installed on each)
#   RAY_ADDRESS=auto OUT=/shared/scenes11 deploy/ray/run.sh --seed 0
#
# Without RAY_ADDRESS it starts a local Ray instance. Paths (--assets, --textures, --root)
# must be readable on every node. Rerunning the same command resumes an interrupted run.
set -euo pipefail

COMMAND=${COMMAND:-render-scenes11}
N=${N:-240000}
OUT=${OUT:?set OUT to the output directory}

exec demon-data "$COMMAND" --n "$N" --out "$OUT" --executor ray ${RAY_ADDRESS:+--ray-address "$RAY_ADDRESS"} "$@"
