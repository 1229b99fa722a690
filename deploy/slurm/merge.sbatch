#!/bin/bash
# The merge of a batch run (deploy/slurm/submit.sh queues it after the array, --dependency=afterany:
# it runs whether or not some shards failed, and the tables list what failed or did not finish).
#SBATCH --job-name=elevate3d-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=00:30:00
#SBATCH --output=elevate3d-merge-%j.log
set -euo pipefail
out=${1:?usage: sbatch merge.sbatch OUT}
srun elevate3d batch --merge "$out" --report "$out/report"
