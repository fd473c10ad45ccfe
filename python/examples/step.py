#!/usr/bin/env python3
"""Send a step command and a load torque to a running actemu rig over
iceoryx2 and print the state stream.

    .venv/bin/python python/examples/step.py --rig shuttle_elevons --channels 4 \
        --channel 0 --step 0.1 --load-torque 500 --duration 0.5

With --expect-echo it exits non-zero unless a state echoes the step's
sequence number with the load torque sent (used by the tests).
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import actemu_shm  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", required=True)
    ap.add_argument("--channels", type=int, required=True)
    ap.add_argument("--channel", type=int, default=0, help="channel to step (default 0)")
    ap.add_argument("--step", type=float, default=0.1, help="step size, rad (default 0.1)")
    ap.add_argument("--load-torque", type=float, default=0.0, help="TL on every channel")
    ap.add_argument("--duration", type=float, default=0.2, help="seconds of state to print")
    ap.add_argument("--states", type=int, default=None,
                    help="instead of --duration: the first n states after the echo, "
                         "however long they take (up to --timeout)")
    ap.add_argument("--every", type=int, default=1, help="print every n-th state")
    ap.add_argument("--timeout", type=float, default=10.0, help="wait this long for the rig")
    ap.add_argument("--expect-echo", action="store_true")
    a = ap.parse_args()
    # iceoryx2 warns "No config file was loaded" otherwise.
    actemu_shm.iox2.set_log_level(actemu_shm.iox2.LogLevel.Error)

    try:
        client = actemu_shm.Client(a.rig, a.channels, timeout_s=a.timeout)
    except actemu_shm.ActemuShmError as e:
        print(f"step.py: {e}", file=sys.stderr)
        return 2

    tl_seq = client.send_load_torque([a.load_torque] * a.channels)
    seq = client.send_command({a.channel: a.step})
    print(f"sent load torque seq {tl_seq} ({a.load_torque} on all channels), "
          f"step seq {seq} ({a.step} rad on channel {a.channel})")
    try:
        echo = client.wait_for_seq(a.channel, seq, timeout_s=a.timeout)
    except TimeoutError as e:
        print(f"step.py: {e}", file=sys.stderr)
        return 1
    ch = echo.channels[a.channel]
    print(f"ECHO seq={ch.last_seq} tick={echo.tick} cmd_applied={ch.cmd_applied!r} "
          f"load_torque={ch.load_torque!r}")
    # cmd_applied is the command after the rig's effects chain (a rate limit
    # or a clip changes it); the sequence echo and the load torque are exact.
    if a.expect_echo and (ch.last_seq != seq or ch.load_torque != a.load_torque):
        print("step.py: the echoed state does not carry the values sent", file=sys.stderr)
        return 1

    print(f"{'tick':>8} {'t_s':>9} {'delta':>12} {'delta_dot':>12} {'delta_ddot':>12} "
          f"{'seq':>4} flags")
    states = client.states(a.duration, poll_s=0.0002) if a.states is None \
        else first_states(client, a.states, a.timeout)
    for i, s in enumerate(states):
        if i % a.every:
            continue
        c = s.channels[a.channel]
        print(f"{s.tick:>8} {s.t_s:>9.4f} {c.delta:>12.6g} {c.delta_dot:>12.6g} "
              f"{c.delta_ddot:>12.6g} {c.last_seq:>4} {','.join(c.flag_names()) or '-'}")
    return 0


def first_states(client, n, timeout_s):
    """The next ``n`` states, waited for: a count that does not depend on
    how fast this process is scheduled (tests use it on a busy machine)."""
    end = time.monotonic() + timeout_s
    got = 0
    while got < n:
        s = client.receive_state()
        if s is None:
            if time.monotonic() > end:
                print(f"step.py: only {got} of {n} states arrived in {timeout_s} s",
                      file=sys.stderr)
                sys.exit(1)
            time.sleep(0.0002)
            continue
        got += 1
        yield s


if __name__ == "__main__":
    sys.exit(main())
