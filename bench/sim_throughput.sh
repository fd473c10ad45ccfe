#!/usr/bin/env bash
# Offline `actemu sim` throughput (ticks × channels per second) of every
# shipped rig beside scipy.signal.dlsim of the same discrete systems in the
# same run, and how far their outputs differ (see bench/sim_throughput.py).
#
#   bench/sim_throughput.sh [--ticks N] [--repeat R] [--raw DIR]
#
# Python: ACTEMU_BENCH_PYTHON if set, else .venv at the repository root,
# given bench/requirements.txt (installed there if scipy is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q --bin actemu
py=${ACTEMU_BENCH_PYTHON:-}
if [ -z "$py" ]; then
  [ -x .venv/bin/python ] || python3 -m venv .venv
  py=.venv/bin/python
  "$py" -c 'import scipy, mcap' 2>/dev/null || "$py" -m pip install -q -r bench/requirements.txt
fi
exec "$py" bench/sim_throughput.py --actemu target/release/actemu "$@"
