"""The UDP rig server: the virtual rig in its own process, behind the protocol of
:mod:`pneutrack.rig.protocol` (lockstep time, wall-time watchdog; ``docs/udp-protocol.md``).

``pneutrack rig-server --rig FILE --port N`` runs :class:`RigServer`.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pneutrack.errors import ParameterError, RigFault
from pneutrack.plant import Plant
from pneutrack.rig.protocol import (
    COMMAND,
    FLAG_REJECTED,
    FLAG_RESET,
    FLAG_RIG_FAULT,
    FLAG_SAFE,
    FLAG_WATCHDOG,
    HELLO,
    MIN_KEY_BYTES,
    SAFE,
    SERVER_COUNTERS,
    STATE,
    AuthError,
    FrameError,
    NonceSource,
    ReplayGuard,
    decode,
    encode,
    rig_signature,
)
from pneutrack.rig.virtual import VirtualRig
from pneutrack.sensors import Calibration

__all__ = ["RigServer"]


# ----------------------------------------------------------------------------------------
# Server
# ----------------------------------------------------------------------------------------


@dataclass
class _ServerState:
    k: int = 0
    held: tuple[int, int] = (0, 0)
    peer: Any = None
    armed: bool = False
    latched: bool = False
    rig_fault: bool = False
    fault_reason: str = ""
    last_valid: float = 0.0
    last_applied_seq: int = -1
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SERVER_COUNTERS, 0))


class RigServer:
    """The virtual rig behind a UDP socket (lockstep; module docstring, docs/udp-protocol.md).

    Parameters
    ----------
    plant : Plant
        The virtual rig's plant.
    host, port : str, int
        Address to bind (port 0 picks a free port; see :attr:`address`).
    seed : int
        Sensor-noise seed.
    watchdog : float
        Wall time without a valid command that centres the valves [s] (default 0.02).
    max_gap : int
        Largest forward jump of the command ``seq`` the server catches up over (samples);
        larger jumps are dropped as out of window.
    n_samples : int
        Length of the rig's noise record (samples per session).
    send_truth : bool
        Append the true outputs to every STATE frame (a virtual rig knows them).
    clock : callable
        Wall clock for the watchdog [s] (default :func:`time.monotonic`).
    key : bytes
        The shared key (at least 16 bytes): every frame must carry its HMAC tag and a
        fresh nonce; others are counted ``unauthenticated`` or ``replayed`` and never
        answered. b"" (no key): the tag is a checksum only; loopback use only.
    """

    def __init__(
        self,
        plant: Plant,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        seed: int = 0,
        watchdog: float = 0.02,
        max_gap: int = 1000,
        n_samples: int = 600_000,
        send_truth: bool = True,
        clock: Callable[[], float] = time.monotonic,
        key: bytes = b"",
    ) -> None:
        if not watchdog > 0:
            raise ParameterError(f"watchdog = {watchdog!r} s: must be > 0")
        if key and len(key) < MIN_KEY_BYTES:
            raise ParameterError(f"key of {len(key)} bytes: at least {MIN_KEY_BYTES} needed")
        self.key = bytes(key)
        self._nonces = NonceSource()
        self._replay = ReplayGuard()
        self.plant = plant
        self.cal = Calibration.from_rig(plant.rig)
        self.vrig = VirtualRig(plant, seed=seed, n_samples=n_samples)
        self.watchdog = float(watchdog)
        self.max_gap = int(max_gap)
        self.send_truth = send_truth
        self.signature = rig_signature(plant.rig)
        self.clock = clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:  # a bind or warm-up that fails closes the socket (no descriptor left behind)
            self.sock.bind((host, port))
            self.address: tuple[str, int] = self.sock.getsockname()
            c = self.cal.centre_counts
            self.s = _ServerState(held=(c, c))
            self._stop = threading.Event()
            # Warm up: the first plant step loads (or compiles) numba code, which can take
            # seconds; do it before the first client is waiting on a 20 ms watchdog.
            self.vrig.read()
            self.vrig.true_outputs()
            self.vrig.write((c, c))
            self.vrig.reset()
        except BaseException:
            self.sock.close()
            raise

    # --- state ---------------------------------------------------------------------------
    @property
    def counters(self) -> dict[str, int]:
        """Frames applied and dropped, by reason; watchdog trips."""
        return dict(self.s.counters)

    @property
    def fault_reason(self) -> str:
        """Why the virtual rig cannot go on ('' unless RIG_FAULT is set)."""
        return self.s.fault_reason

    @property
    def held(self) -> tuple[int, int]:
        """The D/A counts the virtual valves hold."""
        return self.s.held

    def _state_frame(self, flags: int = 0) -> bytes:
        s = self.s
        cF, cx = self.vrig.read() if not s.rig_fault else (0, 0)
        c = self.cal.centre_counts
        if s.latched:
            flags |= FLAG_WATCHDOG
        if s.held == (c, c):
            flags |= FLAG_SAFE
        if s.rig_fault:
            flags |= FLAG_RIG_FAULT
        payload = (cF, cx, *s.held, *(s.counters[n] for n in SERVER_COUNTERS), self.signature)
        truth = None
        if self.send_truth:
            F, x = self.vrig.true_outputs()
            X = self.vrig.X
            truth = (F, x, float(X[2]), float(X[3]), float(X[4]), float(X[5]))
        return encode(STATE, s.k, flags, payload, truth, key=self.key, nonce=self._nonces.next())

    def _advance(self, counts: tuple[int, int]) -> None:
        try:
            self.vrig.write(counts)
        except (ParameterError, RigFault) as exc:  # ran past its noise record, or diverged
            self.s.rig_fault = True
            self.s.fault_reason = str(exc)
            raise
        self.s.k += 1

    def handle(self, data: bytes, addr: Any, now: float) -> bytes | None:
        """Process one datagram; returns the reply (or None). Public for tests."""
        s = self.s
        try:
            f = decode(data, self.key)
        except AuthError:  # forged or wrong key; without a key, damaged in transit
            s.counters["unauthenticated" if self.key else "malformed"] += 1
            return None
        except FrameError:
            s.counters["malformed"] += 1
            return None
        if not self._replay.fresh(f.nonce):
            s.counters["replayed"] += 1  # a copy, or older than a frame already accepted
            return None
        self._replay.accept(f.nonce)
        if f.type == HELLO:
            if f.flags & FLAG_RESET:
                self.vrig.reset()
                c = self.cal.centre_counts
                s.k, s.held, s.peer = 0, (c, c), addr
                s.armed = s.latched = s.rig_fault = False
                s.fault_reason = ""
                s.last_applied_seq = -1
            return self._state_frame()
        if f.type not in (COMMAND, SAFE):
            s.counters["malformed"] += 1  # STATE frames never go to the server
            return None
        if addr != s.peer:
            s.counters["foreign"] += 1
            return None
        if f.type == SAFE:
            c = self.cal.centre_counts
            s.held = (c, c)
            s.armed = False
            return self._state_frame()
        ca, cb = f.payload
        top = self.cal.da_top
        if not (0 <= ca <= top and 0 <= cb <= top):
            s.counters["malformed"] += 1
            return None
        if s.latched or s.rig_fault:
            s.counters["rejected"] += 1
            return self._state_frame(FLAG_REJECTED)
        if f.seq < s.k:
            s.counters["duplicate" if f.seq == s.last_applied_seq else "stale"] += 1
            return None
        if f.seq - s.k > self.max_gap:
            s.counters["out_of_window"] += 1
            return None
        try:
            while s.k < f.seq:  # lost commands / skipped samples: hold the last command
                self._advance(s.held)
            s.held = (int(ca), int(cb))
            self._advance(s.held)
        except (ParameterError, RigFault):
            c = self.cal.centre_counts
            s.held = (c, c)
            return self._state_frame(FLAG_REJECTED)
        s.counters["applied"] += 1
        s.last_applied_seq = f.seq
        s.armed = True
        s.last_valid = now
        return self._state_frame()

    def check_watchdog(self, now: float) -> bool:
        """Centre and latch if the armed session has had no valid command in time."""
        s = self.s
        if s.armed and now - s.last_valid > self.watchdog:
            c = self.cal.centre_counts
            s.held = (c, c)
            s.armed = False
            s.latched = True
            s.counters["watchdog_trips"] += 1
            return True
        return False

    def serve_forever(self, on_ready: Callable[[tuple[str, int]], None] | None = None) -> None:
        """Serve until :meth:`stop` (or KeyboardInterrupt); the watchdog is checked each ms."""
        sock = self.sock
        if on_ready is not None:
            on_ready(self.address)
        try:
            while not self._stop.is_set():
                now = self.clock()
                timeout = 0.05
                if self.s.armed:
                    timeout = max(0.0, min(timeout, self.s.last_valid + self.watchdog - now))
                r, _, _ = select.select([sock], [], [], timeout)
                now = self.clock()
                if r:
                    try:
                        data, addr = sock.recvfrom(2048)
                    except (ConnectionRefusedError, ConnectionResetError):
                        continue  # ICMP from a vanished client
                    reply = self.handle(data, addr, now)
                    if reply is not None:
                        try:
                            sock.sendto(reply, addr)
                        except OSError:
                            pass
                self.check_watchdog(self.clock())
        finally:
            c = self.cal.centre_counts
            self.s.held = (c, c)

    def stop(self) -> None:
        """Ask :meth:`serve_forever` to return (thread-safe)."""
        self._stop.set()

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
