#!/usr/bin/env bash
# Summarise simulated campaigns as Markdown: what each campaign folder holds.
# usage: pipelines/demo-report.sh OUT_DIR CAMPAIGN...
set -euo pipefail
out=$1; shift
echo "# Demo campaigns"
echo
echo "Simulated with \`simulate\` from \`configs/campaigns/*.toml\` (seed values as defaults, see docs/campaign-config.md),"
echo "then \`sync\` and \`milps-extract\` (pipelines/campaign.mk). The seed's result tables follow once \`fuse\` lands"
echo "(its issue); until then this report lists the campaigns, their clock models and the MILPS cycles."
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

echo
echo "## Clock models (sync) and MILPS cycles (milps-extract)"
echo
echo "| campaign | clock | offset (s) | drift (ppm) | ties | rms residual (ms) | MILPS cycles | kappa s1 (mGs·m³) |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for c in "$@"; do
  d=$out/$c
  n=$(sed -nE 's/.*: ([0-9]+) cycles written.*/\1/p' "$d/milps/extract.log")
  k=$(awk -F, '$1=="s1"{printf "%.2f", $2}' "$d/milps/kappa.csv")
  tail -n +2 "$d/synced/clock_models.csv" | while IFS=, read -r clock off drift ties rms; do
    printf '| %s | %s | %.6f | %.2f | %s | %s | %s | %s |\n' "$c" "$clock" "$off" "$drift" "$ties" "$(awk -v r="$rms" 'BEGIN{printf "%.2f", r * 1000}')" "$n" "$k"
  done
done
