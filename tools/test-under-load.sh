#!/usr/bin/env bash
# The whole suite (tools/test-all.sh, what CI runs) while a CPU hog keeps
# every core busy: the tests must wait for the events they need and never
# depend on timing, so they pass on a loaded machine too.
#
#   tools/test-under-load.sh [RUNS]     RUNS times in a row (default 3);
#                                       stops at the first failing run
#
# The hog is one busy loop per core at normal priority (no package needed);
# it is killed when this script exits, however it exits. Extra arguments
# for cargo test go through CARGO_TEST_ARGS, as with test-all.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
hogs=()
stop_hogs() {
  for p in "${hogs[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap stop_hogs EXIT
for _ in $(seq "$(nproc)"); do
  (while :; do :; done) &
  hogs+=($!)
done
echo "test-under-load: ${#hogs[@]} busy loops on $(nproc) cores; $runs runs of tools/test-all.sh"
for i in $(seq "$runs"); do
  echo "=== test-under-load: run $i of $runs ($(date -u +%H:%M:%S))"
  tools/test-all.sh
done
echo "test-under-load: $runs of $runs runs passed"
