#!/bin/bash
# run-in-vcan-vm.sh — run a command inside a throw-away Linux guest that has real SocketCAN
# virtual CAN interfaces (vcan0, vcan1 up), seeing this machine's filesystem.
#
# usage: run-in-vcan-vm.sh [--] CMD [ARGS...]      run CMD in the guest, exit with its status
#        run-in-vcan-vm.sh --prepare [uml|qemu|all] only build the cache (e.g. a CI setup step)
#        run-in-vcan-vm.sh --status                 print "BACKEND ready|absent CACHE"; exit 0
#                                                   if the chosen backend's cache is built, 3 if not
#        run-in-vcan-vm.sh --help
#
# Inside the guest VCAN_VM_GUEST=uml|qemu and VCAN_VM_NUM_VCAN=N are set (the marker that
# actemu-vcan's VcanEnv::detect() reads to know it already runs in the VM).
#
# The guest's / is this host's / (read-write unless VCAN_VM_READONLY=1), so a cargo-built
# test binary, python3, candump... run there unchanged.  CMD runs as root with the caller's
# exported environment and working directory, stdin=/dev/null, and its stdout/stderr streamed
# back to ours (as pipes, never a tty; if ours close early, the rest is discarded and CMD
# runs to completion).  Processes CMD leaves behind are killed.  Also usable as a cargo runner:
#   CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=/path/run-in-vcan-vm.sh cargo test
#
# Backends (VCAN_VM_BACKEND):
#   uml   Debian's User-Mode-Linux kernel, root = hostfs.  ~0.9 s per run, no KVM needed,
#         native CPU speed, but 1 CPU only and ~25 ms per fork/exec.  Default unless
#         hardware KVM is usable.
#   qemu  Debian's linux-image-amd64 under qemu-system-x86_64, root = 9p share.  With
#         hardware KVM (path untested here); otherwise TCG emulation (~5.5 s start, CPU ~17x
#         slower), but it has VCAN_VM_SMP CPUs (taskset -c 0,1 works).
#   auto  qemu if /dev/kvm is backed by VMX/SVM (kvm_intel/kvm_amd), else uml.  Note: the
#         /dev/kvm of a PVM host (module kvm_pvm) cannot run a stock kernel at useful speed.
#
# Environment knobs (all optional):
#   VCAN_VM_BACKEND=auto|uml|qemu   VCAN_VM_ACCEL=auto|kvm|tcg (qemu)
#   VCAN_VM_CACHE=/var/cache/vcan-vm   where build-cache.sh puts kernels, modules, initramfs
#   VCAN_VM_NUM_VCAN=2        number of vcan interfaces (vcan0..N-1)
#   VCAN_VM_MEM=1G            guest memory          VCAN_VM_SMP=2   CPUs (qemu only)
#   VCAN_VM_TIMEOUT=0         kill the VM after this many seconds (0 = never); exit 124
#   VCAN_VM_READONLY=0        1: share / read-only (then only TMPDIR=/run/tmp is writable)
#   VCAN_VM_RUNDIR_BASE=/tmp  where the per-run dir is made (must be on the shared fs)
#   VCAN_VM_DEBUG=0           1: copy the guest console (kernel log) to stderr, keep run dir
# Exit status: CMD's; 125 if the VM failed before reporting one; 124 on VCAN_VM_TIMEOUT.
set -uo pipefail

HERE=$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")" && pwd)
CACHE=${VCAN_VM_CACHE:-/var/cache/vcan-vm}
export VCAN_VM_CACHE=$CACHE
NUM_VCAN=${VCAN_VM_NUM_VCAN:-2}
MEM=${VCAN_VM_MEM:-1G}
SMP=${VCAN_VM_SMP:-2}
TIMEOUT=${VCAN_VM_TIMEOUT:-0}
READONLY=${VCAN_VM_READONLY:-0}
DEBUG=${VCAN_VM_DEBUG:-0}

die() { echo "run-in-vcan-vm: $*" >&2; exit 125; }
usage() { sed -n '2,/^set -uo/{/^set -uo/d;s/^# \{0,1\}//;p}' "$0"; }

