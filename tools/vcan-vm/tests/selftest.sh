#!/bin/bash
# selftest.sh [BACKEND...] — check run-in-vcan-vm.sh end to end (default backend: the one
# `auto` picks, uml on this project's machines; `selftest.sh uml qemu` checks both).
# Needs the backend's cache prepared (run-in-vcan-vm.sh --prepare BACKEND). Uses a private
# run-dir base, so it can run beside other VMs. Prints 'N passed, M failed'; exit 0 iff M=0.
set -u
HERE=$(cd "$(dirname "$(readlink -f "$0")")" && pwd)
V=$HERE/../run-in-vcan-vm.sh
W=$(mktemp -d /tmp/vcan-selftest.XXXXXX)
trap 'rm -rf "$W"' EXIT
export VCAN_VM_RUNDIR_BASE=$W/runs VCAN_VM_TIMEOUT=120
pass=0 fail=0
ok() { echo "ok   $1"; pass=$((pass + 1)); }
bad() { echo "FAIL $1${2:+: $2}"; fail=$((fail + 1)); }
check() {   # check NAME CMD...: CMD (a host-side shell function or command) must succeed
    local name=$1; shift
    if "$@"; then ok "$name"; else bad "$name"; fi
}
now_ms() { echo $(( $(date +%s%N) / 1000000 )); }

t_exit_codes() {
    local want got
    for want in 0 1 3 42; do
        "$V" sh -c "exit $want"; got=$?
        [ "$got" = "$want" ] || { echo "  exit $want came back as $got"; return 1; }
    done
    "$V" /nonexistent/command 2>/dev/null; got=$?
    [ "$got" = 127 ] || { echo "  command not found: $got, want 127"; return 1; }
    "$V" sh -c 'kill -9 $$'; got=$?
    [ "$got" = 137 ] || { echo "  SIGKILL: $got, want 137"; return 1; }
}

t_argv() {
    local want got
    want=$(printf '[%s]\n' "a b" "" $'two\nlines' '*' "'\"\$HOME\\" "-x")
    got=$("$V" printf '[%s]\n' "a b" "" $'two\nlines' '*' "'\"\$HOME\\" "-x")
    [ "$got" = "$want" ] || { echo "  argv: got $(printf %q "$got")"; return 1; }
}

t_env() {
    local got
    got=$(SELFTEST_VAL=$'x y\n"q" \'s\' $HOME' VCAN_VM_GUEST=bogus \
          "$V" sh -c 'printf "%s|%s|%s" "$SELFTEST_VAL" "$VCAN_VM_GUEST" "$VCAN_VM_NUM_VCAN"')
    [ "$got" = $'x y\n"q" \'s\' $HOME|'"$BACKEND|2" ] || { echo "  env: got $(printf %q "$got")"; return 1; }
}

t_cwd() {
    local d="$W/dir with spaces" got
    mkdir -p "$d"
    got=$(cd "$d" && "$V" pwd)
    [ "$got" = "$d" ] || { echo "  cwd: got $got"; return 1; }
}

t_stdout_stderr_stdin() {
    local out err
    out=$(echo "host stdin" | "$V" sh -c 'echo to-out; echo to-err >&2; cat; echo "stdin-done"' 2>"$W/err")
    err=$(< "$W/err")
    [ "$out" = $'to-out\nstdin-done' ] || { echo "  stdout: $(printf %q "$out")"; return 1; }
    [ "$err" = to-err ] || { echo "  stderr: $(printf %q "$err")"; return 1; }
    [ "$("$V" sh -c '[ -t 0 ] || [ -t 1 ] || [ -t 2 ] || echo no-tty')" = no-tty ] || { echo "  a tty"; return 1; }
}

