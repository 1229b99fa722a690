#!/bin/bash
# Submits a collection to Slurm: N array tasks (one shard each) and the merge as a job that
# depends on all of them.
#   deploy/slurm/submit.sh N MANIFEST OUT [batch options...]
# e.g. deploy/slurm/submit.sh 16 objects.csv /shared/run1 --variants full
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=${1:?usage: submit.sh N MANIFEST OUT [batch options...]}
manifest=${2:?usage: submit.sh N MANIFEST OUT [batch options...]}
out=${3:?usage: submit.sh N MANIFEST OUT [batch options...]}
shift 3
array=$(sbatch --parsable --array=0-$((n - 1)) "$here/batch.sbatch" "$manifest" "$out" "$@")
merge=$(sbatch --parsable --dependency=afterany:"${array%%;*}" "$here/merge.sbatch" "$out")
echo "array job ${array%%;*} (${n} shards), merge job ${merge%%;*}: tables in $out/batch.md"
