#!/usr/bin/env bash
# Cross-check of the linear Kalman filter and RTS smoother (nlos-core kalman::kf_rts) against
# filterpy's KalmanFilter and rts_smoother on the same constant-velocity data; installs filterpy
# into out/crosscheck/venv. Prints the largest differences and the speed ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
out=out/crosscheck/filterpy
mkdir -p "$out"
venv=out/crosscheck/venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet filterpy numpy
fi
cargo build --release --quiet -p nlos-tools --example kf_linear
"$venv/bin/python" - "$out" <<'PY'
import sys, time, subprocess, numpy as np
from filterpy.kalman import KalmanFilter, rts_smoother
out = sys.argv[1]
n, dt, q, r = 20000, 0.5, 0.05, 0.25
rng = np.random.default_rng(7)
F = np.array([[1, dt], [0, 1]]); Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
L = np.linalg.cholesky(Q); x = np.array([0.0, 1.0]); zs = []
for k in range(n):
    if k: x = F @ x + L @ rng.standard_normal(2)
    zs.append(x[0] + np.sqrt(r) * rng.standard_normal())
zs = np.array(zs)
np.savetxt(f"{out}/z.csv", zs, header="z", comments="", fmt="%.17e")
res = subprocess.run(["target/release/examples/kf_linear", f"{out}/z.csv", f"{out}/ours.csv", str(dt), str(q), str(r)],
                     check=True, capture_output=True, text=True)
t_ours = float(res.stdout.strip())
ours = np.loadtxt(f"{out}/ours.csv", delimiter=",", skiprows=1)
kf = KalmanFilter(dim_x=2, dim_z=1)
kf.F = F; kf.Q = Q; kf.H = np.array([[1.0, 0.0]]); kf.R = np.array([[r]])
kf.x = np.array([zs[0], 0.0]); kf.P = np.diag([r, 1.0])
t0 = time.perf_counter()
# filterpy: predict, then update, for every step but the first (the prior is at step 0)
xs, ps = [], []
for k, z in enumerate(zs):
    if k: kf.predict()
    kf.update(z)
    xs.append(kf.x.copy()); ps.append(kf.P.copy())
xs, ps = np.array(xs), np.array(ps)
Fs = np.array([F] * n); Qs = np.array([Q] * n)
sx, sp, _, _ = rts_smoother(xs, ps, Fs, Qs)
t_py = time.perf_counter() - t0
df = np.abs(ours[:, :2] - xs).max(); ds = np.abs(ours[:, 2:] - sx).max()
print(f"filter: largest difference {df:.3e}; smoother: largest difference {ds:.3e} ({n} steps)")
print(f"time: ours {t_ours:.4f} s, filterpy {t_py:.4f} s, ratio {t_py / t_ours:.1f}x")
assert df < 1e-9 and ds < 1e-9, "disagreement with filterpy"
PY
