#!/usr/bin/env bash
# The one command that runs every test of actemu, exactly what CI runs
# (.ci/run calls it after installing system packages).
#
# It sets up what the tests need that the project can provide itself:
#   - .venv: a Python venv with the pinned interop packages
#     (tools/requirements-test.txt), reused while the pins are unchanged;
#   - the vcan micro-VM cache, when the CAN harness is present;
# then runs fmt, clippy (which also checks the benches), rustdoc and the
# whole test suite.
#
# Environment:
#   ACTEMU_SKIP_LINT=1   skip fmt/clippy/rustdoc (quick local runs)
#   CARGO_TEST_ARGS      extra arguments for `cargo test` (e.g. a filter)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD

step() { printf '\n=== %s\n' "$*"; }

# --- Python venv with the pinned interop packages -----------------------
req=tools/requirements-test.txt
stamp=.venv/.requirements.sha256
want=$(cat "$req" $(sed -n 's/^-r \.\.\/\(.*\)/\1/p' "$req") | sha256sum | cut -d' ' -f1)
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  step "python venv (.venv) from $req"
  # The interpreter the venv is made from: a real one, not a pyenv shim
  # (shims spawn many processes, which is slow inside the vcan micro-VM).
  py=$(command -v python3)
  if command -v pyenv >/dev/null 2>&1; then py=$(pyenv which python3 2>/dev/null || echo "$py"); fi
  "$py" -m venv .venv
  .venv/bin/pip install --quiet --disable-pip-version-check --upgrade pip
  (cd tools && "$root/.venv/bin/pip" install --quiet --disable-pip-version-check -r requirements-test.txt)
  echo "$want" > "$stamp"
fi
export ACTEMU_PYTHON="$root/.venv/bin/python"
# The ROS 2 test interlock: a DDS participant in the host network namespace
# (a test that forgot its private namespace) is refused.
export ACTEMU_DDS_REQUIRE_PRIVATE_NETNS=1

# --- vcan micro-VM cache (CAN tests) -------------------------------------
if [ -x tools/vcan-vm/ci-prepare.sh ]; then
  step "vcan micro-VM"
  tools/vcan-vm/ci-prepare.sh
fi

# --- lint ----------------------------------------------------------------
if [ "${ACTEMU_SKIP_LINT:-0}" != 1 ]; then
  step "cargo fmt --check"
  cargo fmt --all --check
  step "cargo clippy -D warnings"
  cargo clippy --workspace --all-targets --all-features -- -D warnings
  step "rustdoc -D warnings"
  RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet
fi

# --- tests ---------------------------------------------------------------
step "cargo test --workspace"
# shellcheck disable=SC2086
cargo test --workspace --all-features --no-fail-fast ${CARGO_TEST_ARGS:-}
# The benches are type-checked by clippy --all-targets above; building them
# would cost a whole release build of the workspace.
