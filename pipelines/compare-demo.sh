#!/usr/bin/env bash
# Compare two run folders table by table (a make demo before and after a change that must not
# change behaviour): numbers to 1e-9 relative, text exactly, summary.csv as printed.
#   pipelines/compare-demo.sh out/demo-before out/demo [REL]
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 A B [REL]" >&2; exit 2; }
cargo build --release --quiet --example compare_folders
exec target/release/examples/compare_folders "$1" "$2" --rel "${3:-1e-9}"
