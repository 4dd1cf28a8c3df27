"""The real-time loop: equivalence with simulate, overrun policies, lifecycle, logs.

All on the fake clock: no test here sleeps on the real clock.
"""

from __future__ import annotations

import errno
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pneutrack._types import CHANNELS, LOOP_CHANNELS
from pneutrack.discrete import build_controller
from pneutrack.errors import ParameterError, RigFault
from pneutrack.params import RigParams
from pneutrack.plant import Plant, make_plant
from pneutrack.results import read_log_csv
from pneutrack.rig import FakeClock, LifecycleState, MonotonicClock, RigBackend, run_loop
from pneutrack.rig.faults import FaultyBackend
from pneutrack.rig.log import ChunkedLog, LogFailure, RunRecorder
from pneutrack.rig.sim import SimBackend
from pneutrack.sensors import Calibration
from pneutrack.sim import simulate

# Rate limits far above anything a step asks for: the limiter is then the identity
# (it assigns the request when within one step), so the loop must equal simulate().
NO_LIMIT = {"ref_rate_x": 1e9, "ref_rate_F": 1e12}


def step_refs(
    rig: RigParams, n: int, k0: int = 200, dF: float = 500.0, dx: float = 0.05
) -> np.ndarray:
    refs = np.tile([rig.paper.F0, rig.paper.x0], (n, 1))
    refs[k0:, 0] += dF
    refs[k0:, 1] += dx
    return refs


@pytest.fixture(scope="module")
def rig() -> RigParams:
    return RigParams().with_overrides(safety=NO_LIMIT)


@pytest.fixture(scope="module")
def plant(rig: RigParams) -> Plant:
    return make_plant(rig, "rig")


@pytest.mark.parametrize("name", ["p", "proposed"])
@pytest.mark.parametrize("delay", [0, 1])
def test_loop_on_sim_backend_equals_simulate(name: str, delay: int) -> None:
    """Fake clock + sim back-end reproduces pneutrack.sim.simulate (same seed), every column."""
    rig = RigParams().with_overrides(safety=NO_LIMIT, timing={"delay_samples": delay})
    plant = make_plant(rig, "rig")
    ctrl = build_controller(rig, name)
    refs = step_refs(rig, 3000)
    ref = simulate(plant, ctrl, refs, seed=7)
    res = run_loop(
        SimBackend(plant, seed=7, n_samples=3100), ctrl, refs, rig=rig, clock=FakeClock()
    )
    assert res.status == "completed"
    assert res.channels[: len(CHANNELS)] == CHANNELS
    assert len(res) == len(ref)
    got = res.data[:, : len(CHANNELS)]
    # t: k * Ts here, k * (Ts / substeps * substeps) in simulate -> round-off only.
    np.testing.assert_allclose(got[:, 0], ref.data[:, 0], rtol=0, atol=1e-12)
    # Every other column: the same operations in the same order -> bit-identical;
    # allow 1e-9 relative in case a compiler reorders a sum.
    np.testing.assert_allclose(got[:, 1:], ref.data[:, 1:], rtol=1e-9, atol=1e-9)
    assert np.all(res["lateness"] == 0.0) and np.all(res["missed"] == 0.0)


def test_rate_limiter_ramps_steps_with_default_limits() -> None:
    rig = RigParams()  # default [safety]: 2 m/s, 2e5 N/s
    ctrl = build_controller(rig, "p")
    refs = step_refs(rig, 600)
    res = run_loop(
        SimBackend(make_plant(rig), seed=1, n_samples=700), ctrl, refs, rig=rig, clock=FakeClock()
    )
    assert res.status == "completed"
    dx = np.diff(res["x_ref"])
    dF = np.diff(res["F_ref"])
    assert np.max(np.abs(dx)) <= rig.safety.ref_rate_x * rig.timing.Ts * (1 + 1e-12)
    assert np.max(np.abs(dF)) <= rig.safety.ref_rate_F * rig.timing.Ts * (1 + 1e-12)
    # The ramp ends at the request: 0.05 m at 2 mm per sample is 24 limited samples,
    # then the remaining 2 mm (within one step) is assigned exactly.
    assert res["x_ref"][260] == refs[260, 1]
    assert res.interlocks["ref_limited_samples"] == 24


def stall_at(clock: FakeClock, k_stall: int, dt_ns: int) -> Callable[[int], None]:
    def on_read(k: int) -> None:
        if k == k_stall:
            clock.advance(dt_ns)

    return on_read


