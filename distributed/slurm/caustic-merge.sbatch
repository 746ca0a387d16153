#!/usr/bin/env bash
# Merges the slices of submit.sh's array job into the outputs, once every slice has finished.
#SBATCH --job-name=caustic-merge
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${CAUSTIC:?}" "${WORK:?}" "${OUTPUTS:?}"
outputs=()
for o in $OUTPUTS; do outputs+=(-o "$o"); done
exec "$CAUSTIC" merge "$WORK"/slice-*.ckpt "${outputs[@]}" --checkpoint "$WORK/merged.ckpt"
