#!/bin/bash
# Submit the array and a merge job that runs once every task has succeeded.
#   OUT=/scratch/$USER/scenes11 deploy/slurm/submit.sh [extra demon-data options]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
array=$(sbatch --parsable --export=ALL "$here/array.sbatch" "$@")
sbatch --dependency="afterok:${array%%;*}" --job-name=demon-data-merge --cpus-per-task=1 --time=00:30:00 \
    --wrap "demon-data merge '${OUT:?set OUT}' && demon-data verify '$OUT' --quiet"
