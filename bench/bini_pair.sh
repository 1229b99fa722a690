#!/bin/bash
# Times integrate_bini against Cao et al.'s numpy reference in the same minutes (measurement
# only; the build and the tests never run this). This VM's speed drifts by up to 2x within
# minutes, so only ratios taken round by round mean anything: each round runs the reference once
# (bench/bini_reference.py, its own tic-toc), then every BENCH_BINI binary once per thread count
# (bench_bini ref, one solve), and prints the wall seconds and the reference's time over each.
#
#   bench/bini_pair.sh REF_SCRIPT DATA_DIR OUT_DIR ROUNDS BENCH_BINI [BENCH_BINI ...]
#
# REF_SCRIPT, DATA_DIR, OUT_DIR: as for bench/bini_reference.py (the reference script is not part
# of this project; see there). THREADS (default "2 1") lists the thread counts, PYTHON (default
# python3) the interpreter with numpy and scipy. The last line gives each column's median ratio.
set -euo pipefail
if [ $# -lt 5 ]; then
  sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
ref_script=$1 data=$2 out=$3 rounds=$4
shift 4
here=$(cd "$(dirname "$0")" && pwd)
threads=${THREADS:-2 1}
header="round reference"
for b in "$@"; do for t in $threads; do header="$header $(basename "$b"):${t}t"; done; done
echo "$header"
ratios=()
for round in $(seq "$rounds"); do
  ref=$(OMP_NUM_THREADS=1 "${PYTHON:-python3}" "$here/bini_reference.py" "$ref_script" "$data" "$out" |
    sed -n 's/^reference .*cg_tol [0-9.e-]*: \([0-9.]*\) s .*/\1/p')
  line="$round $ref"
  col=0
  for b in "$@"; do
    for t in $threads; do
      s=$(OMP_NUM_THREADS=$t "$b" ref "$data" "$out" 1 | tail -1 | awk '{print $4}')
      r=$(awk -v a="$ref" -v b="$s" 'BEGIN { printf "%.1f", a / b }')
      line="$line ${s}s=${r}x"
      ratios[$col]="${ratios[$col]:-} $r"
      col=$((col + 1))
    done
  done
  echo "$line"
done
medians="median ratio"
for c in "${!ratios[@]}"; do
  medians="$medians $(echo "${ratios[$c]}" | tr ' ' '\n' | sed '/^$/d' | sort -g |
    awk '{ v[NR] = $1 } END { if (NR % 2) print v[(NR + 1) / 2]; else print (v[NR / 2] + v[NR / 2 + 1]) / 2 }')x"
done
echo "$medians"
