#!/usr/bin/env bash
# Run a pipeline step only if its inputs exist; record what happened in a stamp file.
# usage: pipelines/need.sh STAMP FILE... -- COMMAND...
#   every FILE exists: run COMMAND; on success STAMP says "ran", on failure the step fails
#   a FILE is missing: STAMP says "skipped: needs FILE (missing)" and the step succeeds, so that
#   the methods that do not need that stream still run (a recorded campaign without UWB, …)
# (bash's own string operations rather than dirname and basename: make demo calls this some 70 times)
set -euo pipefail
stamp=$1; shift
missing=()
while [ "$#" -gt 0 ] && [ "$1" != "--" ]; do
  [ -e "$1" ] || missing+=("$1")
  shift
done
[ "$#" -gt 0 ] && shift
case $stamp in */*) dir=${stamp%/*}; dir=${dir:-/} ;; *) dir=. ;; esac
name=${stamp##*/}
[ -d "$dir" ] || mkdir -p "$dir"
# the toolkit's own file (nlos_io::outputs): a campaign folder holding it may be replaced
mark() { printf 'tool = "pipeline"\n' > "$dir/.$name.nlos"; }
if [ "${#missing[@]}" -gt 0 ]; then
  echo "skipped: needs ${missing[*]} (missing)" > "$stamp.tmp" && mv "$stamp.tmp" "$stamp"
  mark
  echo "pipeline: ${name%.done} skipped: needs ${missing[*]}" >&2
  exit 0
fi
"$@"
echo "ran" > "$stamp.tmp" && mv "$stamp.tmp" "$stamp"
mark