hw_kvm() {   # /dev/kvm usable and backed by hardware virtualization (not PVM)?
    [ -w /dev/kvm ] && { [ -d /sys/module/kvm_intel ] || [ -d /sys/module/kvm_amd ]; }
}

pick_backend() {
    case ${VCAN_VM_BACKEND:-auto} in
        uml|qemu) echo "$VCAN_VM_BACKEND" ;;
        auto) if hw_kvm; then echo qemu; else echo uml; fi ;;
        *) die "VCAN_VM_BACKEND must be auto, uml or qemu" ;;
    esac
}

ensure_cache() {   # build-cache.sh is a no-op when the cache is up to date; it locks, so
                   # parallel first runs wait for one build
    "$HERE/build-cache.sh" "$1" || die "building the $1 cache failed"
}

# --- arguments ----------------------------------------------------------------------------
case ${1:-} in
    -h|--help) usage; exit 0 ;;
    --prepare)
        b=${2:-$(pick_backend)} || exit 125
        exec "$HERE/build-cache.sh" "$b" ;;
    --status)
        # Cheap (no build, no network): the cache is "ready" when its components were
        # completed once; a stale one (build-cache.sh edited since) is rebuilt by the next run.
        b=$(pick_backend) || exit 125
        if [ -f "$CACHE/common/.complete" ] && [ -f "$CACHE/$b/.complete" ]; then
            echo "$b ready $CACHE"; exit 0
        fi
        echo "$b absent $CACHE"; exit 3 ;;
    --) shift ;;
esac
[ $# -ge 1 ] || { usage >&2; exit 2; }

BACKEND=$(pick_backend) || exit 125
ensure_cache "$BACKEND"
BUSYBOX=$CACHE/common/busybox
command -v ip >/dev/null || [ -x /sbin/ip ] || [ -x /bin/ip ] \
    || die "the guest uses this host's iproute2 ('ip'); apt-get install iproute2"

# --- per-run directory: everything the guest needs to know, and where it answers ---------
mkdir -p "${VCAN_VM_RUNDIR_BASE:-/tmp}"
R=$(mktemp -d "${VCAN_VM_RUNDIR_BASE:-/tmp}/vcan-vm.XXXXXX") || die "mktemp failed"
case $R in *[!A-Za-z0-9_./-]*) die "run dir path must be plain (no spaces): $R" ;; esac
VM_PID='' FEED_PIDS=()
# The VM runs in its own session/process group (setsid), so that stopping it also reaches
# UML's helper processes (one host process per guest address space) and timeout's child.
stop_vm() {
    [ -n "$VM_PID" ] || return 0
    kill -TERM -- -"$VM_PID" 2>/dev/null
    for ((i = 0; i < 40; i++)); do kill -0 -- -"$VM_PID" 2>/dev/null || break; sleep 0.05; done
    kill -KILL -- -"$VM_PID" 2>/dev/null
    # UML can leave its process group while it shuts down (seen under load: the kernel
    # process stopped, still holding the console pipes, and the caller waited for EOF):
    # whatever names this run's dir goes too.
    pkill -KILL -f -- "$R/" 2>/dev/null
    wait "$VM_PID" 2>/dev/null
    VM_PID=
}
cleanup() {
    stop_vm
    for p in "${FEED_PIDS[@]}"; do kill "$p" 2>/dev/null; done
    if [ "$DEBUG" = 1 ]; then echo "run-in-vcan-vm: run dir kept: $R" >&2; else rm -rf "$R"; fi
}
trap cleanup EXIT
trap 'echo "run-in-vcan-vm: interrupted" >&2; exit 130' INT TERM HUP

cp "$HERE/guest-stage2.sh" "$R/guest-stage2.sh"
chmod 755 "$R/guest-stage2.sh"
MODULES=()
if [ "$BACKEND" = uml ]; then
    while read -r m; do MODULES+=("$CACHE/uml/modules/$m"); done < "$CACHE/uml/modules.order"
