#!/bin/bash
# crowdspec on Slurm: one array task per shard. Submit with
#   sbatch examples/slurm/crowdspec-array.sh
# then, once the array has finished,
#   sbatch --dependency=afterok:<array job id> examples/slurm/merge.sh
# DATA is the folder holding ethucy/ and hermes/. --resume lets a requeued or preempted task
# continue where it stopped. The array's size is the shard count.
#SBATCH --job-name=crowdspec
#SBATCH --array=1-16
#SBATCH --cpus-per-task=8
#SBATCH --time=00:30:00
set -euo pipefail
crowdspec check scenarios/paper/ --data-dir "$DATA" --jobs "$SLURM_CPUS_PER_TASK" \
  --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
  --out "results/shard-${SLURM_ARRAY_TASK_ID}" --resume
