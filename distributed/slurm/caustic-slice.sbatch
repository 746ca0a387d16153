#!/usr/bin/env bash
# One slice of a pppm or pt render: array task i of SLICES renders its share of PASSES into WORK. Submitted by
# submit.sh, which sets the variables below; a task that is requeued (its node lost, the job preempted) resumes
# its slice's checkpoint instead of starting it again.
#SBATCH --job-name=caustic-slice
#SBATCH --cpus-per-task=1
#SBATCH --requeue
#SBATCH --open-mode=append
set -euo pipefail
: "${CAUSTIC:?}" "${SCENE:?}" "${PASSES:?}" "${SLICES:?}" "${WORK:?}"
i=${SLURM_ARRAY_TASK_ID:?this script runs as an array task}
start=$((PASSES * i / SLICES))
end=$((PASSES * (i + 1) / SLICES))
checkpoint=$(printf '%s/slice-%08d-%08d.ckpt' "$WORK" "$start" "$end")
# The options for every slice, one per line (written by submit.sh).
mapfile -t options <"$WORK/options"
threads=${SLURM_CPUS_PER_TASK:-1}
if [ -f "$checkpoint" ]; then
    exec "$CAUSTIC" resume "$checkpoint" --passes "$((end - start))" --threads "$threads" --quiet
fi
exec "$CAUSTIC" render "$SCENE" --passes "$start..$end" --checkpoint "$checkpoint" --checkpoint-every "${CHECKPOINT_EVERY:-60}" \
    -o "${checkpoint%.ckpt}.exr" --threads "$threads" --quiet "${options[@]}"
