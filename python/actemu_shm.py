"""Python client of the actemu iceoryx2 shared-memory port.

The ctypes structures below are byte-for-byte twins of the Rust payloads in
``crates/actemu-shm/src/payload.rs`` (layout table in the crate docs and the
README) and carry the same iceoryx2 type names, so iceoryx2 lets this client
open the rig's services. It needs the ``iceoryx2`` PyPI package at exactly
the version of the Rust crate (``python/requirements.txt``).

    client = actemu_shm.Client("my_rig", n_channels=4)
    seq = client.send_command([0.1, 0.0, 0.0, 0.0])          # all channels
    client.send_command({2: -0.05})                         # channel 2 only
    client.send_load_torque([10.0] * 4)
    state = client.receive_state()                          # State or None

``python actemu_shm.py --layout`` prints the layout as JSON, ``--layout-flat``
as lines (the Rust tests compare the latter with ``offset_of!``).
"""

from __future__ import annotations

import ctypes
import json
import sys
import time
from typing import Iterable, Mapping, Optional, Sequence, Union

import iceoryx2 as iox2

MAX_CHANNELS = 64
"""Fixed channel capacity of every payload; a rig uses the first n."""

CHANNELS_ATTRIBUTE = "actemu.channels"
"""Service attribute holding the rig's channel count."""

IOX2_VERSION = "0.10.0"
"""The iceoryx2 version the Rust side is built with."""

FLAG_NAMES = {
    0: "SATURATED",
    1: "RATE_LIMITED",
    2: "STALE",
    3: "REJECTED",
    4: "FAILURE",
    5: "POSITION_LIMITED",
}
"""``StateChannel.flags`` bit → name (actemu_core::Flags)."""


class Command(ctypes.Structure):
    """δc per channel (rad); bit i of ``valid_mask`` marks ``values[i]`` valid."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("valid_mask", ctypes.c_uint64),
        ("n_channels", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("values", ctypes.c_double * MAX_CHANNELS),
    ]

    @staticmethod
    def type_name() -> str:
        return "actemu.Command.v1"


class LoadTorque(ctypes.Structure):
    """TL per channel (model torque unit); same layout as :class:`Command`."""

    _fields_ = Command._fields_

    @staticmethod
    def type_name() -> str:
        return "actemu.LoadTorque.v1"


class StateChannel(ctypes.Structure):
    """One channel of a :class:`State`."""

    _fields_ = [
        ("cmd_applied", ctypes.c_double),
        ("load_torque", ctypes.c_double),
        ("delta", ctypes.c_double),
        ("delta_dot", ctypes.c_double),
        ("delta_ddot", ctypes.c_double),
        ("last_seq", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "actemu.StateChannel.v1"

    def flag_names(self) -> list[str]:
        return [n for b, n in FLAG_NAMES.items() if self.flags >> b & 1]


class State(ctypes.Structure):
    """The state of every channel after one tick."""

    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("t_s", ctypes.c_double),
        ("stamp_ns", ctypes.c_uint64),
        ("n_channels", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("channels", StateChannel * MAX_CHANNELS),
    ]

    @staticmethod
    def type_name() -> str:
        return "actemu.State.v1"

    def valid_channels(self) -> list[StateChannel]:
        return list(self.channels[: min(self.n_channels, MAX_CHANNELS)])


class ActemuShmError(Exception):
    """Base of the errors of this module."""


class RigNotRunning(ActemuShmError):
    """No emulator has created the rig's services."""


class ChannelCountMismatch(ActemuShmError):
    """The rig has another channel count than the client asked for."""

    def __init__(self, rig: str, rig_channels: Optional[int], requested: int):
        self.rig, self.rig_channels, self.requested = rig, rig_channels, requested
        have = "an undeclared number of" if rig_channels is None else str(rig_channels)
        super().__init__(
            f"rig {rig!r} has {have} channels, this client was opened for "
            f"{requested}; refusing to connect"
        )


def service_name(rig: str, kind: str) -> str:
    """``actemu/<rig>/<kind>``, kind one of command, load_torque, state."""
    return f"actemu/{rig}/{kind}"


def _channels_of(factory) -> Optional[int]:
    values = factory.attributes.key_values(iox2.AttributeKey.new(CHANNELS_ATTRIBUTE))
    if not values:
        return None
    try:
        return int(values[0].to_string())
    except ValueError:
        return None


Values = Union[Sequence[float], Mapping[int, float]]


