#!/bin/sh
# A `honeycut validate` study as a Slurm job array: each array task runs its shard.
#
#   sbatch --array=0-7 scripts/slurm/validate.sbatch --out study --pattern builtin:flange \
#          --preset typical --preset harsh --seeds 100
#   honeycut merge study/runs.shard-*-of-8.jsonl --out study
#
# Every task must see the same --out folder (a shared file system) and the same
# arguments; the shards' rows are merged into exactly the study one process would make.
# HONEYCUT names the binary (default: honeycut on PATH).
#SBATCH --job-name=honeycut-validate
#SBATCH --cpus-per-task=1
set -eu
: "${SLURM_ARRAY_TASK_ID:?run this with sbatch --array=0-(N-1)}"
: "${SLURM_ARRAY_TASK_COUNT:?run this with sbatch --array=0-(N-1)}"
exec "${HONEYCUT:-honeycut}" --json validate \
    --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" "$@"
