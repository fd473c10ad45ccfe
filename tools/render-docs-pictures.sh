#!/usr/bin/env bash
# Remakes the README's pictures in docs/ with `actemu plot` (build first:
# cargo build). Run from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."
actemu=${ACTEMU:-target/debug/actemu}
inp=launch-configs/models/actor_models.inp
"$actemu" plot bode "$inp" \
  -t "Shuttle Elevon Actuator (without filter)" \
  -t "Shuttle Elevon Actuator (with 2nd order filter)" -o docs/elevon-bode.png
# A rudder step with a load and a reversal, through the rig's rate limit.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf 't,rudder.cmd,rudder.tl\n0,0.2,0\n0.15,-0.3,500\n0.3,0.05,0\n' >"$tmp/p.csv"
"$actemu" sim launch-configs/ema-rudder.toml --profile "$tmp/p.csv" --duration 0.5 \
  --log "$tmp/rudder.mcap" --overwrite
"$actemu" plot "$tmp/rudder.mcap" -s cmd -s cmd_applied -s delta -s delta_dot -s load -o docs/rudder-run.png
