#!/usr/bin/env bash
# Cross-check `evaluate`'s APE (RMS and maximum of the position error against the truth) with evo's
# evo_ape on the same track and truth, exported as TUM files (t x y z qx qy qz qw).
# evo is installed here into a virtual environment; nothing of this is needed by `make test`.
# usage: pipelines/crosscheck-evo.sh [WORKDIR]   (default out/crosscheck/evo)
set -euo pipefail
work=${1:-out/crosscheck/evo}
bin=${BIN:-target/release}
mkdir -p "$work"
venv=$work/venv
if [ ! -x "$venv/bin/evo_ape" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet evo pyarrow pandas
fi
"$bin/simulate" --config configs/campaigns/t1.toml --out "$work/t1" --force --quiet
mkdir -p "$work/t1/fuse"
# a track that wanders off the truth: random-walk errors on x, y, z and a slow yaw error
"$venv/bin/python" - "$work/t1" <<'PY'
import sys, numpy as np, pandas as pd
d = sys.argv[1]
tr = pd.read_parquet(f"{d}/truth/trajectory.parquet")
rng = np.random.default_rng(42)
n = len(tr)
for c, s in (("x", 3e-3), ("y", 3e-3), ("z", 1e-3)):
    tr[c] = tr[c] + np.cumsum(rng.normal(0, s, n))
tr = tr.iloc[::2].reset_index(drop=True)   # 100 Hz, like a filter output
tr.to_parquet(f"{d}/fuse/wander.parquet")
PY
"$bin/evaluate" "$work/t1" --tum "$work/tum" --plots png --quiet
ours_rms=$(awk -F, 'NR==1{for(i=1;i<=NF;i++)h[$i]=i} NR==2{print $h["ape_rms_m"]}' "$work/t1/eval/summary.csv")
ours_max=$(awk -F, 'NR==1{for(i=1;i<=NF;i++)h[$i]=i} NR==2{print $h["ape_max_m"]}' "$work/t1/eval/summary.csv")
evo_out=$("$venv/bin/evo_ape" tum "$work/tum/t1_wander.truth.tum" "$work/tum/t1_wander.tum" 2>&1)
evo_rms=$(awk '$1=="rmse"{print $2}' <<<"$evo_out")
evo_max=$(awk '$1=="max"{print $2}' <<<"$evo_out")
echo "APE RMS: ours $ours_rms m, evo_ape $evo_rms m"
echo "APE max: ours $ours_max m, evo_ape $evo_max m"
python3 - "$ours_rms" "$evo_rms" "$ours_max" "$evo_max" <<'PY'
import sys
o, e, om, em = map(float, sys.argv[1:])
r1, r2 = abs(o - e) / e, abs(om - em) / em
print(f"relative difference: RMS {r1:.1e}, max {r2:.1e}")
sys.exit(0 if r1 < 1e-6 and r2 < 1e-6 else 1)
PY
