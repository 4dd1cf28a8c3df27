"""UDP protocol, rig server and client: framing, dropping rules, watchdog, and the loop
against a rig server in a second process (loopback, every wait bounded by a timeout)."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np
import pytest

from pneutrack._types import LOOP_CHANNELS
from pneutrack.discrete import build_controller
from pneutrack.params import RigParams, load_rig
from pneutrack.plant import Plant, make_plant
from pneutrack.results import SimResult, read_log_csv
from pneutrack.rig import FakeClock, LoopResult, MonotonicClock, run_loop
from pneutrack.rig.faults import UdpFaultProxy
from pneutrack.rig.log import ChunkedLog
from pneutrack.rig.protocol import (
    COMMAND,
    FLAG_RESET,
    FLAG_RIG_FAULT,
    FLAG_SAFE,
    FLAG_TRUTH,
    FLAG_WATCHDOG,
    HELLO,
    SAFE,
    STATE,
    Frame,
    FrameError,
    decode,
    encode,
)
from pneutrack.rig.sim import SimBackend
from pneutrack.rig.udp_client import UdpBackend, parse_udp_url
from pneutrack.rig.udp_server import RigServer
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate

NO_LIMIT = {"ref_rate_x": 1e9, "ref_rate_F": 1e12}


def server_cmd(*args: str) -> list[str]:
    """`python -m pneutrack rig-server ARGS`."""
    return [sys.executable, "-m", "pneutrack", "rig-server", *args]


class Server:
    """``pneutrack rig-server --port 0 ARGS`` in a child process, on an ephemeral port.

    ``env``: the child's environment (default this process's), e.g. with a rig key.
    """

    def __init__(self, *args: str, env: Mapping[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            server_cmd("--port", "0", *args),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert self.proc.stdout is not None
        # Bounded: a server that hangs before printing its address fails the test in 30 s
        # instead of blocking readline() forever (no pipe data is buffered before select).
        ready, _, _ = select.select([self.proc.stdout], [], [], 30.0)
        line = self.proc.stdout.readline() if ready else ""
        if "listening on udp://" not in line:
            self.proc.kill()
            _, err = self.proc.communicate(timeout=5)
            pytest.fail(f"rig server did not start: {line!r}\n{err}")
        self.port = int(line.rsplit(":", 1)[1])

    def stop(self) -> str:
        """SIGINT, then SIGKILL after 5 s; communicate() also closes the pipes.

        Returns what the server wrote on stderr ('' after a first stop).
        """
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            _, err = self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate(timeout=5)
        except ValueError:  # the pipes are closed: stopped before
            return ""
        return err or ""


@pytest.fixture()
def server() -> Iterator[Server]:
    """A rig server with the 20 ms command watchdog of the issue."""
    s = Server("--seed", "3")
    yield s
    s.stop()


@pytest.fixture()
def relaxed_server() -> Iterator[Server]:
    """A rig server whose watchdog tolerates a client descheduled for up to 0.5 s.

    For the loop tests: on a shared test machine the client process can stall for more
    than 20 ms, which would trip the server's watchdog and end the run early. The 20 ms
    watchdog itself is tested by test_server_watchdog_centres_latches_and_refuses_until_reset
    and test_server_process_watchdog_on_wall_time.
    """
    s = Server("--seed", "3", "--watchdog-ms", "500")
    yield s
    s.stop()


def step_refs(rig: RigParams, n: int, k0: int = 200) -> np.ndarray:
    """fig8a's shape: +500 N and +0.05 m steps."""
    refs = np.tile([rig.paper.F0, rig.paper.x0], (n, 1))
    refs[k0:, 0] += 500.0
    refs[k0:, 1] += 0.05
    return refs


def errors_after(res: SimResult | LoopResult, k0: int) -> tuple[float, float]:
    """RMS tracking errors (true outputs) after sample k0 [N, m]."""
    e_f = res["F_ref"][k0:] - res["F"][k0:]
    e_x = res["x_ref"][k0:] - res["x"][k0:]
    return float(np.sqrt(np.mean(e_f**2))), float(np.sqrt(np.mean(e_x**2)))


