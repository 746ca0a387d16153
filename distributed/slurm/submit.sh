#!/usr/bin/env bash
# Submits a pppm, pt, bdpt or vcm render to Slurm as a job array of slices and a merge job that waits for all of them.
#
#   distributed/slurm/submit.sh SCENE PASSES SLICES OUTPUT[,OUTPUT...] [CAUSTIC OPTIONS...]
#
# for example `submit.sh scenes/torus-glass-cube/scene.toml 1024 64 torus.exr,torus.png --integrator pppm
# --photons 2M --resolution 1024x1024`. The scene, the outputs, the caustic binary ($CAUSTIC, or caustic on PATH)
# and the work directory ($WORK, default OUTPUT.parts) must be on a file system every node shares. Extra sbatch
# options (a partition, an account, a time limit) go in $SBATCH_OPTIONS. Prints the two job ids.
set -euo pipefail
if [ $# -lt 4 ]; then
    sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
scene=$(realpath "$1"); passes=$2; slices=$3; IFS=, read -r -a outs <<<"$4"; shift 4
caustic=$(realpath "${CAUSTIC:-$(command -v caustic)}")
outputs=""
for o in "${outs[@]}"; do outputs+="$(realpath -m "$o") "; done
work=$(realpath -m "${WORK:-${outs[0]}.parts}")
mkdir -p "$work"
printf '%s\n' "$@" >"$work/options"
[ "$slices" -le "$passes" ] || slices=$passes
export CAUSTIC=$caustic SCENE=$scene PASSES=$passes SLICES=$slices WORK=$work OUTPUTS=$outputs
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_OPTIONS:-} --array="0-$((slices - 1))" --export=ALL \
    --output="$work/slice-%a.log" "$here/caustic-slice.sbatch")
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTIONS:-} --dependency="afterok:${array%%;*}" --export=ALL \
    --output="$work/merge.log" "$here/caustic-merge.sbatch")
echo "slices: job ${array%%;*} (array of $slices), merge: job ${merge%%;*}"
