#!/usr/bin/env bash
# A chadc-sitl sweep as a Slurm job array: array task K of N runs shard K/N into OUT/shard-K-of-N.
# A task that is requeued or run again resumes its shard (finished runs are skipped).
#
#   jid=$(sbatch --parsable --array=1-8 tools/deploy/slurm/sweep.sbatch mission/sweeps/paper-mc.toml out/paper-mc)
#   sbatch --dependency=afterok:$jid --wrap "chadc-sitl sweep merge out/paper-mc/shard-*-of-8 --out out/paper-mc/merged"
#
# The array must be 1-N (contiguous, from 1). CHADC_SITL names the binary (default: chadc-sitl on
# PATH); the spec's scenario paths are relative to the spec file, so submit from a checkout (or a
# copy of its mission/ directory) that every node can read, and give OUT on a shared file system.
#
#SBATCH --job-name=chadc-sweep
#SBATCH --cpus-per-task=4
#SBATCH --mem=512M
#SBATCH --time=02:00:00
#SBATCH --output=chadc-sweep-%A_%a.out
set -euo pipefail

spec="${1:?usage: sbatch --array=1-N sweep.sbatch SPEC.toml OUT_DIR [extra sweep arguments, e.g. --set KEY=VALUE]}"
out="${2:?usage: sbatch --array=1-N sweep.sbatch SPEC.toml OUT_DIR [extra sweep arguments]}"
shift 2
bin="${CHADC_SITL:-chadc-sitl}"

k="${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=1-N}"
n="${SLURM_ARRAY_TASK_COUNT:?not an array task: submit with sbatch --array=1-N}"
if [ "${SLURM_ARRAY_TASK_MIN:-1}" != 1 ] || [ "${SLURM_ARRAY_TASK_MAX:-$n}" != "$n" ]; then
    echo "sweep.sbatch: the array must be 1-$n (it is ${SLURM_ARRAY_TASK_MIN:-?}-${SLURM_ARRAY_TASK_MAX:-?}), so that task K runs shard K/$n" >&2
    exit 2
fi

mkdir -p "$out"
exec "$bin" sweep "$spec" --shard "$k/$n" --jobs "${SLURM_CPUS_PER_TASK:-0}" \
    --out "$out/shard-$k-of-$n" "$@"
