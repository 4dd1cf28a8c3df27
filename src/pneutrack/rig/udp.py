"""The ``udp`` back-end: the virtual rig in another process, over a small UDP protocol.

``pneutrack rig-server --rig FILE --port N`` runs :class:`RigServer`;
``pneutrack run --backend udp://HOST:PORT`` drives it with :class:`UdpBackend`. The
wire format and the rules are in ``docs/udp-protocol.md``; in short:

- every frame is ``header | payload | crc32``, little-endian, struct-packed; the header
  is ``magic 'PNTK', version, type, flags, seq``; the CRC32 (:func:`zlib.crc32`) covers
  everything before it;
- the client sends COMMAND frames (D/A counts, ``seq`` = sample index k), the server
  answers each applied one with a STATE frame (A/D counts of sample k + 1, the counts it
  applies, its counters, optionally the true outputs);
- **time is driven by the commands (lockstep)**: the server advances its rig by one Ts
  per valid command. A command for sample k when the rig is at k_s < k (commands lost,
  or samples skipped by the loop) first advances the rig over k_s..k-1 with the last
  command held, as a real valve holds its input; so rig time always equals loop time.
  Commands for k < k_s (duplicated, reordered, late) are counted and dropped, never
  applied; so are frames with a bad magic, version, length, type or CRC;
- the server's watchdog runs on wall time: no valid command for ``watchdog`` seconds
  (default 20 ms) while a session is armed centres the valves and latches; commands are
  then refused (STATE with the WATCHDOG flag) until the client sends HELLO with RESET.

Lockstep makes the rig deterministic (the same run as the in-process simulation when no
frame is lost) and lets tests run it faster than real time; the wall-time watchdog still
catches a dead or stalled client.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np
from numpy.typing import NDArray

from pneutrack.errors import ParameterError, RigFault
from pneutrack.params import Rig, rig_to_toml
from pneutrack.plant import Plant
from pneutrack.rig.calibration import Calibration
from pneutrack.rig.interface import RigBackend
from pneutrack.sim import VirtualRig

__all__ = [
    "VERSION",
    "MAGIC",
    "HELLO",
    "COMMAND",
    "SAFE",
    "STATE",
    "FLAG_RESET",
    "FLAG_WATCHDOG",
    "FLAG_TRUTH",
    "FLAG_SAFE",
    "FLAG_REJECTED",
    "FLAG_RIG_FAULT",
    "SERVER_COUNTERS",
    "Frame",
    "FrameError",
    "encode",
    "decode",
    "rig_signature",
    "RigServer",
    "UdpBackend",
    "parse_udp_url",
]

MAGIC = b"PNTK"
VERSION = 1

# Frame types.
HELLO, COMMAND, SAFE, STATE = 1, 2, 3, 4
# Flags (header, u16).
FLAG_RESET = 0x0001  # HELLO: reset the rig and start a new session
FLAG_WATCHDOG = 0x0002  # STATE: the server watchdog has tripped (latched)
FLAG_TRUTH = 0x0004  # STATE: a truth block follows the counters
FLAG_SAFE = 0x0008  # STATE: the valves are held at centre (SAFE or watchdog)
FLAG_REJECTED = 0x0010  # STATE: the command was refused (watchdog latched, rig fault)
FLAG_RIG_FAULT = 0x0020  # STATE: the virtual rig cannot go on (ran past its noise record)

_HEADER = struct.Struct("<4sBBHI")  # magic, version, type, flags, seq
_CRC = struct.Struct("<I")
_COMMAND = struct.Struct("<II")  # D/A counts valve a, valve b
SERVER_COUNTERS = (
    "applied", "malformed", "stale", "duplicate", "out_of_window", "foreign", "rejected",
    "watchdog_trips",
)  # fmt: skip
# F counts, x counts, applied a, applied b, counters..., rig signature
_STATE = struct.Struct("<IIII" + "I" * len(SERVER_COUNTERS) + "I")
_TRUTH = struct.Struct("<6d")  # F, x, P_a1, P_a2, P_b1, P_b2 [N, m, Pa]
_PAYLOAD = {
    HELLO: (0,),
    COMMAND: (_COMMAND.size,),
    SAFE: (0,),
    STATE: (_STATE.size, _STATE.size + _TRUTH.size),
}


class FrameError(ValueError):
    """A received datagram is not a valid frame (it is counted and dropped)."""


@dataclass(frozen=True)
class Frame:
    """A decoded frame. ``payload`` is the tuple of unpacked payload fields."""

    type: int
    flags: int
    seq: int
    payload: tuple[Any, ...] = ()
    truth: tuple[float, ...] | None = None


def encode(
    type_: int,
    seq: int,
    flags: int = 0,
    payload: tuple[Any, ...] = (),
    truth: tuple[float, ...] | None = None,
) -> bytes:
    """Pack a frame: header, payload, optional truth block (STATE), CRC32."""
    body = _HEADER.pack(
        MAGIC, VERSION, type_, flags | (FLAG_TRUTH if truth is not None else 0), seq & 0xFFFFFFFF
    )
    if type_ == COMMAND:
        body += _COMMAND.pack(*payload)
    elif type_ == STATE:
        body += _STATE.pack(*payload)
        if truth is not None:
            body += _TRUTH.pack(*truth)
    return body + _CRC.pack(zlib.crc32(body))


def decode(data: bytes) -> Frame:
    """Unpack and check a frame.

    Raises
    ------
    FrameError
        Wrong length, magic, version or type, or a CRC mismatch.
    """
    if len(data) < _HEADER.size + _CRC.size:
        raise FrameError(f"short frame ({len(data)} bytes)")
    (crc,) = _CRC.unpack_from(data, len(data) - _CRC.size)
    if zlib.crc32(data[: -_CRC.size]) != crc:
        raise FrameError("CRC mismatch")
    magic, version, type_, flags, seq = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise FrameError(f"bad magic {magic!r}")
    if version != VERSION:
        raise FrameError(f"protocol version {version}, expected {VERSION}")
    sizes = _PAYLOAD.get(type_)
    if sizes is None:
        raise FrameError(f"unknown frame type {type_}")
    n = len(data) - _HEADER.size - _CRC.size
    if n not in sizes:
        raise FrameError(
            f"type {type_}: payload of {n} bytes, expected {' or '.join(map(str, sizes))}"
        )
    off = _HEADER.size
    if type_ == COMMAND:
        return Frame(type_, flags, seq, _COMMAND.unpack_from(data, off))
    if type_ == STATE:
        truth = _TRUTH.unpack_from(data, off + _STATE.size) if n > _STATE.size else None
        return Frame(type_, flags, seq, _STATE.unpack_from(data, off), truth)
    return Frame(type_, flags, seq)


def rig_signature(rig: Rig) -> int:
    """CRC32 of the rig's ``[sensors]`` and ``[timing]`` tables: client and server must agree."""
    text = rig_to_toml(rig)
    keep = []
    on = False
    for line in text.splitlines():
        if line.startswith("["):
            on = line in ("[sensors]", "[timing]")
        if on:
            keep.append(line)
    return zlib.crc32("\n".join(keep).encode("utf-8"))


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
    ) -> None:
        if not watchdog > 0:
            raise ParameterError(f"watchdog = {watchdog!r} s: must be > 0")
        self.plant = plant
        self.cal = Calibration.from_rig(plant.rig)
        self.vrig = VirtualRig(plant, seed=seed, n_samples=n_samples)
        self.watchdog = float(watchdog)
        self.max_gap = int(max_gap)
        self.send_truth = send_truth
        self.signature = rig_signature(plant.rig)
        self.clock = clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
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

    # --- state ---------------------------------------------------------------------------
    @property
    def counters(self) -> dict[str, int]:
        """Frames applied and dropped, by reason; watchdog trips."""
        return dict(self.s.counters)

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
        return encode(STATE, s.k, flags, payload, truth)

    def _advance(self, counts: tuple[int, int]) -> None:
        try:
            self.vrig.write(counts)
        except ParameterError:
            self.s.rig_fault = True
            raise
        self.s.k += 1

    def handle(self, data: bytes, addr: Any, now: float) -> bytes | None:
        """Process one datagram; returns the reply (or None). Public for tests."""
        s = self.s
        try:
            f = decode(data)
        except FrameError:
            s.counters["malformed"] += 1
            return None
        if f.type == HELLO:
            if f.flags & FLAG_RESET:
                self.vrig.reset()
                c = self.cal.centre_counts
                s.k, s.held, s.peer = 0, (c, c), addr
                s.armed = s.latched = s.rig_fault = False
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
        except ParameterError:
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