t_big_output() {
    head -c 5000000 /dev/urandom > "$W/blob"
    "$V" sh -c "cat '$W/blob'; head -c 1000000 '$W/blob' >&2" > "$W/blob.out" 2> "$W/blob.err"
    cmp -s "$W/blob" "$W/blob.out" || { echo "  stdout not byte-exact ($(stat -c %s "$W/blob.out") bytes)"; return 1; }
    head -c 1000000 "$W/blob" | cmp -s - "$W/blob.err" || { echo "  stderr not byte-exact"; return 1; }
}

t_parallel_runs_keep_their_tails() {
    # Regression: the guest's cleanup SIGKILLed its own output relay (a backgrounded shell
    # function's $! is not the cat's pid), so on a loaded machine about 1 run in 16 lost the
    # end of its output, or all of it, and still exited 0. 8 VMs at once make that likely.
    # A run whose VM itself died (the runner's 125: a UML kernel can abort when
    # 8 of them starve on a loaded 2-core machine) is not what this checks: it
    # is said, and run once more on its own; a run that exits 0 must have all
    # of its output.
    local i n=8 bad=0 pids=()
    for ((i = 0; i < n; i++)); do
        "$V" sh -c 'seq 1 3000; echo END; echo ERR-END >&2' > "$W/par.$i.out" 2> "$W/par.$i.err" &
        pids+=($!)
    done
    for ((i = 0; i < n; i++)); do
        if ! wait "${pids[$i]}"; then
            rc=$?
            if [ "$rc" = 125 ]; then
                echo "     run $i: its VM died ($(grep -c . "$W/par.$i.err") stderr lines); once more alone"
                "$V" sh -c 'seq 1 3000; echo END; echo ERR-END >&2' > "$W/par.$i.out" 2> "$W/par.$i.err" || true
            fi
        fi
    done
    for ((i = 0; i < n; i++)); do
        if [ "$(wc -l < "$W/par.$i.out")" != 3001 ] || [ "$(tail -1 "$W/par.$i.out")" != END ] \
           || [ "$(tail -1 "$W/par.$i.err")" != ERR-END ]; then
            echo "  run $i: $(wc -l < "$W/par.$i.out") stdout lines, last $(tail -1 "$W/par.$i.out"); stderr last $(tail -1 "$W/par.$i.err")"
            bad=1
        fi
    done
    return $bad
}

t_streaming() {
    # The first line must reach us while the command is still running (it sleeps 3 s
    # before the second); a relay that buffered until exit would deliver both together.
    local t1='' t2='' line
    while IFS= read -r line; do
        case $line in first) t1=$(now_ms) ;; second) t2=$(now_ms) ;; esac
    done < <("$V" sh -c 'echo first; sleep 3; echo second')
    [ -n "$t1" ] && [ -n "$t2" ] || { echo "  lines missing"; return 1; }
    echo "     first line arrived $((t2 - t1)) ms before the second"
    [ $((t2 - t1)) -ge 1500 ] || return 1
}

t_vcan_links() {
    local got
    got=$("$V" sh -c 'ip -br link show type vcan' | awk '{print $1, ($3 ~ /UP/ ? "up" : "down")}' | tr '\n' ' ')
    [ "$got" = "vcan0 up vcan1 up " ] || { echo "  default: $got"; return 1; }
    got=$(VCAN_VM_NUM_VCAN=3 "$V" sh -c 'ip -br link show type vcan' | awk '{print $1}' | tr '\n' ' ')
    [ "$got" = "vcan0 vcan1 vcan2 " ] || { echo "  NUM_VCAN=3: $got"; return 1; }
    got=$(VCAN_VM_NUM_VCAN=0 "$V" sh -c 'ip -br link show type vcan | wc -l')
    [ "$got" = 0 ] || { echo "  NUM_VCAN=0: $got links"; return 1; }
}

t_can_utils() {
    # candump in the background, cansend until it has seen one frame.
    "$V" bash -c '
        candump -L -n 1 -T 10000 vcan0 > "$1" & d=$!
        for i in $(seq 100); do kill -0 $d 2>/dev/null || break; cansend vcan0 123#DEADBEEF; sleep 0.1; done
        wait $d' _ "$W/dump"
    grep -q ' vcan0 123#DEADBEEF$' "$W/dump" || { echo "  candump saw: $(cat "$W/dump")"; return 1; }
}

