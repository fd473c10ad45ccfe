#!/bin/bash
# ci-prepare.sh — make this machine ready for actemu's CAN tests. Idempotent: a second run
# does nothing but check (well under a second, plus one ~1 s VM boot as a smoke test).
#
# usage: tools/vcan-vm/ci-prepare.sh          (as root; .ci/run calls it before `cargo test`)
#
# 1. can-utils (cansend/candump/cangen, used by tests as foreign peers) and iproute2, through
#    apt-get, only if missing (`apt-get update` is run once only if the install fails).
# 2. If the host kernel has vcan (`ip link add dev vcan0 type vcan` works, or vcan0 exists),
#    vcan0/vcan1 are created and brought up and nothing else is needed: tests run natively.
# 3. Otherwise the micro-VM cache is built (`run-in-vcan-vm.sh --prepare`: Debian's
#    user-mode-linux, unpacked, not installed; ~42 MB download) in $VCAN_VM_CACHE
#    (default /var/cache/vcan-vm), and one VM is booted to check vcan0 is up inside.
# Knobs: VCAN_VM_CACHE, VCAN_VM_BACKEND (see run-in-vcan-vm.sh --help);
#        VCAN_CI_PREPARE_SMOKE=0 skips the smoke boot.
# Exit status: 0 when CAN tests can run (natively or in the VM), non-zero otherwise.
set -euo pipefail

HERE=$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")" && pwd)
T0=$(date +%s%N)
log() { printf 'vcan ci-prepare: %s\n' "$*" >&2; }
elapsed() { echo "$(( ($(date +%s%N) - T0) / 1000000 )) ms"; }

# --- 1. packages ------------------------------------------------------------------------
need=()
for c in cansend candump cangen; do command -v "$c" >/dev/null || { need+=(can-utils); break; }; done
command -v ip >/dev/null || need+=(iproute2)
if [ ${#need[@]} -gt 0 ]; then
    [ "$(id -u)" = 0 ] || { log "need root to apt-get install ${need[*]}"; exit 1; }
    export DEBIAN_FRONTEND=noninteractive
    apt_install() {
        apt-get install -y -q --no-install-recommends -o DPkg::Lock::Timeout=300 "${need[@]}" >/dev/null
    }
    log "installing ${need[*]}"
    if ! apt_install; then
        log "apt-get install failed; running apt-get update once"
        apt-get update -q >/dev/null
        apt_install
    fi
fi
log "packages ok ($(elapsed)): $(cansend 2>&1 | grep -o 'can-utils[^)]*' | head -1 || true)"

# --- 2. native vcan? ------------------------------------------------------------------------
native=1
for i in 0 1; do
    if ! ip link show dev "vcan$i" >/dev/null 2>&1; then
        ip link add dev "vcan$i" type vcan 2>/dev/null || { native=0; break; }
    fi
    ip link set dev "vcan$i" up 2>/dev/null || { native=0; break; }
done
if [ "$native" = 1 ]; then
    log "the host has vcan: vcan0/vcan1 are up, tests run natively; no VM needed ($(elapsed))"
    exit 0
fi

# --- 3. the micro-VM cache and a smoke boot ---------------------------------------------------
log "no vcan in this kernel; preparing the vcan micro-VM in ${VCAN_VM_CACHE:-/var/cache/vcan-vm}"
"$HERE/run-in-vcan-vm.sh" --prepare
log "VM cache ok ($(elapsed))"
if [ "${VCAN_CI_PREPARE_SMOKE:-1}" != 0 ]; then
    out=$(VCAN_VM_TIMEOUT=120 "$HERE/run-in-vcan-vm.sh" sh -c 'ip -br link show type vcan; echo "guest=$VCAN_VM_GUEST"')
    echo "$out" | sed 's/^/vcan ci-prepare: guest: /' >&2
    grep -q '^vcan0 .*UP' <<< "$out" || { log "smoke boot: vcan0 is not up in the VM"; exit 1; }
fi
log "ready ($(elapsed))"
