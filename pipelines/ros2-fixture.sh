#!/usr/bin/env bash
# The ROS 2 fixture of `import` (tests/data/ros2/: imu.mcap and the values it holds), written by the
# official MCAP writer for Python, installed here into a virtual environment (out/ros2-venv).
#   pipelines/ros2-fixture.sh [OUT_DIR]      (default tests/data/ros2; the committed fixture)
set -euo pipefail
OUT=${1:-tests/data/ros2}
VENV=${VENV:-out/ros2-venv}
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet mcap==1.6.0 mcap-ros2-support==0.6.0 zstandard pyyaml
fi
"$VENV/bin/python" pipelines/ros2_fixture.py "$OUT"
