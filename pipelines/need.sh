#!/usr/bin/env bash
# Run a pipeline step only if its inputs exist; record what happened in a stamp file.
# usage: pipelines/need.sh STAMP FILE... -- COMMAND...
#   every FILE exists: run COMMAND; on success STAMP says "ran", on failure the step fails
#   a FILE is missing: STAMP says "skipped: needs FILE (missing)" and the step succeeds, so that
#   the methods that do not need that stream still run (a recorded campaign without UWB, …)
set -euo pipefail
stamp=$1; shift
missing=()
while [ "$#" -gt 0 ] && [ "$1" != "--" ]; do
  [ -e "$1" ] || missing+=("$1")
  shift
done
[ "$#" -gt 0 ] && shift
mkdir -p "$(dirname "$stamp")"
if [ "${#missing[@]}" -gt 0 ]; then
  echo "skipped: needs ${missing[*]} (missing)" > "$stamp.tmp" && mv "$stamp.tmp" "$stamp"
  printf 'tool = "pipeline"\n' > "$(dirname "$stamp")/.$(basename "$stamp").nlos"
  echo "pipeline: $(basename "$stamp" .done) skipped: needs ${missing[*]}" >&2
  exit 0
fi
"$@"
echo "ran" > "$stamp.tmp" && mv "$stamp.tmp" "$stamp"
# the toolkit's own file (nlos_io::outputs): a campaign folder holding it may be replaced
printf 'tool = "pipeline"\n' > "$(dirname "$stamp")/.$(basename "$stamp").nlos"
