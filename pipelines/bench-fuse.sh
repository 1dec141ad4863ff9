#!/usr/bin/env bash
# Time one `fuse` call on a campaign (issue 21's case: t2, --method uwb+milps --baro --smooth), the
# start search run (a fresh folder) against the start search kept by an earlier run of the
# campaign, and check that both give the same MQA (evaluate on each).
#   pipelines/bench-fuse.sh [CAMPAIGN_DIR] [RUNS]   (default out/demo/t2, 5; make demo first)
# Prints the median wall time of each and their ratio. The campaign folder is copied, not written.
set -euo pipefail
src=${1:-out/demo/t2}
runs=${2:-5}
bin=${BIN:-target/release}
flags=(--method uwb+milps --baro --smooth)
[ -f "$src/synced/clock_models.csv" ] || { echo "bench-fuse: $src is not a synced campaign (run make demo)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp -r "$src" "$work/c"
rm -rf "$work/c/fuse" "$work/c/eval"
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
wall() { /usr/bin/time -f '%e' "$@" 2>&1 >/dev/null | tail -n 1; }
# the xy MQA of every run evaluate finds, one line
mqa() {
  "$bin/evaluate" "$work/c" --quiet 2>/dev/null
  awk -F, 'NR==1 {for (i=1;i<=NF;i++) {if ($i=="run") r=i; if ($i=="mqa_xy_m") x=i}} NR>1 {printf "%s %s  ", $r, $x}' "$work/c/eval/summary.csv"
}
cold=() warm=()
for k in $(seq "$runs"); do
  rm -rf "$work/c/fuse/.start-search"
  cold+=("$(wall "$bin/fuse" "$work/c" "${flags[@]}" --quiet)")
  [ "$k" = 1 ] && mqa_cold=$(mqa)
  warm+=("$(wall "$bin/fuse" "$work/c" "${flags[@]}" --quiet)")
  [ "$k" = 1 ] && mqa_warm=$(mqa)
done
c=$(printf '%s\n' "${cold[@]}" | median)
w=$(printf '%s\n' "${warm[@]}" | median)
echo "fuse $src ${flags[*]}: $runs runs each"
echo "  searching the start: ${cold[*]} s, median $c s"
echo "  start search kept:   ${warm[*]} s, median $w s"
awk -v c="$c" -v w="$w" 'BEGIN {printf "  ratio kept/searched: %.2f\n", w / c}'
echo "  xy MQA, searched: $mqa_cold"
echo "  xy MQA, kept:     $mqa_warm"
[ "$mqa_cold" = "$mqa_warm" ] || { echo "bench-fuse: the two runs differ" >&2; exit 1; }