# --- framing ----------------------------------------------------------------------------


def test_frames_round_trip_and_sizes() -> None:
    f = decode(encode(COMMAND, 17, 0, (1, 4095)))
    assert (f.type, f.seq, f.payload) == (COMMAND, 17, (1, 4095))
    st = encode(STATE, 5, 0, tuple(range(14)) + (99,), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    g = decode(st)
    assert (
        g.flags & FLAG_TRUTH and g.truth == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0) and g.payload[-1] == 99
    )
    assert len(encode(HELLO, 0)) == 36 and len(encode(COMMAND, 0, 0, (0, 0))) == 44
    assert len(encode(STATE, 0, 0, tuple(range(15)))) == 96 and len(st) == 144


@pytest.mark.parametrize(
    "mangle, match",
    [
        (lambda b: b[:-1], "tag"),
        (lambda b: b[:5], "short"),
        (lambda b: bytes([b[0] ^ 1]) + b[1:], "tag"),
        (lambda b: b"XXXX" + b[4:], "tag"),
    ],
)
def test_damaged_frames_are_rejected(mangle: Callable[[bytes], bytes], match: str) -> None:
    with pytest.raises(FrameError, match=match):
        decode(mangle(encode(COMMAND, 1, 0, (2048, 2048))))


def test_wrong_version_magic_type_length_with_valid_tag() -> None:
    import hashlib
    import hmac
    import struct

    def frame(magic: bytes, version: int, type_: int, payload: bytes) -> bytes:
        body = struct.pack("<4sBBHIQ", magic, version, type_, 0, 0, 1) + payload
        return body + hmac.new(b"", body, hashlib.sha256).digest()[:16]

    for data, match in (
        (frame(b"PNTK", 1, COMMAND, b"\0" * 8), "version"),
        (frame(b"ABCD", 2, COMMAND, b"\0" * 8), "magic"),
        (frame(b"PNTK", 2, 9, b""), "unknown frame type"),
        (frame(b"PNTK", 2, COMMAND, b"\0" * 4), "payload"),
    ):
        with pytest.raises(FrameError, match=match):
            decode(data)


def test_parse_udp_url() -> None:
    assert parse_udp_url("udp://127.0.0.1:9000") == ("127.0.0.1", 9000, {})
    assert parse_udp_url("udp://h:1?timeout=0.002&max_missed=5")[2] == {
        "timeout": 0.002,
        "max_missed": 5.0,
    }
    for bad in ("tcp://h:1", "udp://h", "udp://h:1?speed=3", "udp://h:1?timeout=-1"):
        with pytest.raises(Exception, match="backend"):
            parse_udp_url(bad)


# --- server rules, in-process without sockets ---------------------------------------------


def reply(srv: RigServer, data: bytes, addr: tuple[str, int], now: float) -> Frame:
    """The server's decoded answer to ``data``; fails if the server drops it."""
    out = srv.handle(data, addr, now)
    assert out is not None, "the server dropped a datagram it should answer"
    return decode(out)


def test_server_drops_stale_duplicate_out_of_window_foreign_and_malformed(
    rig_plant: Plant,
) -> None:
    srv = RigServer(rig_plant, port=0, max_gap=50)
    try:
        a, b = ("10.0.0.1", 1), ("10.0.0.2", 2)
        assert reply(srv, encode(HELLO, 0, FLAG_RESET), a, 0.0).seq == 0
        r = reply(srv, encode(COMMAND, 0, 0, (3000, 1000)), a, 0.0)
        assert r.seq == 1 and r.payload[2:4] == (3000, 1000)
        assert srv.handle(encode(COMMAND, 0, 0, (4095, 0)), a, 0.0) is None  # duplicate
        # Lost commands 1, 2: command 3 first holds (3000, 1000) over samples 1, 2.
        r = reply(srv, encode(COMMAND, 3, 0, (2500, 2500)), a, 0.0)
        assert r.seq == 4 and srv.vrig.k == 4
        assert srv.handle(encode(COMMAND, 2, 0, (0, 0)), a, 0.0) is None  # reordered, late
        assert srv.handle(encode(COMMAND, 500, 0, (0, 0)), a, 0.0) is None  # out of window
        assert srv.handle(encode(COMMAND, 4, 0, (0, 0)), b, 0.0) is None  # foreign
        assert srv.handle(b"garbage", a, 0.0) is None
        assert srv.handle(encode(COMMAND, 4, 0, (5000, 0)), a, 0.0) is None  # counts out of range
        assert srv.held == (2500, 2500)  # nothing dropped was applied
        c = srv.counters
        names = ("applied", "duplicate", "stale", "out_of_window", "foreign", "malformed")
        assert tuple(c[n] for n in names) == (2, 1, 1, 1, 1, 2)
    finally:
        srv.close()