def test_skip_policy_drops_passed_deadlines_and_rig_holds_command(
    rig: RigParams, plant: Plant
) -> None:
    clock = FakeClock()
    inner = SimBackend(plant, seed=2, n_samples=700)
    be = FaultyBackend(inner, on_read=stall_at(clock, 100, 2_500_000))  # 2.5 Ts late
    res = run_loop(be, build_controller(rig, "p"), step_refs(rig, 500), rig=rig, clock=clock)
    assert res.status == "completed"
    t = res["t"]
    # Sample 100 ended 2.5 Ts late: deadlines 101 and 102 were dropped, 103 served.
    k = np.rint(t / rig.timing.Ts).astype(int)
    assert 101 not in k and 102 not in k and 103 in k
    assert res["missed"][100] == 2.0
    assert res.timing.missed_deadlines == 2
    assert len(res) == 498
    # The virtual rig held the last command over the two skipped samples.
    assert inner.counters()["catch_up_samples"] == 2
    assert inner.vrig.k == 500


def test_catch_up_policy_serves_every_sample(rig: RigParams, plant: Plant) -> None:
    clock = FakeClock()
    be = FaultyBackend(
        SimBackend(plant, seed=2, n_samples=700), on_read=stall_at(clock, 100, 2_500_000)
    )
    res = run_loop(
        be,
        build_controller(rig, "p"),
        step_refs(rig, 500),
        rig=rig,
        clock=clock,
        overrun="catch-up",
    )
    assert res.status == "completed"
    assert len(res) == 500
    late = res["lateness"]
    # 101 starts 1.5 Ts late (missed), 102 0.5 Ts late, then on time again.
    np.testing.assert_allclose(late[101:104], [1.5e-3, 0.5e-3, 0.0], rtol=0, atol=1e-12)
    assert res["missed"][101] == 1.0 and res["missed"][102] == 0.0
    assert res.timing.overruns >= 2


def test_bad_arguments(rig: RigParams, plant: Plant) -> None:
    ctrl = build_controller(rig, "p")
    be = SimBackend(plant, n_samples=10)
    with pytest.raises(ParameterError, match="overrun policy"):
        run_loop(be, ctrl, step_refs(rig, 5), rig=rig, clock=FakeClock(), overrun="late")
    with pytest.raises(ParameterError, match="shape"):
        run_loop(be, ctrl, np.zeros((5, 3)), rig=rig, clock=FakeClock())
    other = RigParams().with_overrides(timing={"Ts": 2e-3})
    with pytest.raises(ParameterError, match="differs"):
        run_loop(be, build_controller(other, "p"), step_refs(rig, 5), rig=rig, clock=FakeClock())


# --- lifecycle --------------------------------------------------------------------------


def state_of(be: RigBackend) -> LifecycleState:
    """``be.state``, read through a call: after ``assert be.state is X`` mypy narrows the
    attribute to ``X`` and does not see that ``be.activate()`` and friends change it."""
    return be.state


def test_lifecycle_write_refused_unless_active(plant: Plant) -> None:
    be = SimBackend(plant, n_samples=100)
    cal = Calibration.from_rig(plant.rig)
    c = cal.centre_counts
    assert c == 2048  # 5 V on 12 bits over 0-10 V: 2047.5 rounds up
    with pytest.raises(RigFault, match="write refused"):
        be.write((c, c))
    be.configure()
    assert state_of(be) is LifecycleState.INACTIVE
    be.read(0)  # reading is allowed while inactive
    with pytest.raises(RigFault, match="write refused"):
        be.write((c, c))
    be.activate()
    assert state_of(be) is LifecycleState.ACTIVE
    be.write((3000, 1000))
    assert be.held_counts == (3000, 1000)
    with pytest.raises(RigFault, match="outside"):
        be.write((5000, 0))
    assert state_of(be) is LifecycleState.FAULT and be.held_counts == (c, c)
    with pytest.raises(RigFault, match="write refused"):
        be.write((c, c))
    be.deactivate()
    be.activate()
    be.write((3000, 1000))
    be.deactivate()
    assert state_of(be) is LifecycleState.INACTIVE
    assert be.held_counts == (c, c) and be.command_counts == (c, c)
    be.close()
    assert state_of(be) is LifecycleState.FINALIZED


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_context_manager_reaches_safe_state_on_every_exit(
    plant: Plant, exc: type[BaseException]
) -> None:
    be = SimBackend(plant, n_samples=100)
    c = be.calibration.centre_counts
    with pytest.raises(exc):
        with be:
            assert be.state is LifecycleState.ACTIVE
            be.read(0)
            be.write((4000, 100))
            raise exc()
    assert be.held_counts == (c, c)
    assert be.state is LifecycleState.FINALIZED
    assert any(e["event"] == "safe_state" for e in be.events)


