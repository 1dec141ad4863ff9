#!/usr/bin/env bash
# Long recordings (docs/benchmarks.md): route 2 driven lap after lap for HOURS hours, every tool of
# the chain on it, each with its wall time and peak RSS (/usr/bin/time), beside the same chain on
# the two-lap t2 (11 minutes); prints one markdown table with the ratios long / short.
#   pipelines/bench-long.sh [HOURS] [OUT]       (make bench; default 10 h into out/bench-long)
#   SHORT_RUNS=5 LONG_RUNS=1: how often each step runs on the short and the long campaign (median)
set -euo pipefail
HOURS=${1:-10}
OUT=${2:-out/bench-long}
BIN=${BIN:-target/release}
mkdir -p "$OUT"
# t2 lasts 11 minutes for two laps: laps for HOURS hours
laps=$(( (HOURS * 3600 + 329) / 330 ))
tf=$(realpath configs/testfield.toml)
sed -e "s|^testfield_file = .*|testfield_file = \"$tf\"|" -e "s|^name = .*|name = \"long\"\nlaps = $laps|" \
  configs/campaigns/t2.toml > "$OUT/long.toml"
sed -e "s|^testfield_file = .*|testfield_file = \"$tf\"|" configs/campaigns/t2.toml > "$OUT/short.toml"

# one step: NAME CAMPAIGN CMD… → "seconds kilobytes" into $OUT/<campaign>-<name>.time: the median
# wall time of the runs (the short campaign's step runs SHORT_RUNS times, the long one's
# LONG_RUNS times: once unless asked, as a long run takes minutes),
# taken by the shell's clock to the microsecond (/usr/bin/time's 10 ms steps would be a tenth of
# a 0.1 s run), and the largest peak RSS (/usr/bin/time)
SHORT_RUNS=${SHORT_RUNS:-5}
LONG_RUNS=${LONG_RUNS:-1}
step() {
  local name=$1 c=$2; shift 2
  local runs=$LONG_RUNS walls=() kb=0 i t0 m
  [ "$c" = short ] && runs=$SHORT_RUNS
  for ((i = 0; i < runs; i++)); do
    # the long recording's processed signals are more than --memory and never kept
    # (docs/fuse.md, "One processing per campaign"): the short one's are processed in each run too;
    # the barometric heights are kept for both, and made in each run of both
    [[ $name == fuse* ]] && rm -rf "$OUT/$c/fuse/.signals" "$OUT/$c/fuse/.baro"
    t0=$EPOCHREALTIME
    if ! /usr/bin/time -f '%M' -o "$OUT/$c-$name.rss" "$@" > /dev/null 2> "$OUT/$c-$name.log"; then
      echo "bench-long: $name on $c failed (see $OUT/$c-$name.log)" >&2; tail -1 "$OUT/$c-$name.log" >&2
      echo "nan nan" > "$OUT/$c-$name.time"; return
    fi
    walls+=("$(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.6f", b - a }')")
    m=$(tail -n 1 "$OUT/$c-$name.rss"); [ "$m" -gt "$kb" ] && kb=$m
  done
  printf '%s %s\n' "$(printf '%s\n' "${walls[@]}" | sort -g | awk '{ w[NR] = $1 } END { print w[int((NR + 1) / 2)] }')" "$kb" \
    > "$OUT/$c-$name.time"
}
chain() {
  local c=$1 d=$OUT/$1
  step simulate "$c" "$BIN/simulate" --config "$OUT/$c.toml" --out "$d" --force --quiet
  step sync "$c" "$BIN/sync" "$d" --quiet
  step milps-extract "$c" "$BIN/milps-extract" --imu "$d/synced/imu_mobile.parquet" --ref "$d/synced/imu_ref.parquet" \
    --campaign "$d/campaign.toml" --out "$d/milps/cycles.parquet"
  step "fuse dr" "$c" "$BIN/fuse" "$d" --method dr --quiet
  step "fuse uwb --smooth" "$c" "$BIN/fuse" "$d" --method uwb --smooth --quiet
  step "fuse uwb+milps --baro --smooth" "$c" "$BIN/fuse" "$d" --method uwb+milps --baro --smooth --quiet
  step evaluate "$c" "$BIN/evaluate" "$d" --quiet
  step allan "$c" "$BIN/allan" "$d/raw/imu_mobile.parquet" --columns gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z \
    --kind oadev --out "$OUT/$c-adev.csv" -q
}
chain short
chain long
samples() { grep -oE '[0-9]+ IMU samples' "$OUT/$1-simulate.log" | grep -oE '[0-9]+'; }
ns=$(samples short); nl=$(samples long)
echo "| tool | 11 min: wall (s, median of $SHORT_RUNS) | peak RSS (MB) | ${HOURS} h: wall (s, median of $LONG_RUNS) | peak RSS (MB) | time ratio | RSS per IMU sample (B) |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for s in simulate sync milps-extract "fuse dr" "fuse uwb --smooth" "fuse uwb+milps --baro --smooth" evaluate allan; do
  read -r ts ms < "$OUT/short-$s.time"; read -r tl ml < "$OUT/long-$s.time"
  awk -v s="$s" -v ts="$ts" -v ms="$ms" -v tl="$tl" -v ml="$ml" -v nl="$nl" \
    'BEGIN { printf "| `%s` | %.3f | %.0f | %.2f | %.0f | %.1f | %.0f |\n", s, ts, ms/1024, tl, ml/1024, tl/ts, ml*1024/nl }'
done
echo
echo "IMU samples: $ns (11 min) and $nl (${HOURS} h, $laps laps); the ratio of the recordings: $(awk -v a="$nl" -v b="$ns" 'BEGIN{printf "%.1f", a/b}')."
