#!/usr/bin/env bash
# Time one `fuse` call on a campaign (issue 21's case: t2, --method uwb+milps --baro --smooth), the
# start searched, the signals processed and the barometric heights made (nothing kept, as in a
# fresh folder) against all three kept by an earlier run of the campaign, and check that both
# give the same MQA (evaluate on each).
#   pipelines/bench-fuse.sh [CAMPAIGN_DIR] [RUNS]   (default out/demo/t2, 5; make demo first)
# With BEFORE=<folder of an earlier build's fuse and evaluate>, the same for that build too, the
# two builds' runs alternating, and the ratios this build / BEFORE of the median times and of the
# xy MQA (the issue's "accuracy unchanged within 2 %").
# Prints the median wall time of each and their ratio. The campaign folder is copied, not written.
set -euo pipefail
src=${1:-out/demo/t2}
runs=${2:-5}
bin=${BIN:-target/release}
before=${BEFORE:-}
flags=(--method uwb+milps --baro --smooth)
[ -f "$src/synced/clock_models.csv" ] || { echo "bench-fuse: $src is not a synced campaign (run make demo)" >&2; exit 1; }
[ -z "$before" ] || [ -x "$before/fuse" ] || { echo "bench-fuse: BEFORE=$before holds no fuse binary" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
wall() { /usr/bin/time -f '%e' "$@" 2>&1 >/dev/null | tail -n 1; }
# the xy MQA of every run evaluate finds in campaign copy $2 with build $1, one line
mqa() {
  "$1/evaluate" "$2" --quiet 2>/dev/null
  awk -F, 'NR==1 {for (i=1;i<=NF;i++) {if ($i=="run") r=i; if ($i=="mqa_xy_m") x=i}} NR>1 {printf "%s %s  ", $r, $x}' "$2/eval/summary.csv"
}
builds=("$bin")
[ -z "$before" ] || builds+=("$before")
declare -A cold warm mqa_cold mqa_warm
for i in "${!builds[@]}"; do
  cp -r "$src" "$work/c-$i"
  rm -rf "$work/c-$i/fuse" "$work/c-$i/eval"
  cold[${builds[$i]}]="" warm[${builds[$i]}]=""
done
for k in $(seq "$runs"); do
  for i in "${!builds[@]}"; do
    b=${builds[$i]} c="$work/c-$i"
    rm -rf "$c/fuse/.start-search" "$c/fuse/.signals" "$c/fuse/.baro"
    cold[$b]+="$(wall "$b/fuse" "$c" "${flags[@]}" --quiet) "
    [ "$k" = 1 ] && mqa_cold[$b]=$(mqa "$b" "$c")
    warm[$b]+="$(wall "$b/fuse" "$c" "${flags[@]}" --quiet) "
    [ "$k" = 1 ] && mqa_warm[$b]=$(mqa "$b" "$c")
  done
done
for b in "${builds[@]}"; do
  c=$(printf '%s\n' ${cold[$b]} | median)
  w=$(printf '%s\n' ${warm[$b]} | median)
  echo "fuse $src ${flags[*]} ($b): $runs runs each"
  echo "  nothing kept (start searched, signals processed): ${cold[$b]}s, median $c s"
  echo "  start search and signals kept:                     ${warm[$b]}s, median $w s"
  awk -v c="$c" -v w="$w" 'BEGIN {printf "  ratio kept/not kept: %.2f\n", w / c}'
  echo "  xy MQA, searched: ${mqa_cold[$b]}"
  echo "  xy MQA, kept:     ${mqa_warm[$b]}"
  [ "${mqa_cold[$b]}" = "${mqa_warm[$b]}" ] || { echo "bench-fuse: the two runs of $b differ" >&2; exit 1; }
done
if [ -n "$before" ]; then
  for case in cold warm; do
    declare -n times=$case
    n=$(printf '%s\n' ${times[$bin]} | median); o=$(printf '%s\n' ${times[$before]} | median)
    awk -v n="$n" -v o="$o" -v c="$case" 'BEGIN {printf "time ratio this build / before (%s): %.2f\n", (c == "cold" ? "nothing kept" : "search and signals kept"), n / o}'
  done
  # the MQA ratio of each run, this build over the one before
  paste <(echo "${mqa_warm[$bin]}" | tr -s ' ' '\n' | paste - -) <(echo "${mqa_warm[$before]}" | tr -s ' ' '\n' | paste - -) |
    awk '$1 != "" {printf "xy MQA ratio this build / before, %s: %.4f\n", $1, $2 / $4}'
fi
