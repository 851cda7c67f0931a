#!/bin/bash
# Data-parallel training with torchrun: one process per GPU (NCCL) or, on CPUs, per NPROC
# (gloo); each process reads its own slice of the shards. Several nodes: run this on each with
# NNODES, NODE_RANK and MASTER_ADDR set (the same port everywhere).
#
#   SHARDS=/data/scenes11 RUN=runs/joint NPROC=8 deploy/torchrun/train.sh --steps 250000
#
# Any argument goes to `python -m demon_model.train` (see its --help); rerunning resumes
# from RUN/last.pt.
set -euo pipefail

SHARDS=${SHARDS:?set SHARDS to a shard directory or pattern}
RUN=${RUN:?set RUN to the run directory}

exec torchrun \
    --nnodes "${NNODES:-1}" --node-rank "${NODE_RANK:-0}" --nproc-per-node "${NPROC:-gpu}" \
    --master-addr "${MASTER_ADDR:-127.0.0.1}" --master-port "${MASTER_PORT:-29500}" \
    -m demon_model.train --shards "$SHARDS" --out "$RUN" "$@"
