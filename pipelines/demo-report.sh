#!/usr/bin/env bash
# Summarise simulated campaigns as Markdown: what each campaign folder holds.
# usage: pipelines/demo-report.sh OUT_DIR CAMPAIGN...
set -euo pipefail
out=$1; shift
echo "# Demo campaigns"
echo
echo "Simulated with \`simulate\` from \`configs/campaigns/*.toml\` (seed values as defaults, see docs/campaign-config.md)."
echo "The seed's result tables are reproduced here once the processing tools land (issues for sync, milps-extract,"
echo "baseline-lsq, fuse and evaluate); until then this report lists the campaigns themselves."
echo
echo "| campaign | route | reverse | last crossing (s, reference clock) | crossings | UWB readings | camera events |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for c in "$@"; do
  d=$out/$c
  route=$(grep -m1 '^route' "$d/campaign.toml" | sed 's/.*= *"\(.*\)"/\1/')
  rev=$(grep -m1 '^reverse' "$d/campaign.toml" | sed 's/.*= *//')
  cross=$(($(wc -l < "$d/truth/crossings.csv") - 1))
  uwb=$(($(wc -l < "$d/raw/uwb.csv") - 1))
  dur=$(tail -n 1 "$d/truth/crossings.csv" | cut -d, -f1)
  cam=$(($(wc -l < "$d/raw/camera_events.csv") - 1))
  echo "| $c | $route | $rev | ${dur} | $cross | $uwb | $cam |"
done
