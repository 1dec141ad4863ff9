#!/usr/bin/env bash
# Varied campaigns (issue "recorded campaigns, part 2"; docs/generalize.md): N campaigns per route
# simulated with `simulate --vary`, the whole chain run on them (no estimator reads truth/), each
# evaluated against its truth, and one table of the median, p90 and max of every run's xy and yaw
# MQA and of every clock's mapping error.
#   pipelines/generalize.sh [N] [OUT]       (make generalize: N = 20, OUT = out/generalize)
set -euo pipefail
N=${1:-20}
OUT=${2:-out/generalize}
BIN=${BIN:-target/release}
ROUTES=${ROUTES:-"t1 t2 t3"}
mkdir -p "$OUT"
# NO_BUILD=1 (the test suite): the binaries in BIN are used as they are, and no table is written
[ "${NO_BUILD:-0}" = 1 ] || cargo build --release --quiet --bins --example generalize_table
names=()
for base in $ROUTES; do
  for i in $(seq 1 "$N"); do
    name="${base}v$i"
    # a distinct vary seed per campaign: route index · 1000 + i
    r=${base#t}
    "$BIN/simulate" --config "configs/campaigns/$base.toml" --vary $((r * 1000 + i)) --name "$name" --out "$OUT/$name" --force --quiet
    names+=("$name")
  done
done
start=$(date +%s)
# CONFIGS points nowhere: the campaigns exist, nothing is re-simulated
make --no-print-directory -k -j2 -f pipelines/campaign.mk OUT="$OUT" BIN="$BIN" CONFIGS="$OUT/no-configs" \
  CAMPAIGNS="${names[*]}" all > "$OUT/chain.log" 2>&1 || echo "generalize: some steps failed (see $OUT/chain.log)" >&2
end=$(date +%s)
[ "${NO_BUILD:-0}" = 1 ] && exit 0
{
  echo "# Varied campaigns: $N per route ($ROUTES), chain in $((end - start)) s"
  echo
  target/release/examples/generalize_table "$OUT" "${names[@]}"
} > "$OUT/table.md"
echo "generalize: $OUT/table.md" >&2
