#!/bin/bash
# One shard of a collection per array task: `elevate3d batch` reads SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT (and SLURM_ARRAY_TASK_MIN / _STEP, so --array=1-N works too) and does the
# objects whose id hashes to its index. Submit with deploy/slurm/submit.sh, which also queues the
# merge as a job that depends on the whole array; or by hand:
#   sbatch --array=0-$((N-1)) deploy/slurm/batch.sbatch MANIFEST OUT
# Every task writes only its own objects' folders under OUT (a shared file system), so the tasks
# never clash; a task that is requeued or rerun skips the objects it finished.
#SBATCH --job-name=elevate3d-batch
#SBATCH --cpus-per-task=8
#SBATCH --mem=32G
#SBATCH --time=12:00:00
#SBATCH --output=elevate3d-batch-%A_%a.log
set -euo pipefail
manifest=${1:?usage: sbatch --array=0-N-1 batch.sbatch MANIFEST OUT [batch options...]}
out=${2:?usage: sbatch --array=0-N-1 batch.sbatch MANIFEST OUT [batch options...]}
shift 2
# ELEVATE3D_ENDPOINT: the GPU worker (deploy/flux-worker) when set; else the built-in backend.
backend=()
if [[ -n "${ELEVATE3D_ENDPOINT:-}" ]]; then
  backend=(--set run.backend=remote --set "run.endpoint=${ELEVATE3D_ENDPOINT}")
fi
export OMP_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
srun elevate3d batch "$manifest" -o "$out" --timeout-per-object 7200 "${backend[@]}" "$@"
