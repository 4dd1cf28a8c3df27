"""The rig protocol over UDP: frames, their encoding and checks (server and client apart).

``pneutrack rig-server --rig FILE --port N`` runs :class:`pneutrack.rig.udp_server.RigServer`;
``pneutrack run --backend udp://HOST:PORT`` drives it with
:class:`pneutrack.rig.udp_client.UdpBackend`; both speak the frames of this module. The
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

import struct
import zlib
from dataclasses import dataclass
from typing import Any

from pneutrack.params import RigParams, rig_to_toml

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
FLAG_RIG_FAULT = 0x0020  # STATE: the virtual rig cannot go on (noise record ended, or diverged)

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


def rig_signature(rig: RigParams) -> int:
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
