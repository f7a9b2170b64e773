"""The one receive/send port on a python-can bus (``BusABC`` shape: a public
``recv`` owns timeouts and filtering; ``drain`` and ``send`` build on it).

Every node of ours -- the daemon, the plant node, the contract peer and the
tests' scripted peers -- reads and writes the bus through a ``BusPort``, so the
filtering is the same everywhere:

* our own frames (``own_ids``: udp_multicast echoes what we send) are ignored:
  one whose bytes are among the last ``ECHO_WINDOW`` we sent with that ID is an
  echo (``echoes``); any other is a foreign sender of our IDs (``foreign``:
  its counter/CRC sequence is not ours), counted and dropped;
* extended-ID (29-bit) frames, error frames and remote frames never match a
  contract frame: counted (``extended``, ``error_frames``, ``remote_frames``)
  and dropped; SocketCAN's error frames also move ``can`` (``canerror.CanState``:
  error-passive and bus-off counted, bus-off until a restart or a valid frame),
  which the daemon's supervisor reads every cycle;
* a receive error is transient when good traffic follows it (one stray datagram
  on a multicast group, one malformed message): counted in ``receive_errors``
  and skipped. It is fatal when receive errors go on for ``fatal_after_s``
  without one read in between that worked (a frame, or nothing waiting) (an interface down, bus-off, a dead socket):
  ``recv`` then raises one ``BusFatalError``, which the daemon turns into the
  ramp-out and a non-zero exit.

One send path: ``send(name, values)`` builds the E2E-protected payload (alive
counter and CRC) and ``send_frame`` puts any 8-byte standard frame out; a
full TX queue or a send error is counted (``tx_errors``), never raised: the
peer's staleness check sees a missing frame. ``send_timeout`` 0 (the daemon)
never waits for the transport; None (peers, the plant node) waits until sent.

``listeners`` (e.g. a ``can.Logger`` for a candump log) see every frame that
passes the filter and every frame sent, with direction (``is_rx``) and, when
the caller passes one, its time ``t`` (simulated time on a bench).
"""

from __future__ import annotations

import time
from collections import deque

import can

from ..errors import BusFatalError
from .canerror import BUS_OFF, CanState
from .codec import BusCodec
from .receive import Receiver, Transmitter

MAX_DRAIN = 1024        # frames per drain: a flood cannot hold the loop in one drain
ECHO_WINDOW = 32        # frames sent per ID an echo may lag behind (64 ms of 2 ms frames; the loop sends none
                        # while it stalls, so a stall does not age the window)


