#!/usr/bin/env bash
# Benchmark `allan` against allantools (installed here into a virtual environment) on the same files:
#   1. one channel of 5·10⁷ samples, overlapping ADEV at octave τ: wall time of both, and the ratio;
#   2. the seed's case, 72 h at 200 Hz × 6 channels (51.84·10⁶ rows): wall time and peak memory.
# Each case is run ALLAN_RUNS times (default 3) and the medians are reported.
# usage: pipelines/bench-allan.sh [WORKDIR]   (default out/bench/allan; needs ~4 GB of disk)
set -euo pipefail
work=${1:-out/bench/allan}
bin=${BIN:-target/release}
mkdir -p "$work"
venv=$work/venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet allantools numpy pyarrow
fi
py=$venv/bin/python
"$py" - "$work" <<'PY'
import sys, os, numpy as np, pyarrow as pa, pyarrow.parquet as pq
work = sys.argv[1]
rng = np.random.default_rng(1)
one = os.path.join(work, "one_5e7.parquet")
if not os.path.exists(one):
    n = 50_000_000
    y = 0.003 * rng.standard_normal(n) + np.cumsum(1e-6 * rng.standard_normal(n))
    pq.write_table(pa.table({"gyr_x": y}), one, compression="none")
six = os.path.join(work, "six_72h.parquet")
if not os.path.exists(six):
    n = 72 * 3600 * 200
    cols = {}
    for c in ["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]:
        base = 9.81 if c == "acc_z" else 0.0
        sig = 0.015 if c.startswith("acc") else 0.0028
        cols[c] = (base + sig * rng.standard_normal(n)).astype(np.float64)
    cols["t"] = np.arange(n) / 200.0
    pq.write_table(pa.table(cols), six, compression="none", row_group_size=4_000_000)
PY
# each case runs ALLAN_RUNS times (default 3), ours and the peer alike, alternating; the medians
# are compared (one run of either moves by a third with what the machine did just before)
runs=${ALLAN_RUNS:-3}
median() { printf '%s\n' "$@" | sort -g | awk '{v[NR] = $1} END {print v[int((NR + 1) / 2)]}'; }
echo "== one channel, 5e7 samples, oadev, octave tau (median of $runs runs each)"
o_wall=(); o_kb=(); o_comp=(); p_comp=(); p_read=()
for i in $(seq "$runs"); do
  ours_log=$( { /usr/bin/time -f '%e %M' "$bin/allan" "$work/one_5e7.parquet" --columns gyr_x --rate 200 --kind oadev --taus octave --out "$work/ours_one.csv" --timing -q > /dev/null; } 2>&1)
  read -r w kb <<<"$(tail -n 1 <<<"$ours_log")"
  o_wall+=("$w"); o_kb+=("$kb")
  o_comp+=("$(sed -nE 's/.*prefix sums and deviations ([0-9.]+) s.*/\1/p' <<<"$ours_log")")
  peer=$("$py" - "$work" <<'PY'
import sys, time, pyarrow.parquet as pq, allantools, numpy as np
work = sys.argv[1]
t_read = time.perf_counter()
y = pq.read_table(f"{work}/one_5e7.parquet").column("gyr_x").to_numpy()
t0 = time.perf_counter()
taus, dev, err, n = allantools.oadev(y, rate=200.0, data_type="freq", taus="octave")
dt = time.perf_counter() - t0
read = t0 - t_read
np.savetxt(f"{work}/peer_one.csv", np.c_[taus, dev], delimiter=",", header="tau_s,dev", comments="")
print(f"{dt:.2f} {read:.2f}")
PY
)
  read -r c r <<<"$peer"
  p_comp+=("$c"); p_read+=("$r")
  echo "run $i: ours ${w} s end to end (${o_comp[-1]} s prefix sums and deviations); allantools ${c} s + ${r} s reading"
done
ours_s=$(median "${o_wall[@]}"); ours_kb=$(median "${o_kb[@]}"); ours_compute=$(median "${o_comp[@]}")
peer=$(median "${p_comp[@]}"); peer_read=$(median "${p_read[@]}")
echo "ours: ${ours_s} s end to end (of which ${ours_compute} s prefix sums and deviations), peak ${ours_kb} kB"
echo "allantools.oadev: ${peer} s compute, plus ${peer_read} s reading the file with pyarrow"
"$py" - "$work" "$ours_s" "$peer" "$ours_compute" "$peer_read" <<'PY'
import sys, csv
work, ours, peer, ours_c, peer_read = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
a = {round(float(r["tau_s"]), 9): float(r["dev"]) for r in csv.DictReader(open(f"{work}/ours_one.csv"))}
b = {round(float(r["tau_s"]), 9): float(r["dev"]) for r in csv.DictReader(open(f"{work}/peer_one.csv"))}
common = sorted(set(a) & set(b))
worst = max(abs(a[t] - b[t]) / b[t] for t in common)
print(f"agreement over {len(common)} taus: max relative difference {worst:.2e}")
print(f"speed ratio allantools/ours, end to end (file to result): {(peer + peer_read) / ours:.1f}x")
print(f"speed ratio allantools/ours, computation only: {peer / ours_c:.1f}x")
PY
six_case() {
  local kind=$1 out=$2 walls=() kbs=() w kb
  for i in $(seq "$runs"); do
    read -r w kb <<<"$( { /usr/bin/time -f '%e %M' "$bin/allan" "$work/six_72h.parquet" --columns acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z --kind "$kind" --out "$work/$out" -q > /dev/null; } 2>&1 | tail -n 1)"
    walls+=("$w"); kbs+=("$kb")
  done
  echo "$(median "${walls[@]}") $(median "${kbs[@]}") ${walls[*]}"
}
echo "== 72 h at 200 Hz x 6 channels, adev (the seed's), octave tau (median of $runs runs)"
read -r six_s six_kb six_all <<<"$(six_case adev ours_six.csv)"
echo "ours: ${six_s} s (runs: ${six_all}), peak memory $((six_kb / 1024)) MiB (the file holds $((72*3600*200*7*8/1024/1024)) MiB of float64)"
read -r six_s six_kb six_all <<<"$(six_case oadev ours_six_o.csv)"
echo "ours, oadev: ${six_s} s (runs: ${six_all}), peak memory $((six_kb / 1024)) MiB"