def test_server_catch_up_equals_holding_the_command(rig_plant: Plant) -> None:
    srv = RigServer(rig_plant, port=0, seed=5)
    ref = SimBackend(rig_plant, seed=5, n_samples=100)
    try:
        a = ("h", 1)
        srv.handle(encode(HELLO, 0, FLAG_RESET), a, 0.0)
        srv.handle(encode(COMMAND, 0, 0, (3000, 1500)), a, 0.0)
        r = reply(srv, encode(COMMAND, 5, 0, (2000, 2000)), a, 0.0)
        ref.configure()
        ref.activate()
        for k, counts in enumerate([(3000, 1500)] * 5 + [(2000, 2000)]):
            ref.read(k)
            ref.write(counts)
        assert r.payload[:2] == tuple(int(v) for v in ref.read(6))
    finally:
        srv.close()


def test_server_watchdog_centres_latches_and_refuses_until_reset(rig_plant: Plant) -> None:
    srv = RigServer(rig_plant, port=0, watchdog=0.02)
    try:
        a = ("h", 1)
        c = srv.cal.centre_counts
        srv.handle(encode(HELLO, 0, FLAG_RESET), a, 0.0)
        assert not srv.check_watchdog(100.0)  # not armed before the first command
        srv.handle(encode(COMMAND, 0, 0, (4000, 100)), a, 100.0)
        assert not srv.check_watchdog(100.019)
        assert srv.check_watchdog(100.021)
        assert srv.held == (c, c) and srv.counters["watchdog_trips"] == 1
        r = reply(srv, encode(COMMAND, 1, 0, (4000, 100)), a, 100.03)
        assert r.flags & FLAG_WATCHDOG and r.flags & FLAG_SAFE and srv.held == (c, c)
        assert srv.counters["rejected"] == 1
        srv.handle(encode(HELLO, 0, FLAG_RESET), a, 100.04)
        r = reply(srv, encode(COMMAND, 0, 0, (4000, 100)), a, 100.05)
        assert not r.flags & FLAG_WATCHDOG and srv.held == (4000, 100)
        # SAFE centres and disarms: no watchdog trip afterwards.
        r = reply(srv, encode(SAFE, 1), a, 100.05)
        assert r.flags & FLAG_SAFE and not srv.check_watchdog(200.0)
    finally:
        srv.close()


# --- against a server process ---------------------------------------------------------------


@pytest.mark.integration
def test_server_process_watchdog_on_wall_time(server: Server) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(2.0)
    s.connect(("127.0.0.1", server.port))
    try:
        s.send(encode(HELLO, 0, FLAG_RESET))
        decode(s.recv(2048))
        s.send(encode(COMMAND, 0, 0, (4000, 100)))
        assert decode(s.recv(2048)).payload[2:4] == (4000, 100)
        time.sleep(0.1)  # > 20 ms without a command (the server's own wall clock)
        s.send(encode(HELLO, 0))  # status query
        st = decode(s.recv(2048))
        assert st.flags & FLAG_WATCHDOG and st.flags & FLAG_SAFE
        assert st.payload[2:4] == (2048, 2048)
    finally:
        s.close()