fi
{
    printf 'BACKEND=%q\nBUSYBOX=%q\nNUM_VCAN=%q\nREADONLY=%q\n' "$BACKEND" "$BUSYBOX" "$NUM_VCAN" "$READONLY"
    printf 'MODULES=('; [ ${#MODULES[@]} -gt 0 ] && printf '%q ' "${MODULES[@]}"; printf ')\n'
} > "$R/config"
# The caller's exported environment, one `export NAME=value` per line (%q-quoted).
for v in $(compgen -e); do
    case $v in PWD|OLDPWD|SHLVL|_|BASHOPTS|SHELLOPTS|BASH_*|VCAN_VM_GUEST) continue ;; esac
    printf 'export %s=%q\n' "$v" "${!v}"
done > "$R/env"
printf '%s' "$(pwd -P)" > "$R/cwd"
printf '%s\0' "$@" > "$R/argv"

# Output relay: the VM writes into two FIFOs; cat copies them to our stdout/stderr.  A
# read-write handle on each FIFO (fds 7, 8) means no open() of them ever blocks.  The VM
# process inherits these handles (QEMU opens the FIFO paths only later, after we dropped
# ours), so the cats see EOF exactly when the VM process is gone.
# If our stdout/stderr goes away (e.g. `... | head`), the relay keeps draining into
# /dev/null so the VM never blocks; CMD then runs to completion without SIGPIPE.
# (`sh -c`, not a bash subshell: that would inherit our traps.)
mkfifo "$R/out.fifo" "$R/err.fifo"
exec 7<>"$R/out.fifo" 8<>"$R/err.fifo"
sh -c 'trap "" PIPE; cat 2>/dev/null || exec cat >/dev/null' < "$R/out.fifo" 7>&- 8>&- &
FEED_PIDS+=($!)
sh -c 'trap "" PIPE; cat >&2 2>/dev/null || exec cat >/dev/null' < "$R/err.fifo" 7>&- 8>&- &
FEED_PIDS+=($!)
: > "$R/console.log"
CONSOLE_TAIL=
if [ "$DEBUG" = 1 ]; then tail -n +1 -f "$R/console.log" >&2 7>&- 8>&- & CONSOLE_TAIL=$!; fi

TO=()
[ "$TIMEOUT" != 0 ] && TO=(timeout -k 5 "$TIMEOUT")

# --- launch -------------------------------------------------------------------------------
if [ "$BACKEND" = uml ]; then
    # con0 = kernel console -> console.log; con1/con2 = the command's stdout/stderr.
    # UML's own messages (stdout/stderr of linux.uml) also go to console.log.
    # Boot-time savers: Debian's UML has raid6_pq built in, whose algorithm benchmark takes
    # ~0.85 s of a ~1 s boot (raid6 is only used by btrfs/md raid, not here), and 256 legacy
    # BSD ptys take another ~0.1-0.6 s to register (Unix98 /dev/pts is unaffected).
    [ "$READONLY" = 1 ] && rootmode=ro || rootmode=rw
    TMPDIR=/dev/shm setsid "${TO[@]}" "$CACHE/uml/linux.uml" \
        mem="$MEM" root=/dev/root rootfstype=hostfs rootflags=/ "$rootmode" \
        init="$R/guest-stage2.sh" quiet pty.legacy_count=0 initcall_blacklist=raid6_select_algo \
        umid="vcanvm-$$" uml_dir="$R" \
        con=null ssl=null con0=null,fd:3 con1=null,fd:4 con2=null,fd:5 \
        3>>"$R/console.log" 4>"$R/out.fifo" 5>"$R/err.fifo" \
        < /dev/null >> "$R/console.log" 2>&1 &
    VM_PID=$!
else
    QEMU=$(command -v qemu-system-x86_64 || true)
    QENV=()
    QFW=()
    if [ -z "$QEMU" ]; then
        Q=$CACHE/qemu/root
        QEMU=$Q/usr/bin/qemu-system-x86_64
        QENV=(env "LD_LIBRARY_PATH=$Q/usr/lib/x86_64-linux-gnu:$Q/lib/x86_64-linux-gnu"
              "QEMU_MODULE_DIR=$Q/usr/lib/x86_64-linux-gnu/qemu")
        QFW=(-L "$Q/usr/share/qemu" -L "$Q/usr/share/seabios" -L "$Q/usr/lib/ipxe/qemu")
    fi
    case ${VCAN_VM_ACCEL:-auto} in
        auto) if hw_kvm; then ACCEL=kvm; else ACCEL=tcg; fi ;;
        kvm|tcg) ACCEL=$VCAN_VM_ACCEL ;;
        *) die "VCAN_VM_ACCEL must be auto, kvm or tcg" ;;
    esac
    # shellcheck disable=SC2054  # (the comma is part of the -accel argument)
    if [ "$ACCEL" = kvm ]; then ACC=(-accel kvm -cpu host); else ACC=(-accel tcg,thread=multi -cpu max); fi
    ROOTSHARE=local,path=/,mount_tag=hostroot,security_model=none,multidevs=remap
    RUNSHARE=()
    if [ "$READONLY" = 1 ]; then
        ROOTSHARE+=,readonly=on
        RUNSHARE=(-virtfs "local,path=$R,mount_tag=vcanvmrun,security_model=none")
    fi
    # -nodefaults/-display none/-monitor none: no VGA, NIC, monitor; nothing touches our tty.
    # Serial = kernel console -> console.log; virtio-serial ports = the command's stdout/stderr.
    setsid "${TO[@]}" "${QENV[@]}" "$QEMU" "${QFW[@]}" -name vcan-vm -nodefaults -no-user-config \
        "${ACC[@]}" -m "$MEM" -smp "$SMP" -no-reboot -nic none -display none -monitor none \
        -kernel "$CACHE/qemu/$(cat "$CACHE/qemu/kernel")" -initrd "$CACHE/qemu/initramfs.cpio.gz" \
        -append "console=ttyS0 quiet panic=-1 vcanvm_run=$R vcanvm_ro=$READONLY" \
        -serial "file:$R/console.log" \
        -virtfs "$ROOTSHARE" "${RUNSHARE[@]}" \
        -device virtio-serial-pci,id=vser \
        -chardev "file,id=vout,path=$R/out.fifo" -device virtserialport,bus=vser.0,chardev=vout,name=vcanvm.stdout \
        -chardev "file,id=verr,path=$R/err.fifo" -device virtserialport,bus=vser.0,chardev=verr,name=vcanvm.stderr \
        < /dev/null >> "$R/console.log" 2>&1 &
    VM_PID=$!