class Client:
    """A client of one running rig: publishes commands and load torques,
    subscribes to the state stream. Opens (never creates) the services."""

    def __init__(self, rig: str, n_channels: int, timeout_s: float = 0.0):
        if not 1 <= n_channels <= MAX_CHANNELS:
            raise ValueError(f"channel count {n_channels} is out of range (1..={MAX_CHANNELS})")
        self.rig, self.n_channels = rig, n_channels
        self._command_seq = 0
        self._load_seq = 0
        # iceoryx2's signal handling off, as on the Rust side: Ctrl-C stays
        # Python's KeyboardInterrupt.
        self._node = (
            iox2.NodeBuilder.new()
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self._open()
                return
            except RigNotRunning:
                if time.monotonic() >= deadline:
                    raise
                time.sleep(0.02)

    def _open_service(self, kind: str, payload):
        name = iox2.ServiceName.new(service_name(self.rig, kind))
        try:
            factory = self._node.service_builder(name).publish_subscribe(payload).open()
        except iox2.PublishSubscribeOpenError as e:
            if "DoesNotExist" in str(e.args):
                raise RigNotRunning(
                    f"rig {self.rig!r} is not running (no service {service_name(self.rig, kind)})"
                ) from None
            raise ActemuShmError(
                f"rig {self.rig!r}: cannot open service {service_name(self.rig, kind)} ({e})"
            ) from e
        found = _channels_of(factory)
        if found != self.n_channels:
            raise ChannelCountMismatch(self.rig, found, self.n_channels)
        return factory

    def _open(self) -> None:
        state = self._open_service("state", State)
        command = self._open_service("command", Command)
        load = self._open_service("load_torque", LoadTorque)
        self._command_pub = command.publisher_builder().create()
        self._load_pub = load.publisher_builder().create()
        self._state_sub = state.subscriber_builder().create()
        self._services = (state, command, load)

    def _fill(self, msg, values: Values, mask: Optional[int]) -> None:
        msg.n_channels = self.n_channels
        if isinstance(values, Mapping):
            items = list(values.items())
        else:
            if len(values) != self.n_channels:
                raise ValueError(f"got {len(values)} values, the rig has {self.n_channels} channels")
            items = list(enumerate(values))
        computed = 0
        for ch, v in items:
            if not 0 <= ch < self.n_channels:
                raise ValueError(f"channel {ch} is out of range (the rig has {self.n_channels})")
            msg.values[ch] = float(v)
            computed |= 1 << ch
        msg.valid_mask = computed if mask is None else mask
        if msg.valid_mask >> self.n_channels:
            raise ValueError(f"valid mask {msg.valid_mask:#x} names a channel >= {self.n_channels}")

    def send_command(self, values: Values, mask: Optional[int] = None) -> int:
        """Sends δc (rad). ``values``: a sequence for all channels, or a
        {channel: value} map for some. Returns the sequence number."""
        self._command_seq += 1
        msg = Command(seq=self._command_seq)
        self._fill(msg, values, mask)
        msg.t_ns = time.monotonic_ns()  # CLOCK_MONOTONIC, as the Rust side
        self._command_pub.loan_uninit().write_payload(msg).send()
        return msg.seq

    def send_load_torque(self, values: Values, mask: Optional[int] = None) -> int:
        """Sends TL (model torque unit), like :meth:`send_command`."""
        self._load_seq += 1
        msg = LoadTorque(seq=self._load_seq)
        self._fill(msg, values, mask)
        msg.t_ns = time.monotonic_ns()
        self._load_pub.loan_uninit().write_payload(msg).send()
        return msg.seq

    def receive_state(self) -> Optional[State]:
        """The oldest queued state (a copy), or None."""
        sample = self._state_sub.receive()
        if sample is None:
            return None
        state = State()
        ctypes.memmove(ctypes.addressof(state), sample.payload(), ctypes.sizeof(State))
        return state

    def states(self, duration_s: float, poll_s: float = 0.0) -> Iterable[State]:
        """Yields states as they arrive for ``duration_s`` seconds."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            s = self.receive_state()
            if s is None:
                if poll_s:
                    time.sleep(poll_s)
                continue
            yield s

    def wait_for_seq(self, channel: int, seq: int, timeout_s: float = 5.0) -> State:
        """Busy-polls until a state echoes ``seq`` (or later) on ``channel``."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            s = self.receive_state()
            if s is not None and s.channels[channel].last_seq >= seq:
                return s
        raise TimeoutError(f"no state echoed seq {seq} on channel {channel} in {timeout_s} s")


def layout() -> dict:
    """Sizes, alignments and field offsets of the payloads, for cross-checks."""

    def describe(t):
        return {
            "type_name": t.type_name(),
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "offsets": {name: getattr(t, name).offset for name, _ in t._fields_},
        }

    return {t.__name__: describe(t) for t in (Command, LoadTorque, StateChannel, State)}


if __name__ == "__main__":
    if sys.argv[1:] == ["--layout"]:
        print(json.dumps(layout(), indent=1, sort_keys=True))
    elif sys.argv[1:] == ["--layout-flat"]:
        # One "Type.key value" line per fact, easy to parse without JSON.
        for tname, d in layout().items():
            print(f"{tname}.type_name {d['type_name']}")
            print(f"{tname}.size {d['size']}")
            print(f"{tname}.align {d['align']}")
            for field, off in d["offsets"].items():
                print(f"{tname}.offset.{field} {off}")
    else:
        print(__doc__)