@pytest.mark.integration
def test_loop_against_server_process_tracks_fig8a_like_in_process(relaxed_server: Server) -> None:
    """Lockstep on a fake client clock: with no frame lost the run equals simulate()."""
    rig = RigParams().with_overrides(safety=NO_LIMIT)
    plant = make_plant(rig, "rig")
    ctrl = build_controller(rig, "proposed")
    refs = load_scenario("fig8a", rig).references(rig)
    ref = simulate(plant, ctrl, refs, seed=3)
    be = UdpBackend(
        "127.0.0.1", relaxed_server.port, rig, timeout=0.2
    )  # generous: a loaded machine
    res = run_loop(be, ctrl, refs, rig=rig, clock=FakeClock())
    assert res.status == "completed"
    cnt = res.backend["counters"]
    assert res.backend["true_outputs"] == "plant"
    if cnt["missed"] == 0:
        np.testing.assert_allclose(res.data[:, :13], ref.data, rtol=1e-9, atol=1e-9)
    # Same tolerances as the in-process run, in any case: RMS errors after the steps.
    k0 = int(np.argmax(np.abs(np.diff(refs[:, 1])) > 0)) + 500
    e_ref = errors_after(ref, k0)
    e_udp = errors_after(res, k0)
    assert e_udp[0] == pytest.approx(e_ref[0], rel=0.05, abs=0.5)
    assert e_udp[1] == pytest.approx(e_ref[1], rel=0.05, abs=5e-5)


@pytest.mark.integration
def test_loop_against_server_process_in_real_time(relaxed_server: Server) -> None:
    """Two seconds on the wall clock at 1 kHz (watchdog relaxed: the test machine is shared)."""
    rig = RigParams().with_overrides(safety={"watchdog_missed": 1000})
    refs = step_refs(rig, 2000, 500)
    be = UdpBackend("127.0.0.1", relaxed_server.port, rig, timeout=0.5e-3, max_missed=50)
    res = run_loop(be, build_controller(rig, "p"), refs, rig=rig, clock=MonotonicClock())
    assert res.status == "completed", res.status
    assert res.timing.clock == "real"
    assert res["x"][-1] == pytest.approx(refs[-1, 1], abs=5e-3)


@pytest.mark.integration
def test_killing_the_server_stops_the_loop_fast_in_safe_state_with_log(
    relaxed_server: Server, tmp_path: Path
) -> None:
    rig = RigParams().with_overrides(safety={"watchdog_missed": 1000})
    refs = step_refs(rig, 5000, 100)
    # 40 consecutive silent samples (~40 ms at 1 kHz) declare the server dead: inside the
    # 50 ms the issue allows, and a loaded machine must stall the server that long to fake it.
    be = UdpBackend("127.0.0.1", relaxed_server.port, rig, timeout=0.5e-3, max_missed=40)
    killed: dict[str, float] = {}

    def kill(k: int) -> None:
        if k == 500:
            os.kill(relaxed_server.proc.pid, signal.SIGKILL)
            relaxed_server.proc.wait(timeout=5)
            killed["t"] = time.perf_counter()

    log = ChunkedLog(tmp_path / "log.csv", LOOP_CHANNELS, chunk=100)
    try:
        res = run_loop(
            be,
            build_controller(rig, "p"),
            refs,
            rig=rig,
            clock=MonotonicClock(),
            log=log,
            on_sample=kill,
        )
        assert "t" in killed, f"the loop ended before the kill at sample 500: {res.status}"
        stopped = time.perf_counter() - killed["t"]
    finally:
        log.close()
    assert res.status.startswith("rig fault"), res.status
    assert stopped < 0.05, f"loop took {stopped * 1e3:.1f} ms to stop"
    # With the server dead nobody confirms the safe-state frame: the back-end must say so
    # (the valves are then centred by the device's own watchdog, not by this client) and
    # must not report centre counts it never got taken.
    c = be.calibration.centre_counts
    assert be.command_counts != (c, c)
    ss = [str(e["event"]) for e in be.events if str(e["event"]).startswith("safe_state")]
    assert ss[0] == "safe_state" and set(ss[1:]) == {"safe_state_failed"}, be.events
    assert res.backend["final_command_counts"] == list(be.command_counts)
    back = read_log_csv(tmp_path / "log.csv")
    # Every served sample is on disk, up to and past the kill at sample 500 (a loaded
    # machine may skip deadlines, so count by time, not rows).
    assert len(back) == len(res) and back.t[-1] >= 0.5
    np.testing.assert_array_equal(back.data, res.data)


