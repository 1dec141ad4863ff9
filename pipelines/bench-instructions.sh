#!/usr/bin/env bash
# The instructions every tool of make demo's pipeline executes (valgrind --tool=callgrind), for
# this build and, with BEFORE, an earlier one, side by side: on this machine the wall time of
# the same work moves by a quarter from run to run, an instruction count not at all, so a change
# of a few per cent shows here and nowhere else (docs/benchmarks.md, "make demo").
#   BEFORE=<folder of an earlier build's tools> pipelines/bench-instructions.sh [OUT] [CAMPAIGNS]
#   (BIN=<tools>, default target/release; OUT default out/bench-instructions; CAMPAIGNS default
#   make demo's six). Each build's pipeline runs once, one tool at a time under callgrind (about
#   50 times slower: some 10 minutes for the six campaigns, the two builds side by side).
# Prints one markdown table: each tool (fuse by its flags), its runs, the instructions of each
# build and their ratio; then whether the two pipelines' tables are identical (compare_folders at
# tolerance 0). Reads nothing of the builds' own run folders.
set -euo pipefail
out=${1:-out/bench-instructions}
campaigns=${2:-t1 t2 t1r t2r t3 t3r}
bin=${BIN:-target/release}
before=${BEFORE:-}
tools=(simulate sync allan milps-extract baseline-lsq fuse evaluate)
command -v valgrind > /dev/null || { echo "bench-instructions: valgrind is not installed (it counts the instructions)" >&2; exit 1; }
for b in "$bin" $before; do
  for t in "${tools[@]}"; do
    [ -x "$b/$t" ] || { echo "bench-instructions: $b/$t: no such tool (build it, or give BIN/BEFORE)" >&2; exit 1; }
  done
done
rm -rf "$out"
mkdir -p "$out"
# a folder of wrappers per build: each tool runs its real binary under callgrind, one count file
# per process (%p); make's rules see the wrappers as the tools
wrap() {
  local name=$1 real=$2 w="$out/$1/bin"
  mkdir -p "$w" "$out/$name/counts"
  for t in "${tools[@]}"; do
    printf '#!/bin/sh\nexec valgrind --tool=callgrind --callgrind-out-file=%s/%%p.out %s "$@"\n' \
      "$(realpath "$out/$name/counts")" "$(realpath "$real/$t")" > "$w/$t"
    chmod +x "$w/$t"
  done
}
pipeline() {
  make --no-print-directory -j1 -f pipelines/campaign.mk OUT="$out/$1/run" BIN="$out/$1/bin" \
    CAMPAIGNS="$campaigns" STATIC=static all > "$out/$1/make.log" 2>&1 \
    || { echo "bench-instructions: the $1 pipeline failed (see $out/$1/make.log)" >&2; return 1; }
}
names=(this)
wrap this "$bin"
[ -z "$before" ] || { names+=(before); wrap before "$before"; }
pids=()
for n in "${names[@]}"; do pipeline "$n" & pids+=($!); done
for p in "${pids[@]}"; do wait "$p"; done
# per count file: the tool and its flags (a fuse run by its method's flags, the rest by name)
# and its instructions; summed by that key
sums() {
  for f in "$out/$1/counts"/*.out; do
    awk '/^cmd:/ { n = split($2, p, "/"); key = p[n]
                   if (key == "fuse") { for (i = 4; i <= NF; i++) if ($i != "--quiet" && $(i-1) != "--config" && $i != "--config") key = key " " $i } }
         /^summary:/ { print key "|" $2; exit }' "$f"
  done | awk -F'|' '{ s[$1] += $2; c[$1]++ } END { for (k in s) printf "%s|%d|%.0f\n", k, c[k], s[k] }' | sort
}
sums this > "$out/this.sums"
if [ -z "$before" ]; then
  echo "| tool | runs | instructions (10⁹) |"
  echo "| --- | --- | --- |"
  awk -F'|' '{ t += $3; printf "| `%s` | %d | %.2f |\n", $1, $2, $3 / 1e9 } END { printf "| all | | %.2f |\n", t / 1e9 }' "$out/this.sums"
  exit 0
fi
sums before > "$out/before.sums"
echo "| tool | runs | before (10⁹) | this build (10⁹) | ratio |"
echo "| --- | --- | --- | --- | --- |"
join -t'|' -a1 -a2 -e 0 -o 0,1.2,1.3,2.3 "$out/before.sums" "$out/this.sums" \
  | awk -F'|' '{ b += $3; a += $4; r = ($3 > 0) ? sprintf("%.3f", $4 / $3) : "new"
                 printf "| `%s` | %d | %.2f | %.2f | %s |\n", $1, $2, $3 / 1e9, $4 / 1e9, r }
               END { printf "| all | | %.2f | %.2f | %.3f |\n", b / 1e9, a / 1e9, a / b }'
cargo build --release --quiet --example compare_folders
target/release/examples/compare_folders "$out/before/run" "$out/this/run" --rel 0 | tail -n 1
