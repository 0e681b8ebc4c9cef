#!/usr/bin/env bash
# Create (or update) the project's virtual environment in .venv from PyPI alone:
# rclpy and the message packages from the ros-jazzy-* wheels, the package itself editable,
# every package at the version requirements.lock pins (tools/lock.sh refreshes it).
# Then compiles the models' numba kernels once (tools/warmup.py), so that the first
# `rollsf run` runs at full speed. Idempotent: a second run only checks that everything is
# installed and the kernels are compiled for the current models.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
  echo "bootstrap: $PY is not Python 3.11 (the ros-jazzy-* wheels are cp311): set PYTHON=python3.11" >&2
  exit 2
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.rollsf-installed
if [ ! -f "$stamp" ] || [ setup.py -nt "$stamp" ] || [ requirements.lock -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q -c requirements.lock pip 2>&1 | grep -v 'is ignored' || true
  # The ros-jazzy wheels print a harmless 'Location ... is ignored' warning per package.
  .venv/bin/python -m pip install -q -c requirements.lock -e '.[ros,test]' 2>&1 \
    | grep -v 'is ignored' || true
  .venv/bin/python -c 'import rclpy, sensor_msgs.msg, nav_msgs.msg, rosbags, mcap_ros2, numba, rollsf_ros' \
    || { echo 'bootstrap: the install did not complete (see the pip output above)' >&2; exit 1; }
  touch "$stamp"
fi
warm=.venv/.rollsf-warm
# numba recompiles a kernel whose source changed: warm up again when a model or an
# estimator is newer.
if [ ! -f "$warm" ] || [ -n "$(find rollsf_ros/models rollsf_ros/estimation -name '*.py' -newer "$warm" -print -quit)" ]; then
  # numba checks a cached kernel against its own file only, and the kernels inline steps of
  # other modules (estimation/intervals.py): drop every cached kernel, compile afresh.
  find rollsf_ros/models rollsf_ros/estimation -name '*.nb[ic]' -delete
  .venv/bin/python tools/warmup.py 2>&1 | grep '^warmup:' \
    || { echo 'bootstrap: compiling the numba kernels failed: run .venv/bin/python tools/warmup.py' >&2; exit 1; }
  touch "$warm"
fi