class BusPort:
    def __init__(self, bus: can.BusABC, codec: BusCodec, own_ids=(), fatal_after_s: float = 0.05,
                 send_timeout: float | None = None):
        self.bus = bus
        self.codec = codec
        self.own_ids = frozenset(own_ids)
        self.fatal_after_s = fatal_after_s
        self.send_timeout = send_timeout          # None: block until sent; 0: never wait (the daemon's loop)
        self.tx = Transmitter(codec)
        self._frame_ids = {spec.name: spec.frame_id for spec in codec.messages}
        self._out: dict[int, can.Message] = {}     # frame ID -> the Message sent, its 8 bytes rewritten each time
        self.listeners: list = []
        self.received = 0
        self.echoes = 0
        self.foreign = 0                 # frames with one of our IDs that we did not send
        self._sent = {i: deque(maxlen=ECHO_WINDOW) for i in self.own_ids}   # id -> payloads sent lately
        self.extended = 0
        self.can = CanState()            # the CAN controller's state, from SocketCAN's error frames
        self.remote_frames = 0
        self.receive_errors = 0
        self.last_receive_error = ""
        self.tx_errors = 0
        self._error_since: float | None = None     # start of the current run of receive errors

    @classmethod
    def for_node(cls, bus: can.BusABC, codec: BusCodec, node: str, **kw) -> "BusPort":
        return cls(bus, codec, {s.frame_id for s in codec.sent_by(node)}, **kw)

    # --- receive -----------------------------------------------------------------
    def recv(self, timeout: float, t: float | None = None) -> can.Message | None:
        """The next frame that may be a contract frame, or None after ``timeout`` s."""
        end = None if timeout <= 0.0 else time.monotonic() + timeout
        remaining = max(timeout, 0.0)
        while True:
            failed = False
            try:
                msg = self.bus.recv(timeout=remaining)
            except (can.CanError, OSError) as exc:
                self._receive_error(exc)
                failed = True
            else:
                self._error_since = None          # the read worked (a frame, or nothing waiting)
                if msg is None:
                    return None
                if self._take(msg, t):
                    return msg
            if end is None:
                if failed:
                    return None               # a poll that failed: the caller's next cycle polls again
                continue                      # a poll that skipped a frame: look at the next one
            remaining = end - time.monotonic()
            if remaining <= 0.0:
                return None

    def _take(self, msg: can.Message, t: float | None) -> bool:
        """The filter (the module doc): True for a frame that may be a contract
        frame; any other is counted here and dropped."""
        if msg.is_error_frame:
            self.can.on_error_frame(msg.arbitration_id, msg.data)
        elif msg.is_remote_frame:
            self.remote_frames += 1
        elif msg.is_extended_id:
            self.extended += 1
        elif msg.arbitration_id in self.own_ids:
            sent, data = self._sent[msg.arbitration_id], bytes(msg.data)
            if data in sent:
                sent.remove(data)
                self.echoes += 1
            else:
                self.foreign += 1
        else:
            self.received += 1
            self.can.on_good_frame()
            if self.listeners:
                self._log(msg, True, t)
            return True
        return False

    def _receive_error(self, exc: Exception) -> None:
        now = time.monotonic()
        self.receive_errors += 1
        self.last_receive_error = f"{type(exc).__name__}: {exc}"
        if self._error_since is None:
            self._error_since = now
        elif now - self._error_since >= self.fatal_after_s:
            raise BusFatalError(f"receive keeps failing for {now - self._error_since:.3f} s "
                                f"({self.receive_errors} errors): {self.last_receive_error}") from exc

    def drain(self, receiver: Receiver, t: float) -> int:
        """Feed every waiting frame to ``receiver`` at time ``t``; how many. (``recv``
        with no wait, its loop unrolled here: one call less per frame; a plain data
        frame of another sender, the usual one, passes ``_take``'s filter inline.)"""
        n = 0
        recv, take, feed, own, can_state = self.bus.recv, self._take, receiver.feed, self.own_ids, self.can
        while n < MAX_DRAIN:
            try:
                msg = recv(timeout=0.0)
            except (can.CanError, OSError) as exc:
                self._receive_error(exc)
                break                         # the next cycle polls again
            self._error_since = None
            if msg is None:
                break
            if (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.arbitration_id in own
                    or self.listeners or can_state.state == BUS_OFF):
                if not take(msg, t):
                    continue
            else:
                self.received += 1            # _take's last branch, CanState.on_good_frame a no-op off bus-off
            feed(msg.arbitration_id, msg.data, t)
            n += 1
        return n

    # --- send --------------------------------------------------------------------
    def send(self, name: str, values, t: float | None = None) -> bool:
        """Send contract message ``name`` with ``values`` (DBC units: {signal:
        value}, or the values in the message's signal order), E2E protected."""
        frame_id = self._frame_ids.get(name)
        if frame_id is None:
            frame_id = self.codec.spec(name).frame_id      # raises the contract's error for an unknown name
        return self.send_frame(frame_id, self.tx.payload(name, values), t)

    def send_frame(self, frame_id: int, data: bytes, t: float | None = None) -> bool:
        """Put an 8-byte standard frame out. Without listeners one ``can.Message``
        per ID is kept and its bytes rewritten (python-can's transports copy or
        pack the message in ``send``; a listener may keep it, so it gets its own)."""
        msg = self._out.get(frame_id) if len(data) == 8 and not self.listeners else None
        if msg is None:
            msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
            if len(data) == 8 and not self.listeners:
                self._out[frame_id] = msg
        else:
            msg.data[:] = data
        try:
            self.bus.send(msg, timeout=self.send_timeout)
        except can.CanError:
            self.tx_errors += 1
            return False
        if frame_id in self._sent:
            self._sent[frame_id].append(bytes(data))
        if self.listeners:
            self._log(msg, False, t)
        return True

    def _log(self, msg: can.Message, is_rx: bool, t: float | None) -> None:
        msg.is_rx = is_rx
        if t is not None:
            msg.timestamp = t
        msg.channel = None        # the logger's channel name, not the transport's address
        for lst in self.listeners:
            lst.on_message_received(msg)

    @property
    def error_frames(self) -> int:
        return self.can.error_frames

    @property
    def error_passive(self) -> int:
        """Times the CAN controller became error-passive."""
        return self.can.error_passive

    @property
    def bus_off(self) -> int:
        """Times the CAN controller went bus-off."""
        return self.can.bus_off

    def counters(self) -> dict[str, int]:
        return {"received": self.received, "echoes": self.echoes, "foreign": self.foreign, "extended": self.extended,
                "error_frames": self.error_frames, "error_passive": self.error_passive, "bus_off": self.bus_off,
                "remote_frames": self.remote_frames, "receive_errors": self.receive_errors,
                "tx_errors": self.tx_errors}