fi
exec 7>&- 8>&-
# A UML kernel starved on a loaded machine sometimes aborts while it shuts
# down, after the command's status is written: bash would then append its
# "Aborted" job notice to the command's stderr. The status below says what
# happened (the command's own, or 125 with the console's tail).
wait "$VM_PID" 2>/dev/null
vm_rc=$?
kill -KILL -- -"$VM_PID" 2>/dev/null     # anything of the VM's still around
VM_PID=

# Drain the relays (bounded, in case a stray process still holds a FIFO).  Polling rather
# than a watchdog subshell: subshells would inherit our traps.
for ((i = 0; i < 100; i++)); do
    alive=0
    for p in "${FEED_PIDS[@]}"; do kill -0 "$p" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.05
done
[ -n "$CONSOLE_TAIL" ] && { sleep 0.2; kill "$CONSOLE_TAIL" 2>/dev/null; }

# Problems the guest found while setting itself up (before running CMD).
[ -s "$R/guest-messages" ] && cat "$R/guest-messages" >&2
if [ -s "$R/rc" ]; then
    rc=$(< "$R/rc")
elif rc=$(grep -a -o 'VCANVM_RC=[0-9]*' "$R/console.log" | tail -1 | cut -d= -f2) && [ -n "$rc" ]; then
    :
else
    if [ "$vm_rc" = 124 ] && [ "$TIMEOUT" != 0 ]; then
        echo "run-in-vcan-vm: VM killed after VCAN_VM_TIMEOUT=${TIMEOUT}s" >&2
        rc=124
    else
        echo "run-in-vcan-vm: the $BACKEND VM exited ($vm_rc) without the command's exit status; console:" >&2
        tail -n 30 "$R/console.log" >&2
        rc=125
    fi
fi
exit "$rc"