def test_keyboard_interrupt_in_loop_leaves_valves_centred(rig: RigParams, plant: Plant) -> None:
    be = SimBackend(plant, seed=0, n_samples=700)

    def ctrl_c(k: int) -> None:
        if k == 250:
            raise KeyboardInterrupt

    res = run_loop(
        be,
        build_controller(rig, "p"),
        step_refs(rig, 600),
        rig=rig,
        clock=FakeClock(),
        on_sample=ctrl_c,
    )
    assert res.status == "interrupted"
    assert len(res) == 251
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c)
    assert res.backend["final_command_counts"] == [c, c]


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_loop_after_a_whole_sample_logged_and_counted(
    tmp_path: Path, rig: RigParams, plant: Plant, signame: str
) -> None:
    """SIGINT/SIGTERM mid-sample: the loop finishes that sample, logs it, then stops, so the
    log and the result hold the same rows (an asynchronous KeyboardInterrupt could land
    between counting a row and logging it)."""
    import os
    import signal

    sig = getattr(signal, signame)
    be = SimBackend(plant, seed=0, n_samples=700)
    path = tmp_path / "log.csv"
    log = ChunkedLog(path, LOOP_CHANNELS, chunk=7)

    def kill(k: int) -> None:
        if k == 250:
            os.kill(os.getpid(), sig)  # the handler runs here, before on_sample returns

    res = run_loop(
        be, build_controller(rig, "p"), step_refs(rig, 600), rig=rig, clock=FakeClock(),
        log=log, on_sample=kill,
    )  # fmt: skip
    log.close()
    assert res.status == "interrupted"
    assert len(res) == 251 == len(read_log_csv(path))
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_a_second_signal_raises_only_until_the_request_is_held() -> None:
    """Before hold() a second signal is the way out of a start-up that hangs
    (KeyboardInterrupt); after it every signal is recorded and none raises."""
    import signal

    from pneutrack._signals import stop_on_signals

    with stop_on_signals() as stop:
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs before os.kill returns
        assert stop.requested and not stop.held
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
        stop.hold()
        for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGINT):
            os.kill(os.getpid(), sig)
    assert stop.received == ["SIGINT", "SIGTERM", "SIGINT", "SIGHUP", "SIGINT"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_a_signal_during_the_safe_state_does_not_cut_it_short(rig: RigParams, plant: Plant) -> None:
    """Ctrl-C stops the loop; more Ctrl-C while the valves are being centred (the safe state
    and the deactivation) are recorded in the stop request, and the run still ends
    'interrupted' with its centre confirmed, not with a KeyboardInterrupt out of the safe
    state (before, the default handler was back in place there)."""
    import signal

    from pneutrack._signals import StopRequest

    class SignalledWhileCentring(SimBackend):
        armed = False

        def _write_safe(self, c: int) -> None:
            if self.armed:
                os.kill(os.getpid(), signal.SIGINT)
            super()._write_safe(c)

    be = SignalledWhileCentring(plant, seed=0, n_samples=700)

    def ctrl_c(k: int) -> None:
        if k == 250:
            be.armed = True
            os.kill(os.getpid(), signal.SIGINT)

    stop = StopRequest()
    res = run_loop(
        be, build_controller(rig, "p"), step_refs(rig, 600), rig=rig, clock=FakeClock(),
        on_sample=ctrl_c, stop=stop,
    )  # fmt: skip
    assert res.status == "interrupted" and len(res) == 251
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c) and res.backend["final_command_counts"] == [c, c]
    assert [e["why"] for e in res.backend["events"] if e["event"] == "safe_state"][-2:] == [
        "interrupted", "deactivate",
    ]  # fmt: skip
    assert len(stop.received) >= 3 and stop.held
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_read_fault_is_a_rig_fault_in_safe_state(rig: RigParams, plant: Plant) -> None:
    def broken(k: int, cF: float, cx: float) -> tuple[float, float]:
        if k == 50:
            raise OSError("cable pulled")
        return cF, cx

    inner = SimBackend(plant, seed=0, n_samples=200)
    ctrl = build_controller(rig, "p")
    res = run_loop(
        FaultyBackend(inner, broken), ctrl, step_refs(rig, 100, 10), rig=rig, clock=FakeClock()
    )
    assert res.status.startswith("rig fault") and "cable pulled" in res.status
    assert len(res) == 50
    c = inner.calibration.centre_counts
    assert inner.held_counts == (c, c)


