#!/bin/bash
# A 4096 x 4096 fs x f0 map as a Slurm job array, then a merge job that
# waits for every task of the array.
#
#   bash examples/slurm/sweep.sbatch      # on the login node: submits both
#
# Each array task runs one shard of the map's tiles (tile t belongs to
# task t mod N, N the array's size, from SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_MIN/MAX). A task that is preempted and requeued redoes
# only its own missing tiles; `slidemap merge` then checks that every tile
# is there under one configuration hash and writes map.parquet and the
# figures. OUT must be on a file system every node sees.
#
#SBATCH --job-name=slidemap-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=16
#SBATCH --mem=8G
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=slidemap-%A_%a.out
set -euo pipefail

OUT=${OUT:-$PWD/map-4096}
# The map; SLIDEMAP_ARGS replaces it (word-split), as the test does.
read -r -a SWEEP <<< "${SLIDEMAP_ARGS:---x fs=0:3:4096 --y f0=2:5:4096 --backend cpu}"

if [[ -z "${SLURM_JOB_ID:-}" ]]; then
    # Not inside a job: submit the array, then the merge after it.
    array=$(sbatch --parsable --export=ALL,OUT="$OUT" "$0")
    sbatch --dependency=afterok:"${array%%;*}" --job-name=slidemap-merge \
        --cpus-per-task=2 --mem=16G --time=00:30:00 \
        --output=slidemap-merge-%j.out --wrap "slidemap merge '$OUT'"
    exit 0
fi

# Inside an array task: the shard comes from the environment. With GPUs
# (--gres=gpu:1 per task), add --adapter local to pick SLURM_LOCALID's.
exec slidemap sweep "${SWEEP[@]}" --out "$OUT"
