#!/usr/bin/env bash
# End-to-end latency through the emulator over iceoryx2, beside raw
# iceoryx2 ping-pong of the same payloads measured in the same run.
#
#   client publish (Command, 544 B) → the first State (3616 B) whose
#   sequence echo carries that command
#
# for the shipped Shuttle elevon rig at 1 kHz and 10 kHz, both processes
# confined to `taskset -c 0,1`, busy-polling clients. Raw ping-pong is the
# same client against `actemu-shm-peer pong` (a ShmPort echoing in a busy
# loop). Usage: bench/shm_latency.sh [samples]   (default 5000)
set -euo pipefail
cd "$(dirname "$0")/.."
samples=${1:-5000}
cargo build --release -q -p actemu --bin actemu
cargo bench -q -p actemu-shm --bench pingpong --no-run
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

echo "## raw iceoryx2 ping-pong (no emulator)"
ACTEMU_BENCH_SAMPLES=$samples cargo bench -q -p actemu-shm --bench pingpong 2>/dev/null | grep -E '^\||^[a-z]' || true

for rate in 1000 10000; do
  name="shm-bench-$rate-$$"
  sed -e "0,/^name = .*/s//name = \"$name\"/" -e "s/^rate_hz = .*/rate_hz = $rate/" \
      -e "s#models/actor_models.inp#$PWD/launch-configs/models/actor_models.inp#" \
      -e '/^\[log\]/,$d' launch-configs/shuttle-elevons.toml > "$dir/rig-$rate.toml"
  taskset -c 0,1 target/release/actemu run "$dir/rig-$rate.toml" --duration 60 -q > "$dir/run-$rate.log" 2>&1 &
  pid=$!
  sleep 1
  echo
  echo "## through actemu run at $rate Hz (4 channels)"
  ACTEMU_BENCH_RIG=$name ACTEMU_BENCH_CHANNELS=4 ACTEMU_BENCH_SAMPLES=$samples \
    cargo bench -q -p actemu-shm --bench pingpong 2>/dev/null | grep -E '^\||^[a-z]' || true
  kill -TERM $pid; wait $pid || true
  grep -E 'overruns|wake|TET' "$dir/run-$rate.log" | head -4 || true
done