t_leftovers_and_timeout() {
    local got t0
    # A background process the command leaves behind is killed; the run does not hang.
    got=$("$V" sh -c 'sleep 1000 & echo started'); [ "$got" = started ] || return 1
    t0=$(now_ms)
    VCAN_VM_TIMEOUT=3 "$V" sleep 1000 2>/dev/null; got=$?
    [ "$got" = 124 ] || { echo "  timeout: $got, want 124"; return 1; }
    echo "     VCAN_VM_TIMEOUT=3 killed 'sleep 1000' after $(( $(now_ms) - t0 )) ms"
}

t_sigterm_stops_the_vm() {
    local pid rc i
    "$V" sleep 1000 & pid=$!
    for ((i = 0; i < 200; i++)); do pgrep -f "init=$VCAN_VM_RUNDIR_BASE/" >/dev/null && break; sleep 0.05; done
    sleep 0.5
    kill -TERM "$pid"; wait "$pid"; rc=$?
    [ "$rc" = 130 ] || { echo "  runner status after SIGTERM: $rc, want 130"; return 1; }
    sleep 0.2
    ! pgrep -f "$VCAN_VM_RUNDIR_BASE/" >/dev/null || { echo "  VM processes left: $(pgrep -af "$VCAN_VM_RUNDIR_BASE/")"; return 1; }
}

t_no_run_dirs_left() {
    [ -z "$(ls -A "$VCAN_VM_RUNDIR_BASE" 2>/dev/null)" ] || { echo "  left: $(ls "$VCAN_VM_RUNDIR_BASE")"; return 1; }
}

[ $# -gt 0 ] || set -- "$("$V" --status | cut -d' ' -f1)"
for BACKEND in "$@"; do
    export VCAN_VM_BACKEND=$BACKEND
    echo "== backend $BACKEND"
    if ! "$V" --status >/dev/null; then bad "$BACKEND: cache prepared" "run $V --prepare $BACKEND"; continue; fi
    ok "$BACKEND: --status says ready"
    t0=$(now_ms); "$V" true; echo "     trivial command: $(( $(now_ms) - t0 )) ms wall"
    check "$BACKEND: exit statuses 0 1 3 42, 127 not found, 137 SIGKILL" t_exit_codes
    check "$BACKEND: argv with spaces, newlines, empty, glob and quote chars" t_argv
    check "$BACKEND: env values pass intact; VCAN_VM_GUEST set by the guest" t_env
    check "$BACKEND: cwd with spaces" t_cwd
    check "$BACKEND: stdout/stderr separate, stdin is /dev/null, no tty" t_stdout_stderr_stdin
    check "$BACKEND: 5 MB stdout + 1 MB stderr byte-exact" t_big_output
    check "$BACKEND: output streams while the command runs" t_streaming
    check "$BACKEND: 8 parallel runs each deliver all of their output" t_parallel_runs_keep_their_tails
    check "$BACKEND: vcan0/vcan1 up; VCAN_VM_NUM_VCAN=3 and =0" t_vcan_links
    if command -v cansend >/dev/null && command -v candump >/dev/null; then
        check "$BACKEND: candump sees cansend's frame" t_can_utils
    else
        echo "SKIPPED $BACKEND: candump/cansend (can-utils not installed)"
    fi
    check "$BACKEND: leftover processes killed; VCAN_VM_TIMEOUT gives 124" t_leftovers_and_timeout
    check "$BACKEND: SIGTERM to the runner stops the VM (130, no processes left)" t_sigterm_stops_the_vm
    check "$BACKEND: no run dirs left behind" t_no_run_dirs_left
done
echo "selftest: $pass passed, $fail failed"
[ "$fail" = 0 ]
