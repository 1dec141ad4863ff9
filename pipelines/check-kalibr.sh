#!/usr/bin/env bash
# Kalibr's imu.yaml as Kalibr reads it: `allan --kalibr` on the ADIS16405 recording, loaded with
# PyYAML (installed here into a virtual environment, out/kalibr-venv), every key Kalibr's
# ImuParameters reads present and a number where it wants one, the values equal to the
# coefficient table's N and K (converted to SI, the largest over the axes).
#   pipelines/check-kalibr.sh            (make crosscheck)
set -euo pipefail
SHARED=${SHARED:-../shared}
OUT=${OUT:-out/kalibr}
VENV=${VENV:-out/kalibr-venv}
mkdir -p "$OUT"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet pyyaml
fi
target/release/allan "$SHARED/data/allan/adis_16405_imu1.csv.gz" --columns gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z \
  --rate 100 --kind oadev --unit gyr=deg/s,acc=g --out "$OUT/adev.csv" --coeffs "$OUT/coeffs.csv" \
  --kalibr "$OUT/imu.yaml" --rostopic /adis/imu -q > /dev/null
"$VENV/bin/python" - "$OUT/imu.yaml" "$OUT/coeffs.csv" <<'PY'
import csv, math, sys, yaml
doc = yaml.safe_load(open(sys.argv[1]))
keys = {"accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
        "gyroscope_random_walk", "update_rate", "rostopic"}
missing = keys - set(doc)
assert not missing, f"missing keys {missing}"
for k in keys - {"rostopic"}:
    assert isinstance(doc[k], float), f"{k} is {type(doc[k]).__name__}, not a float: {doc[k]!r}"
assert doc["rostopic"] == "/adis/imu" and doc["update_rate"] == 100.0
si = {"acc": 9.80665, "gyr": math.pi / 180.0}
want = {}
for r in csv.DictReader(open(sys.argv[2])):
    if r["coefficient"] in ("kalibr_noise_density", "kalibr_random_walk") and r["value"]:
        sensor = {"acc": "accelerometer", "gyr": "gyroscope"}[r["channel"][:3]]
        key = sensor + ("_noise_density" if r["coefficient"] == "kalibr_noise_density" else "_random_walk")
        want[key] = max(want.get(key, 0.0), float(r["value"]) * si[r["channel"][:3]])
for k, v in want.items():
    assert abs(doc[k] / v - 1) < 1e-6, f"{k}: {doc[k]} in the yaml, {v} from the coefficients"
print("check-kalibr: PyYAML reads", sys.argv[1], "with every Kalibr key;",
      ", ".join(f"{k} {doc[k]:.4e}" for k in sorted(want)))
PY