# --- logs -------------------------------------------------------------------------------


def test_chunked_log_is_readable_mid_run_and_complete_at_the_end(
    tmp_path: Path, rig: RigParams, plant: Plant
) -> None:
    path = tmp_path / "log.csv"
    seen: list[int] = []
    log = ChunkedLog(path, LOOP_CHANNELS, chunk=100)

    def peek(k: int) -> None:
        if k == 350:
            # Wait for the writer thread (not the loop's clock) to put queued chunks on
            # disk, without flushing the 50 rows still pending in the loop.
            done = threading.Event()
            log._queue.put(done)
            assert done.wait(5.0)
            seen.append(len(read_log_csv(path)))

    be = SimBackend(plant, seed=0, n_samples=700)
    ctrl = build_controller(rig, "p")
    res = run_loop(
        be, ctrl, step_refs(rig, 600), rig=rig, clock=FakeClock(), log=log, on_sample=peek
    )
    log.close()
    assert seen == [300]  # three complete chunks on disk at sample 350
    back = read_log_csv(path)
    assert back.channels == LOOP_CHANNELS
    np.testing.assert_array_equal(back.data, res.data)  # repr round-trips float64 exactly


def test_read_log_tolerates_a_cut_last_line(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    with ChunkedLog(path, ("t", "a"), chunk=2) as log:
        for i in range(5):
            log.append((float(i), 2.0 * i))
    with open(path, "a", encoding="utf-8") as fh:
        fh.write("5.0,")  # killed in the middle of a row
    assert len(read_log_csv(path)) == 5


def test_run_recorder_provisional_then_final(tmp_path: Path) -> None:
    from pneutrack.results import read_json

    rec = RunRecorder(tmp_path, {"command": ["x"]})
    rec.start()
    assert read_json(tmp_path / "manifest.json")["status"] == "running"
    rec.finish("tripped: force_limit", samples=3)
    man = read_json(tmp_path / "manifest.json")
    assert man["status"] == "tripped: force_limit" and man["samples"] == 3


def test_a_failed_safe_state_is_reported_not_claimed(rig: RigParams, plant: Plant) -> None:
    """The manifest's final_command_counts are what the device took: a safe-state command
    that fails leaves them at the last counts written, and the events say it failed."""

    class StuckOutput(SimBackend):
        dead = False

        def _write_safe(self, c: int) -> None:
            if self.dead:
                raise OSError("D/A output stuck")
            super()._write_safe(c)

    be = StuckOutput(plant, seed=0, n_samples=700)

    def die(k: int) -> None:
        if k == 250:
            be.dead = True
            raise KeyboardInterrupt

    res = run_loop(
        be, build_controller(rig, "p"), step_refs(rig, 600), rig=rig, clock=FakeClock(),
        on_sample=die,
    )  # fmt: skip
    assert res.status == "interrupted"
    c = be.calibration.centre_counts
    assert res.backend["final_command_counts"] != [c, c]
    assert res.backend["final_command_counts"] == list(be.command_counts)
    failed = [e for e in res.backend["events"] if e["event"] == "safe_state_failed"]
    assert failed and failed[0]["why"] == "interrupted" and "stuck" in failed[0]["error"]


# --- a log that cannot be written (disk full) --------------------------------------------

DEV_FULL = Path("/dev/full")  # Linux: every write fails with ENOSPC, as on a full disk
needs_dev_full = pytest.mark.skipif(
    not DEV_FULL.exists(), reason="needs /dev/full (Linux) to fail writes with ENOSPC"
)


def route_to_dev_full(log: ChunkedLog) -> None:
    """From now on the log's writes go to /dev/full (the disk is full from here on).

    Syncs first, so that every row so far (the current sample's included) is on disk;
    the next chunk then starts with the next row.
    """
    assert log.sync(5.0) and log.error is None
    full = os.open(DEV_FULL, os.O_WRONLY)
    try:
        os.dup2(full, log._fd)
    finally:
        os.close(full)


@needs_dev_full
def test_a_log_that_cannot_be_written_centres_the_valves_and_ends_the_run(
    tmp_path: Path, rig: RigParams, plant: Plant
) -> None:
    """Disk full mid-run (issue 10, item 6): before the fix the writer thread died and the
    loop drove the rig to the end of the scenario, reporting 'completed'."""
    path = tmp_path / "log.csv"
    log = ChunkedLog(path, LOOP_CHANNELS, chunk=10)
    failed_at: list[int] = []

    def disk_fills(k: int) -> None:
        if k == 300:
            route_to_dev_full(log)  # rows 0..300 are on disk; rows 301.. will not be
        if k == 309:  # rows 301..309: the first chunk that fails
            assert log.sync(5.0)  # wait for the writer's attempt, not the loop's clock
            assert isinstance(log.error, OSError) and log.error.errno == errno.ENOSPC
            failed_at.append(k)

    be = SimBackend(plant, seed=0, n_samples=2100)
    res = run_loop(
        be, build_controller(rig, "p"), step_refs(rig, 2000), rig=rig, clock=FakeClock(),
        log=log, on_sample=disk_fills,
    )  # fmt: skip
    assert failed_at == [309]
    # The next sample does not start: the run ends at once with the error in its status.
    assert len(res) == 310 and res.samples_planned == 2000
    assert res.status == f"log failure: {path}: [Errno 28] No space left on device"
    assert res.summary()["status"] == res.status
    assert res.summary()["log_failure"] == {
        "error": res.status.removeprefix("log failure: "),
        "rows_on_disk": 301,
    }
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c)
    assert res.backend["final_command_counts"] == [c, c]
    faults = [e for e in res.backend["events"] if e["event"] == "fault"]
    assert [e["reason"] for e in faults] == [res.status]
    # Reported in the status, so close() does not raise it again; the log keeps what the
    # disk took: every row before the failure.
    assert log.error_reported
    log.close()
    back = read_log_csv(path)
    np.testing.assert_array_equal(back.data, res.data[:301])


