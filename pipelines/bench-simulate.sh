#!/usr/bin/env bash
# Time `simulate` on every default campaign, pinned to one core (taskset), simulation and writing separately.
set -euo pipefail
bin=${BIN:-target/release}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
printf '| campaign | recording (s) | IMU samples | simulate (s) | write (s) |\n| --- | --- | --- | --- | --- |\n'
for c in t1 t2 t1r t2r t3 t3r; do
  line=$(${TASKSET:-taskset -c 0} "$bin/simulate" --config "configs/campaigns/$c.toml" --out "$out/$c" --quiet 2>&1 >/dev/null)
  rec=$(sed -E 's/.* — ([0-9.]+) s on the reference clock.*/\1/' <<<"$line")
  n=$(sed -E 's/.* ([0-9]+) IMU samples.*/\1/' <<<"$line")
  sim=$(sed -E 's/.*simulated in ([0-9.]+) s.*/\1/' <<<"$line")
  wr=$(sed -E 's/.*written in ([0-9.]+) s.*/\1/' <<<"$line")
  printf '| %s | %s | %s | %s | %s |\n' "$c" "$rec" "$n" "$sim" "$wr"
done
