"""``pneutrack rig-server``: the virtual rig as a separate process behind UDP.

Prints one line ``pneutrack rig-server: listening on udp://HOST:PORT`` (flushed) when
ready, then serves until SIGINT or SIGTERM; on exit it prints its frame counters (the
refused ones among them: ``unauthenticated``, ``replayed``). With a key (``--key-file`` or
``$PNEUTRACK_RIG_KEY``) every frame must carry its HMAC tag; without one the server binds
to loopback only. Protocol and threat model: docs/udp-protocol.md.
"""

from __future__ import annotations

import argparse

from pneutrack.commands._common import add_rig, non_negative_int, port_number, positive_float

NAME = "rig-server"
HELP = "serve the virtual rig over UDP (lockstep, with a 20 ms command watchdog)"


# A watchdog longer than a second no longer protects a rig (a piston crosses the stroke in
# less); a noise record beyond an hour at 1 kHz is memory for nothing.
WATCHDOG_MAX_MS = 1000.0
N_SAMPLES_MAX = 3_600_000


def _watchdog_ms(text: str) -> float:
    v = positive_float(text)
    if v > WATCHDOG_MAX_MS:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed (0, {WATCHDOG_MAX_MS:g}] ms")
    return v


def _n_samples(text: str) -> int:
    v = non_negative_int(text)
    if v > N_SAMPLES_MAX:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed 0..{N_SAMPLES_MAX}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``rig-server``."""
    add_rig(p)
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1); an address beyond loopback needs a key",
    )
    p.add_argument(
        "--key-file",
        metavar="PATH",
        default=None,
        help="the shared key in hex (at least 32 hex digits), readable by its owner only "
        "(chmod 600); default: $PNEUTRACK_RIG_KEY, else no key (loopback only)",
    )
    p.add_argument(
        "--port", type=port_number, default=0, help="UDP port (default 0: pick a free one)"
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument(
        "--watchdog-ms",
        type=_watchdog_ms,
        default=20.0,
        metavar="MS",
        help="centre the valves after this long without a valid command "
        f"(default 20, at most {WATCHDOG_MAX_MS:g})",
    )
    p.add_argument(
        "--n-samples",
        type=_n_samples,
        default=600_000,
        help="samples per session (noise record length, default 600000 = 10 min at 1 kHz)",
    )
    p.add_argument(
        "--rt-priority",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="run under SCHED_FIFO priority N (1-99, Linux; default 0: normal scheduling)",
    )
    p.add_argument(
        "--no-truth", action="store_true", help="do not send the true outputs (as real hardware)"
    )


def _is_loopback(host: str) -> bool:
    """True if every address ``host`` resolves to is a loopback address."""
    import ipaddress
    import socket

    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_DGRAM)
    except OSError:
        return False  # the bind will report an unknown host
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted; returns 0."""
    import signal
    import sys

    from pneutrack.commands._common import load_rig_args
    from pneutrack.errors import ParameterError
    from pneutrack.plant import make_plant
    from pneutrack.rig.clock import request_realtime_priority
    from pneutrack.rig.protocol import load_key
    from pneutrack.rig.udp_server import RigServer

    # Everything that can refuse the command line comes first, so that a refusal is the
    # only line on stderr (besides rig warnings); the notices follow once the socket is bound.
    if args.rt_priority > 99:
        raise ParameterError(f"--rt-priority {args.rt_priority}: allowed 1..99")
    key = load_key(args.key_file)
    loopback = _is_loopback(args.host)
    if not loopback and key is None:
        raise ParameterError(
            f"--host {args.host}: not a loopback address; binding beyond loopback needs "
            "a key (--key-file PATH or $PNEUTRACK_RIG_KEY; docs/udp-protocol.md)"
        )
    rig = load_rig_args(args)
    plant = make_plant(rig, "rig")
    try:
        server = RigServer(
            plant,
            args.host,
            args.port,
            seed=args.seed,
            watchdog=args.watchdog_ms * 1e-3,
            n_samples=max(args.n_samples, 2),
            send_truth=not args.no_truth,
            key=key or b"",
        )
    except OSError as exc:  # the bind: an address of another family or host, a port in use
        raise ParameterError(
            f"--host {args.host} --port {args.port}: cannot bind: {exc.strerror or exc}"
        ) from None
    if args.rt_priority:
        print(
            f"pneutrack rig-server: {request_realtime_priority(args.rt_priority)}", file=sys.stderr
        )
    if not loopback:
        print(
            f"pneutrack rig-server: WARNING: serving on {args.host}: frames are authenticated "
            "but not encrypted (anyone on the network can read the rig's state), and a flood "
            "of datagrams can still starve the session (docs/udp-protocol.md)",
            file=sys.stderr,
        )

    def _term(signum: int, frame: object) -> None:
        server.stop()

    signal.signal(signal.SIGTERM, _term)

    def _ready(addr: tuple[str, int]) -> None:
        print(f"pneutrack rig-server: listening on udp://{addr[0]}:{addr[1]}", flush=True)

    try:
        server.serve_forever(on_ready=_ready)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        counts = ", ".join(f"{k} {v}" for k, v in server.counters.items())
        fault = f"; rig fault: {server.fault_reason}" if server.fault_reason else ""
        print(f"pneutrack rig-server: stopped ({counts}){fault}", file=sys.stderr, flush=True)
    return 0