# ----------------------------------------------------------------------------------------
# Client
# ----------------------------------------------------------------------------------------


def parse_udp_url(url: str) -> tuple[str, int, dict[str, float]]:
    """``udp://HOST:PORT[?timeout=S&max_missed=N]`` -> (host, port, options).

    Raises
    ------
    ParameterError
        Not a udp URL, no port, or an unknown or non-numeric option.
    """
    parts = urlsplit(url)
    if parts.scheme != "udp" or not parts.hostname or parts.port is None:
        raise ParameterError(f"backend {url!r}: expected udp://HOST:PORT[?timeout=S&max_missed=N]")
    opts: dict[str, float] = {}
    for key, values in parse_qs(parts.query, strict_parsing=False).items():
        if key not in ("timeout", "max_missed", "connect_timeout"):
            raise ParameterError(
                f"backend {url!r}: unknown option {key!r}: "
                "allowed timeout, max_missed, connect_timeout"
            )
        try:
            v = float(values[-1])
        except ValueError:
            raise ParameterError(
                f"backend {url!r}: option {key} = {values[-1]!r} is not a number"
            ) from None
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"backend {url!r}: option {key} = {v!r} must be > 0")
        opts[key] = v
    return parts.hostname, parts.port, opts


class UdpBackend(RigBackend):
    """Client of a :class:`RigServer` (docs/udp-protocol.md).

    ``read(k)`` returns the newest STATE frame's counts; when the STATE owed for the last
    command has not arrived it waits up to ``timeout`` and then holds the previous
    reading (counted as ``missed``); ``max_missed`` consecutive misses, a refused
    connection (the server process is gone), a watchdog or rig-fault flag from the server
    are rig faults. ``write`` sends a COMMAND with ``seq`` = the sample index just read.
    The safe state sends SAFE and waits up to ``timeout`` for the server to confirm centre.

    Parameters
    ----------
    host, port : str, int
    rig : Rig
        The client's rig file: its calibration must match the server's (checked by
        :func:`rig_signature` at configure).
    timeout : float
        How long a read waits for an owed STATE frame [s].
    max_missed : int
        Consecutive missing STATE frames that make a rig fault.
    connect_timeout : float
        How long configure waits for the server's answer to HELLO [s].
    """

    name = "udp"

    def __init__(
        self,
        host: str,
        port: int,
        rig: Rig,
        *,
        timeout: float = 5e-4,
        max_missed: int = 10,
        connect_timeout: float = 2.0,
    ) -> None:
        super().__init__(Calibration.from_rig(rig))
        self.host, self.port = host, int(port)
        self.where = f"rig server {host}:{int(port)}"
        self.timeout = float(timeout)
        self.max_missed = int(max_missed)
        self.connect_timeout = float(connect_timeout)
        self.signature = rig_signature(rig)
        self.sock: socket.socket | None = None
        self.has_truth = False
        self._seq = -1  # seq of the newest STATE accepted
        self._owed = 0  # seq of the STATE owed for the last command sent
        self._k = 0
        self._reading: tuple[float, float] = (math.nan, math.nan)
        self._truth: tuple[float, ...] | None = None
        self._consecutive = 0
        self.server_counters: dict[str, int] = {}
        self.server_held: tuple[int, int] = (0, 0)
        self.server_flags = 0
        self.stats = {
            "sent": 0, "received": 0, "malformed": 0, "stale": 0, "missed": 0,
            "max_consecutive_missed": 0, "safe_acked": 0, "safe_unacked": 0,
        }  # fmt: skip

    # --- socket helpers --------------------------------------------------------------------
    def _send(self, frame: bytes) -> None:
        assert self.sock is not None
        try:
            self.sock.send(frame)
        except (ConnectionRefusedError, ConnectionResetError):
            raise RigFault(f"{self.where} unreachable (connection refused)") from None
        self.stats["sent"] += 1

    def _receive(self, wait: float) -> Frame | None:
        """One valid STATE frame, waiting up to ``wait`` s; None on timeout."""
        assert self.sock is not None
        deadline = time.perf_counter() + wait
        while True:
            remaining = deadline - time.perf_counter()
            r, _, _ = select.select([self.sock], [], [], max(0.0, remaining))
            if not r:
                return None
            try:
                data = self.sock.recv(2048)
            except (ConnectionRefusedError, ConnectionResetError):
                raise RigFault(f"{self.where} unreachable (connection refused)") from None
            except BlockingIOError:
                continue
            try:
                f = decode(data)
            except FrameError:
                self.stats["malformed"] += 1
                continue
            if f.type != STATE:
                self.stats["malformed"] += 1
                continue
            self.stats["received"] += 1
            return f

    def _accept(self, f: Frame) -> bool:
        """Take a STATE frame if it is newer than the last one; returns whether it was."""
        if f.seq <= self._seq and not (f.flags & (FLAG_WATCHDOG | FLAG_RIG_FAULT | FLAG_REJECTED)):
            self.stats["stale"] += 1
            return False
        p = f.payload
        self._seq = max(self._seq, f.seq)
        self._reading = (float(p[0]), float(p[1]))
        self.server_held = (int(p[2]), int(p[3]))
        self.server_counters = dict(
            zip(SERVER_COUNTERS, p[4 : 4 + len(SERVER_COUNTERS)], strict=True)
        )
        self.server_flags = f.flags
        self._truth = f.truth
        if f.flags & FLAG_WATCHDOG:
            raise RigFault("rig server watchdog tripped: valves centred, commands refused")
        if f.flags & FLAG_RIG_FAULT:
            raise RigFault("rig server: the virtual rig cannot go on (ran past its noise record)")
        return True

    # --- lifecycle hooks -------------------------------------------------------------------
    def _on_configure(self) -> None:
        try:
            addr = socket.getaddrinfo(self.host, self.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
        except socket.gaierror as exc:
            raise RigFault(f"{self.where}: {exc}") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.connect(addr)
            self.sock.setblocking(False)
            f = self._hello()
            sig = f.payload[-1]
            if sig != self.signature:
                raise RigFault(
                    f"{self.where} runs a different [sensors]/[timing] calibration "
                    f"(signature {sig:#010x}, ours {self.signature:#010x}): use the same rig file"
                )
        except BaseException:
            self.sock.close()
            self.sock = None
            raise
        self._seq = -1
        self._accept(f)
        self._owed = 0
        self.has_truth = f.truth is not None

    def _hello(self) -> Frame:
        """HELLO with RESET until the server answers (it may still be starting)."""
        end = time.perf_counter() + self.connect_timeout
        while True:
            try:
                self._send(encode(HELLO, 0, FLAG_RESET))
                f = self._receive(min(0.1, max(0.0, end - time.perf_counter())))
            except RigFault:  # refused: nobody listening yet
                f = None
                time.sleep(0.01)
            if f is not None and f.seq == 0:
                return f
            if time.perf_counter() >= end:
                raise RigFault(f"{self.where} did not answer within {self.connect_timeout} s")

    def _on_close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def _read_counts(self, k: int) -> tuple[float, float]:
        self._k = k
        # Take whatever is queued, newest wins; wait only for the frame owed.
        got = False
        while True:
            f = self._receive(0.0)
            if f is None:
                break
            got = self._accept(f) or got
        if self._seq < self._owed:
            end = time.perf_counter() + self.timeout
            while self._seq < self._owed:
                f = self._receive(max(0.0, end - time.perf_counter()))
                if f is None:
                    break
                got = self._accept(f) or got
        if self._seq >= self._owed or got:
            self._consecutive = 0
        else:
            self._consecutive += 1
            self.stats["missed"] += 1
            self.stats["max_consecutive_missed"] = max(
                self.stats["max_consecutive_missed"], self._consecutive
            )
            if self._consecutive >= self.max_missed:
                raise RigFault(f"no sensor frame from {self.where} for {self._consecutive} samples")
        return self._reading

    def _write_counts(self, ca: int, cb: int) -> None:
        self._send(encode(COMMAND, self._k, 0, (ca, cb)))
        self._owed = self._k + 1

    def _write_safe(self, c: int) -> None:
        if self.sock is None:
            raise RigFault("udp back-end: not connected")
        self._send(encode(SAFE, self._k))
        end = time.perf_counter() + max(self.timeout, 2e-3)
        while True:
            f = self._receive(max(0.0, end - time.perf_counter()))
            if f is None:
                self.stats["safe_unacked"] += 1
                raise RigFault("rig server did not confirm the safe state")
            p = f.payload
            if (int(p[2]), int(p[3])) == (c, c) and f.flags & FLAG_SAFE:
                self.server_held = (c, c)
                self.stats["safe_acked"] += 1
                return

    def truth(self, out: NDArray[np.float64]) -> None:
        """The server's true outputs of the newest reading (NaN without a truth block)."""
        t = self._truth
        if t is None:
            out[:] = math.nan
        else:
            out[:] = t

    def counters(self) -> dict[str, int]:
        return {**self.stats, **{f"server_{k}": v for k, v in self.server_counters.items()}}