@pytest.mark.integration
def test_lossy_link_is_counted_and_the_loop_stays_stable() -> None:
    """5 % loss each way plus corruption, duplication and reordering, through a proxy."""
    rig = RigParams().with_overrides(safety=NO_LIMIT)
    plant = make_plant(rig, "rig")
    ctrl = build_controller(rig, "proposed")
    refs = step_refs(rig, 3000, 300)
    ref = simulate(plant, ctrl, refs, seed=3)
    srv = Server("--seed", "3", "--watchdog-ms", "200")  # loose: the test machine is shared
    try:
        proxy = UdpFaultProxy(
            ("127.0.0.1", srv.port), loss=0.05, corrupt=0.02, duplicate=0.02, reorder=0.02, seed=11
        ).start()
        try:
            be = UdpBackend(*proxy.address, rig, timeout=5e-3, max_missed=10)
            res = run_loop(be, ctrl, refs, rig=rig, clock=FakeClock())
        finally:
            proxy.stop()
    finally:
        srv.stop()
    assert res.status == "completed", res.status
    cnt = res.backend["counters"]
    pc = proxy.counts
    assert pc["up_loss"] > 50 and pc["down_loss"] > 50
    assert cnt["missed"] > 50  # held readings
    assert cnt["malformed"] > 0 and cnt["server_malformed"] > 0  # corrupted frames, both ways
    # Duplicated and reordered frames repeat or precede a nonce already accepted: the
    # replay rule drops them first, on both sides (docs/udp-protocol.md).
    assert cnt["server_replayed"] > 0 and cnt["replayed"] > 0
    assert cnt["server_unauthenticated"] == 0 and cnt["unauthenticated"] == 0  # no key
    # Stable and tracking: the errors after the steps stay close to the clean run's.
    e_ref = errors_after(ref, 1500)
    e_lossy = errors_after(res, 1500)
    assert e_lossy[0] < 3.0 * e_ref[0] + 2.0
    assert e_lossy[1] < 3.0 * e_ref[1] + 2e-4
    assert np.all(np.isfinite(res.data[:, :9]))


@pytest.mark.integration
def test_a_diverging_rig_server_ends_the_run_as_a_rig_fault_with_valves_centred(
    tmp_path: Path,
) -> None:
    """`rig-server` on a valve too fast for RK4 at the default step (issue 10, item 3):
    the server flags the rig fault and centres, the client ends the run as a rig fault
    instead of a 'completed' run on frozen readings, and the server says it diverged."""
    rig_file = tmp_path / "fast-valve.toml"
    rig_file.write_text("[valve]\nbandwidth_hz = 1000.0\n[safety]\nref_rate_x = 1e9\n")
    fast = load_rig(rig_file)
    s = Server("--seed", "3", "--watchdog-ms", "500", "--rig", str(rig_file))
    try:
        be = UdpBackend("127.0.0.1", s.port, fast, timeout=0.2)  # lockstep, generous
        res = run_loop(be, build_controller(fast, "p"), step_refs(fast, 3000), rig=fast,
                       clock=FakeClock())  # fmt: skip
    finally:
        err = s.stop()
    assert res.status.startswith("rig fault: "), res.status
    assert "rig server: the virtual rig cannot go on" in res.status
    assert "rig fault: virtual rig diverged at t = " in err, err
    assert 0 < len(res) < 3000
    c = be.calibration.centre_counts
    assert be.command_counts == (c, c)
    assert be.server_held == (c, c)  # the server's own valves, from its last state frame
    assert be.server_flags & FLAG_RIG_FAULT