@needs_dev_full
def test_a_last_chunk_that_cannot_be_written_is_no_completed_run(
    tmp_path: Path, rig: RigParams, plant: Plant
) -> None:
    """The rows after the last full chunk are written after the last sample: a run whose
    log lost them must not report 'completed'."""
    path = tmp_path / "log.csv"
    log = ChunkedLog(path, LOOP_CHANNELS, chunk=100)

    def disk_fills(k: int) -> None:
        if k == 250:
            route_to_dev_full(log)

    be = SimBackend(plant, seed=0, n_samples=400)
    res = run_loop(
        be, build_controller(rig, "p"), step_refs(rig, 300), rig=rig, clock=FakeClock(),
        log=log, on_sample=disk_fills,
    )  # fmt: skip
    assert len(res) == 300
    assert res.status == f"log failure: {path}: [Errno 28] No space left on device"
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c)
    log.close()
    assert len(read_log_csv(path)) == 251


@needs_dev_full
def test_a_log_on_a_full_disk_stops_a_real_time_run_within_100_ms(
    tmp_path: Path, rig: RigParams, plant: Plant
) -> None:
    """On the real clock at 1 kHz, nothing synchronized with the writer thread: the run
    ends within 100 ms of the chunk that the full disk refused."""
    # The fsync in route_to_dev_full may stall the loop on a loaded machine; this test is
    # about the log, so the watchdog gets room for that stall (it has its own tests).
    rig = rig.with_overrides(safety={**NO_LIMIT, "watchdog_missed": 10_000})
    path = tmp_path / "log.csv"
    log = ChunkedLog(path, LOOP_CHANNELS, chunk=50)
    queued_at: list[int] = []
    queued_k: list[int] = []
    routed: list[int] = []

    def disk_fills(k: int) -> None:
        # Rows, not samples: the sync in route_to_dev_full can make the loop skip
        # deadlines, so sample 150 need not exist; the failing chunk is the first one
        # queued after the route, whatever sample completes it.
        if not routed and k >= 100:
            route_to_dev_full(log)  # the next chunk (the next 50 rows) fails
            routed.append(log.rows_queued)
        elif routed and not queued_at and log.rows_queued > routed[0]:
            queued_at.append(time.monotonic_ns())
            queued_k.append(k)

    be = SimBackend(plant, seed=0, n_samples=2100)
    t0 = time.monotonic()
    res = run_loop(
        be, build_controller(rig, "p"), step_refs(rig, 2000), rig=rig, clock=MonotonicClock(),
        log=log, on_sample=disk_fills,
    )  # fmt: skip
    ended = time.monotonic_ns()
    log.close()
    assert res.status.startswith("log failure: ") and "No space left on device" in res.status
    assert (ended - queued_at[0]) * 1e-9 < 0.1, "the loop ran on for 100 ms on a failed log"
    k_last = round(res["t"][-1] / rig.timing.Ts)
    assert queued_k[0] <= k_last < queued_k[0] + round(0.1 / rig.timing.Ts)
    assert time.monotonic() - t0 < 1.0  # not the 2 s of the scenario
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c)


