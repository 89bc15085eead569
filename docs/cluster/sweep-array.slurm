#!/bin/bash
# A sweep sharded over a Slurm job array: array task K runs shard K of 4 with the same `tita`
# binary, unchanged; `tita sweep --shard-count 4` reads the index from SLURM_ARRAY_TASK_ID.
# Keep --array=0-(N-1) and --shard-count N equal. A merge job runs once every shard is done:
#
#   mkdir -p results    # Slurm writes the tasks' logs there and does not create it
#   jid=$(sbatch --parsable docs/cluster/sweep-array.slurm)
#   sbatch --dependency=afterok:$jid --wrap \
#       'tita sweep merge results/shard-0 results/shard-1 results/shard-2 results/shard-3 --out results/merged'
#
#SBATCH --job-name=tita-sweep
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --output=results/slurm-%A_%a.out
set -euo pipefail
out=results/shard-$SLURM_ARRAY_TASK_ID
# A requeued task continues the rows it finished before.
resume=()
[ -f "$out/sweep.partial.json" ] && resume=(--resume)
tita sweep --grid x=-1:3:0.25,y=-1.5:1.5:0.25,z=0.2:1.4:0.2 \
    --shard-count 4 --jobs "$SLURM_CPUS_PER_TASK" --out "$out" ${resume[@]+"${resume[@]}"}
