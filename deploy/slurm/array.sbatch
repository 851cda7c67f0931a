#!/bin/bash
# A Slurm job array writing one dataset: every task runs the same command; demon-data reads
# SLURM_ARRAY_TASK_ID / _MIN / _COUNT and writes its own contiguous block of shards with a
# partial manifest, so tasks never touch each other's files. A task that dies (node failure,
# preemption, time limit) is resubmitted as it was (`scontrol requeue`, or sbatch --array=K
# for task K) and resumes from its last complete shard. Join the partial manifests with
# `demon-data merge "$OUT"` when all tasks are done; submit.sh does both.
#
#   OUT=/scratch/$USER/scenes11 sbatch deploy/slurm/array.sbatch [extra demon-data options]
#
# COMMAND and N choose the writer and its size (default: the 240,000 Scenes11 pairs); any
# argument is passed on to it (e.g. --seed 1 --assets /data/shapenet).
#SBATCH --job-name=demon-data
#SBATCH --array=0-63
#SBATCH --cpus-per-task=8
#SBATCH --mem=16G
#SBATCH --time=08:00:00
#SBATCH --requeue
#SBATCH --output=demon-data-%A_%a.log
set -euo pipefail

COMMAND=${COMMAND:-render-scenes11}
N=${N:-240000}
OUT=${OUT:?set OUT to the shared output directory}

exec demon-data "$COMMAND" --n "$N" --out "$OUT" --workers "${SLURM_CPUS_PER_TASK:-1}" --quiet "$@"