def test_a_log_whose_header_cannot_be_written_is_refused_before_the_run(tmp_path: Path) -> None:
    if not DEV_FULL.exists():
        pytest.skip("needs /dev/full (Linux) to fail writes with ENOSPC")
    link = tmp_path / "log.csv"
    link.symlink_to(DEV_FULL)
    with pytest.raises(LogFailure, match="No space left on device"):
        ChunkedLog(link, LOOP_CHANNELS)


# --- a virtual rig that diverges (issue 10, item 3) -----------------------------------------


def test_a_diverging_virtual_rig_ends_the_run_as_a_rig_fault_with_valves_centred() -> None:
    """A valve too fast for RK4 at the default step (bandwidth 1 kHz): simulate() reports
    the divergence, and so must `run --backend sim` instead of logging a frozen x."""
    fast = RigParams().with_overrides(safety=NO_LIMIT, valve={"bandwidth_hz": 1000.0})
    be = SimBackend(make_plant(fast, "rig"), seed=0, n_samples=3100)
    res = run_loop(be, build_controller(fast, "p"), step_refs(fast, 3000), rig=fast,
                   clock=FakeClock())  # fmt: skip
    assert res.status.startswith("rig fault: sim: virtual rig diverged at t = "), res.status
    assert 0 < len(res) < 3000
    assert np.all(np.isfinite(res.data[:, :9]))  # no row of the diverged state was served
    c = be.calibration.centre_counts
    assert be.held_counts == (c, c)
    assert res.backend["final_command_counts"] == [c, c]


@needs_dev_full
def test_a_log_that_failed_before_a_rig_fault_is_recorded_with_it(
    tmp_path: Path, rig: RigParams, plant: Plant
) -> None:
    """A rig fault ends the run first; the log that failed as well is in the result, and
    close() does not raise it again (the caller can finish the manifest)."""
    path = tmp_path / "log.csv"
    log = ChunkedLog(path, LOOP_CHANNELS, chunk=1000)

    def broken(k: int, cF: float, cx: float) -> tuple[float, float]:
        if k == 1:
            route_to_dev_full(log)  # row 0 on disk; rows 1..49 fail, at the end
        if k == 50:
            raise OSError("cable pulled")
        return cF, cx

    inner = SimBackend(plant, seed=0, n_samples=200)
    res = run_loop(FaultyBackend(inner, broken), build_controller(rig, "p"),
                   step_refs(rig, 100, 10), rig=rig, clock=FakeClock(), log=log)  # fmt: skip
    assert res.status.startswith("rig fault") and "cable pulled" in res.status
    assert res.summary()["log_failure"] == {
        "error": f"{path}: [Errno 28] No space left on device",
        "rows_on_disk": 1,
    }
    c = inner.calibration.centre_counts
    assert inner.held_counts == (c, c)
    log.close()
    assert len(read_log_csv(path)) == 1


def test_a_signal_before_any_handler_of_ours_is_kept_for_the_first_stop_request() -> None:
    """install_early: a SIGINT during start-up raises KeyboardInterrupt and is recorded; a
    stop_on_signals entered later (the run's first line) starts with the stop requested,
    so a KeyboardInterrupt that a library swallowed does not lose the request."""
    import pneutrack._signals as sg

    old = {s: signal.getsignal(s) for s in sg.STOP_SIGNALS}
    sg.EARLY.clear()
    try:
        sg.install_early()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # the handler runs at the next bytecode; never reached
        assert sg.EARLY == ["SIGINT"]
        with sg.stop_on_signals() as stop:
            assert stop.requested and stop.received == ["SIGINT"]
    finally:
        sg.EARLY.clear()
        for s, h in old.items():
            signal.signal(s, h)
