"""The nidaqmx back-end against a stand-in for the nidaqmx task API (no hardware, no driver)."""

from __future__ import annotations

import math
import time
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pneutrack.discrete import build_controller
from pneutrack.errors import ParameterError, RigFault
from pneutrack.params import RigParams
from pneutrack.rig import FakeClock, LifecycleState, run_loop
from pneutrack.rig.nidaqmx import NidaqmxBackend, NidaqmxConfig, load_nidaqmx_config


class FakeChannels:
    def __init__(self, task: FakeTask, kind: str) -> None:
        self.task, self.kind = task, kind

    def add_ai_voltage_chan(self, physical_channel: str, **kw: Any) -> None:
        assert self.kind == "ai"
        self.task.channels.append((physical_channel, kw))

    def add_ao_voltage_chan(self, physical_channel: str, **kw: Any) -> None:
        assert self.kind == "ao"
        self.task.channels.append((physical_channel, kw))


class FakeTask:
    """Records channels, starts, stops, writes; reads return ``module.volts``."""

    def __init__(self, module: types.SimpleNamespace) -> None:
        self.module = module
        self.channels: list[tuple[str, dict[str, Any]]] = []
        self.ai_channels = FakeChannels(self, "ai")
        self.ao_channels = FakeChannels(self, "ao")
        self.started = self.closed = False
        self.writes: list[list[float]] = []
        module.tasks.append(self)

    def start(self) -> None:
        self.started = True

    def stop(self) -> None:
        self.started = False

    def close(self) -> None:
        self.closed = True

    def read(self, timeout: float = 10.0) -> list[float]:
        self.module.n_reads += 1
        return list(self.module.volts(self.module.n_reads - 1))

    def write(self, data: list[float]) -> None:
        wd = self.module.watchdog
        if wd is not None and wd.expired:
            # What the device does: writes refused, outputs held at the expiration states.
            raise RuntimeError("DaqError -200835: watchdog timer expired")
        self.writes.append(list(data))


class FakeWatchdog:
    """The device's watchdog timer: expires ``timeout`` s (monotonic) after the last reset.

    Models the documented behaviour of ``nidaqmx.system.WatchdogTask``: configured with
    AO expiration states, started, reset by ``reset_timer``; once expired the device holds
    the expiration states and refuses writes (:meth:`FakeTask.write`).
    """

    def __init__(self, module: types.SimpleNamespace, device: str, timeout: float) -> None:
        if device not in module.watchdog_devices:
            raise RuntimeError(f"DaqError -200220: device {device!r} has no watchdog timer")
        self.device, self.timeout = device, timeout
        self.states: list[Any] = []
        self.started = self.closed = False
        self.resets = 0
        self.forced = False
        self._last = 0.0
        self.log: list[str] = []
        module.watchdog = self

    def cfg_watchdog_ao_expir_states(self, states: list[Any]) -> None:
        self.states = list(states)
        self.log.append("cfg")

    def start(self) -> None:
        self.started, self._last = True, time.monotonic()
        self.log.append("start")

    def stop(self) -> None:
        self.started = False
        self.log.append("stop")

    def close(self) -> None:
        self.closed = True
        self.log.append("close")

    def reset_timer(self) -> None:
        self._last = time.monotonic()
        self.resets += 1

    @property
    def expired(self) -> bool:
        return self.started and (self.forced or time.monotonic() - self._last > self.timeout)


def fake_nidaqmx(volts: Any = None, watchdog_devices: tuple[str, ...] = ("Dev1",)) -> Any:
    mod = types.SimpleNamespace(tasks=[], n_reads=0, watchdog=None)
    mod.watchdog_devices = watchdog_devices
    mod.volts = volts or (lambda k: (0.0, 4.7666666))  # F = 0 N, x = 0.143 m
    mod.Task = lambda: FakeTask(mod)
    mod.constants = types.SimpleNamespace(
        TerminalConfiguration=types.SimpleNamespace(RSE="RSE", DIFF="DIFF"),
        WatchdogAOExpirState=types.SimpleNamespace(VOLTAGE="VOLTAGE"),
    )
    mod.system = types.SimpleNamespace(
        WatchdogTask=lambda device, timeout=10: FakeWatchdog(mod, device, timeout),
        watchdog=types.SimpleNamespace(AOExpirationState=lambda **kw: dict(kw)),
    )
    return mod


def test_configure_creates_the_channels_with_the_calibrated_ranges() -> None:
    rig = RigParams()
    mod = fake_nidaqmx()
    be = NidaqmxBackend(rig, NidaqmxConfig(ai_terminal="DIFF"), module=mod)
    with be:
        ai, ao = mod.tasks
        assert [c for c, _ in ai.channels] == ["Dev1/ai0", "Dev1/ai1"]
        assert ai.channels[0][1] == {"min_val": -10.0, "max_val": 10.0, "terminal_config": "DIFF"}
        assert [c for c, _ in ao.channels] == ["Dev1/ao0", "Dev1/ao1"]
        assert ao.channels[0][1] == {"min_val": 0.0, "max_val": 10.0}
        assert ai.started and ao.started
        centre_v = be.calibration.da_volts(2048)
        assert ao.writes[0] == [centre_v, centre_v]  # activate: safe state first
    assert ai.closed and ao.closed and be.state is LifecycleState.FINALIZED
    assert ao.writes[-1] == [centre_v, centre_v]  # deactivate: safe state


def test_volts_to_counts_and_counts_to_volts() -> None:
    rig = RigParams()
    mod = fake_nidaqmx(lambda k: (5.0, 2.5))
    with NidaqmxBackend(rig, module=mod) as be:
        cF, cx = be.read(0)
        # F: -10..10 V over counts 0..4095: 5 V -> 0.75 * 4095 = 3071.25 -> 3071.
        # x: 0..10 V: 2.5 V -> 1023.75 -> 1024.
        assert (cF, cx) == (3071.0, 1024.0)
        be.write((4095, 0))
        assert mod.tasks[1].writes[-1] == [10.0, 0.0]
        be.write((1000, 3000))
        np.testing.assert_allclose(
            mod.tasks[1].writes[-1], [1000 * 10 / 4095, 3000 * 10 / 4095], rtol=1e-15
        )


def test_out_of_range_clips_and_nan_stays_nan() -> None:
    rig = RigParams()
    mod = fake_nidaqmx(lambda k: (12.0, math.nan))
    with NidaqmxBackend(rig, module=mod) as be:
        cF, cx = be.read(0)
        assert cF == 4095.0 and math.isnan(cx)
        assert be.counters()["non_finite_readings"] == 1


@pytest.mark.parametrize(
    "volts, interlock", [((0.0, math.nan), "sensor_nan"), ((0.0, -1.0), "sensor_range")]
)
def test_loop_trips_on_bad_inputs_and_centres(volts: tuple[float, float], interlock: str) -> None:
    rig = RigParams()
    mod = fake_nidaqmx(lambda k: (0.0, 4.7666666) if k < 20 else volts)
    be = NidaqmxBackend(rig, module=mod)
    refs = np.tile([rig.paper.F0, rig.paper.x0], (100, 1))
    res = run_loop(be, build_controller(rig, "p"), refs, rig=rig, clock=FakeClock())
    assert res.status == f"tripped: {interlock}"
    assert res.trip is not None and res.trip.sample == 20
    c = be.calibration.da_volts(2048)
    assert mod.tasks[1].writes[-1] == [c, c]
    assert res.backend["true_outputs"].startswith("measured")
    assert np.all(np.isnan(res["P_a1"])) and np.array_equal(res["F"], res["F_meas"])


def test_missing_module_is_a_parameter_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_nidaqmx(name: str, *a: Any, **kw: Any) -> Any:
        if name == "nidaqmx":
            raise ImportError("no module named nidaqmx")
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_nidaqmx)
    be = NidaqmxBackend(RigParams())
    with pytest.raises(Exception, match="nidaqmx package is not installed"):
        be.configure()


def test_config_file(tmp_path: Path) -> None:
    p = tmp_path / "daq.toml"
    p.write_text('[nidaqmx]\nai_force = "PXI1Slot2/ai3"\nposition_v_max = 5\n')
    cfg = load_nidaqmx_config(p)
    assert cfg.ai_force == "PXI1Slot2/ai3" and cfg.position_v_max == 5.0
    p.write_text("[nidaqmx]\nspeed = 3\n")
    with pytest.raises(ParameterError, match=r"unknown key \[nidaqmx\] speed"):
        load_nidaqmx_config(p)
    p.write_text("[other]\n")
    with pytest.raises(ParameterError, match="unknown table"):
        load_nidaqmx_config(p)
    with pytest.raises(ParameterError, match="ai_terminal"):
        NidaqmxConfig(ai_terminal="SINGLE")
    with pytest.raises(ParameterError, match="must differ"):
        NidaqmxConfig(force_v_min=1.0, force_v_max=1.0)


def test_hardware_watchdog_armed_with_centre_reset_every_write_and_stopped_after_safe_state() -> (
    None
):
    rig = RigParams()
    mod = fake_nidaqmx()
    be = NidaqmxBackend(rig, module=mod)
    refs = np.tile([rig.paper.F0, rig.paper.x0], (50, 1))
    res = run_loop(be, build_controller(rig, "p"), refs, rig=rig, clock=FakeClock())
    assert res.status == "completed"
    wd = mod.watchdog
    centre_v = be.calibration.da_volts(be.calibration.centre_counts)
    assert wd.device == "Dev1" and wd.timeout == 0.1
    assert wd.states == [
        {"physical_channel": ch, "expiration_state": centre_v, "output_type": "VOLTAGE"}
        for ch in ("Dev1/ao0", "Dev1/ao1")
    ]
    assert wd.log == ["cfg", "start", "stop", "close"]
    # One reset after each of the 50 loop writes, plus the one at activation.
    assert wd.resets == 51 and be.counters()["watchdog_resets"] == 50
    # Stopped only after the deactivating safe state was written.
    ao = mod.tasks[1]
    assert ao.writes[-1] == [centre_v, centre_v]
    events = [e["event"] for e in be.events]
    assert events.index("hardware_watchdog_configured") < events.index("activated")


def test_a_stalled_process_is_centred_by_the_device_and_the_run_says_so() -> None:
    """The loop stops writing for longer than the timeout (what kill -9 or a hang does to
    the device): the device holds centre, the next write fails, the run ends as a rig fault
    naming the watchdog, and the safe state counts as confirmed by the device."""
    rig = RigParams()
    mod = fake_nidaqmx()
    cfg = NidaqmxConfig(watchdog_timeout=0.02)
    be = NidaqmxBackend(rig, cfg, module=mod)
    refs = np.tile([rig.paper.F0, rig.paper.x0 + 0.01], (200, 1))

    def stall(k: int) -> None:
        if k == 30:
            time.sleep(0.05)

    res = run_loop(
        be, build_controller(rig, "p"), refs, rig=rig, clock=FakeClock(), on_sample=stall
    )
    assert res.status.startswith("rig fault: nidaqmx: hardware watchdog expired")
    assert res.data.shape[0] == 31
    assert be.counters()["watchdog_expired"] == 1
    events = [e["event"] for e in be.events]
    assert "hardware_watchdog_expired" in events and "safe_state_failed" not in events
    c = be.calibration.centre_counts
    assert be.command_counts == (c, c)


def test_a_device_without_a_watchdog_fails_at_configure_with_one_line_and_an_opt_out() -> None:
    rig = RigParams()
    mod = fake_nidaqmx(watchdog_devices=())
    be = NidaqmxBackend(rig, module=mod)
    with pytest.raises(RigFault, match=r"hardware watchdog on 'Dev1' could not be configured") as e:
        be.configure()
    assert "watchdog = false" in str(e.value) and "\n" not in str(e.value)
    assert all(t.closed for t in mod.tasks)  # the AI and AO tasks were released
    # Opted out: no watchdog task, no watchdog counters.
    be = NidaqmxBackend(rig, NidaqmxConfig(watchdog=False), module=mod)
    with be:
        pass
    assert mod.watchdog is None and "watchdog_resets" not in be.counters()
    # CompactDAQ: the chassis owns the timer, named explicitly.
    mod = fake_nidaqmx(watchdog_devices=("cDAQ1",))
    cfg = NidaqmxConfig(ao_valve_a="cDAQ1Mod2/ao0", ao_valve_b="cDAQ1Mod2/ao1",
                        watchdog_device="cDAQ1")  # fmt: skip
    with NidaqmxBackend(rig, cfg, module=mod):
        assert mod.watchdog.device == "cDAQ1" and mod.watchdog.started


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"watchdog": 1}, r"watchdog = 1: must be true or false"),
        ({"watchdog_timeout": 0.0}, r"watchdog_timeout = 0.0: must be in \[0.002, 1\] s"),
        ({"watchdog_timeout": 5.0}, r"watchdog_timeout = 5.0: must be in"),
        ({"read_timeout": 1e9}, r"read_timeout = 1000000000.0: must be in \(0, 1\] s"),
    ],
)
def test_watchdog_options_are_bounded(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        NidaqmxConfig(**kw)


def test_watchdog_timeout_covers_five_sampling_periods() -> None:
    rig = RigParams().with_overrides(timing={"Ts": 0.01})
    with pytest.raises(ParameterError, match=r"at least 5 sampling periods \(\[timing\] Ts = 0.01"):
        NidaqmxBackend(rig, NidaqmxConfig(watchdog_timeout=0.02), module=fake_nidaqmx())


# --- hardware-timed single point (issue 14, item 4): the stand-in device's sample clock ---


class FakeTiming:
    def __init__(self, task: FakeTask) -> None:
        self.task = task
        self.calls: list[tuple[float, dict[str, Any]]] = []

    def cfg_samp_clk_timing(self, rate: float, **kw: Any) -> None:
        if self.task.module.refuse_hw_timing:
            raise RuntimeError("DaqError -200077: requested value is not supported")
        self.calls.append((rate, kw))


class FakeDevice:
    """A device whose sample clock ticks every ``Ts_ns`` on a fake time base ``t_ns``.

    ``DAQmxWaitForNextSampleClock(handle, timeout, *isLate)`` models the documented
    behaviour: it returns at the next tick; when a tick passed since the previous return
    without being waited for, it reports late (``isLate = 1``, or the status -209802 with
    ``late_status``) and still waits for the next one. The test moves ``t_ns`` to
    emulate computation (no real clock).
    """

    def __init__(self, Ts_ns: int, late_status: bool = False, fail_at: int = -1) -> None:
        self.Ts_ns, self.late_status, self.fail_at = Ts_ns, late_status, fail_at
        self.t_ns = 0
        self.tick = 0  # the last tick returned
        self.calls = 0
        self.handles: list[Any] = []
        self.argtypes: Any = None
        self.restype: Any = None

    @property
    def DAQmxWaitForNextSampleClock(self) -> FakeDevice:  # noqa: N802 - the C name
        return self

    def perf_ns(self) -> int:
        return self.t_ns

    def __call__(self, handle: Any, timeout: float, is_late: Any) -> int:
        self.calls += 1
        self.handles.append(handle)
        if self.calls == self.fail_at:
            return -200279  # any other error: the loop must fault
        nxt = self.t_ns // self.Ts_ns + 1
        late = nxt > self.tick + 1
        self.tick, self.t_ns = nxt, nxt * self.Ts_ns
        is_late.contents.value = int(late and not self.late_status)
        return -209802 if late and self.late_status else 0


def hw_module(refuse: bool = False) -> Any:
    mod = fake_nidaqmx()
    mod.refuse_hw_timing = refuse
    mod.constants.AcquisitionType = types.SimpleNamespace(HW_TIMED_SINGLE_POINT="HWTSP")
    make_task = mod.Task

    def task() -> FakeTask:
        t: FakeTask = make_task()
        t.timing = FakeTiming(t)  # type: ignore[attr-defined]
        t._handle = f"handle-{len(mod.tasks)}"  # type: ignore[attr-defined]
        return t

    mod.Task = task
    return mod


def hw_backend(dev: FakeDevice, timing: str = "hardware", refuse: bool = False) -> Any:
    cfg = NidaqmxConfig(watchdog=False, timing=timing)
    mod = hw_module(refuse)
    return NidaqmxBackend(RigParams(), cfg, module=mod, library=dev, perf_ns=dev.perf_ns), mod


def test_hardware_timing_paces_the_loop_on_the_sample_clock() -> None:
    dev = FakeDevice(1_000_000)
    be, mod = hw_backend(dev)
    be.configure()
    ai = mod.tasks[0]
    assert ai.timing.calls == [(1000.0, {"sample_mode": "HWTSP"})]
    assert mod.tasks[1].timing.calls == []  # outputs stay on-demand (safe state at once)
    clock = be.pacing_clock()
    assert clock is not None and be.timing == "hardware"
    rig = RigParams()
    refs = np.tile([rig.paper.F0, rig.paper.x0], (300, 1))
    res = run_loop(be, build_controller(rig, "p"), refs, rig=rig, clock=clock)
    assert res.status == "completed" and len(res) == 300
    assert set(dev.handles) == {ai._handle}
    # One tick per sample; the first deadline (one Ts after the start) is the first tick.
    assert dev.calls == 300 and res.backend["counters"]["late_ticks"] == 0
    np.testing.assert_array_equal(res["lateness"], 0.0)  # the fake time base: exact
    assert res.timing.missed_deadlines == 0
    assert {"event": "timing", "timing": "hardware", "rate_hz": 1000.0}.items() <= next(
        e for e in res.backend["events"] if e["event"] == "timing"
    ).items()


@pytest.mark.parametrize("late_status", [False, True])
def test_a_slow_cycle_is_a_late_tick_and_missed_deadlines(late_status: bool) -> None:
    dev = FakeDevice(1_000_000, late_status=late_status)
    be, mod = hw_backend(dev)
    be.configure()
    clock = be.pacing_clock()
    assert clock is not None
    stalls = []

    def slow_read(i: int) -> tuple[float, float]:
        if i == 100:
            dev.t_ns += 2_500_000  # the read of sample 100 takes 2.5 Ts
            stalls.append(i)
        return (0.0, 4.7666666)

    mod.volts = slow_read
    rig = RigParams()
    refs = np.tile([rig.paper.F0, rig.paper.x0], (300, 1))
    res = run_loop(be, build_controller(rig, "p"), refs, rig=rig, clock=clock)
    assert stalls == [100] and res.status == "completed"
    k = np.rint(res["t"] / rig.timing.Ts).astype(int)
    # The loop skipped the two deadlines that passed (--overrun skip) and the driver
    # reported the wait after them late: ticks 101 and 102 were never waited for.
    assert 101 not in k and 102 not in k and 103 in k and len(res) == 298
    assert res.timing.missed_deadlines == 2
    assert res.backend["counters"]["late_ticks"] == 1
    assert dev.calls == 298  # one wait per served sample


def test_auto_falls_back_to_software_timing_and_hardware_refuses_in_one_line() -> None:
    dev = FakeDevice(1_000_000)
    be, _ = hw_backend(dev, timing="auto", refuse=True)
    be.configure()
    assert be.pacing_clock() is None and be.timing == "software"
    ev = next(e for e in be.events if e["event"] == "timing")
    assert ev["timing"] == "software" and "-200077" in ev["why"]
    be.close()
    be, mod = hw_backend(dev, timing="hardware", refuse=True)
    with pytest.raises(RigFault, match='timing = "software"') as info:
        be.configure()
    assert "\n" not in str(info.value) and all(t.closed for t in mod.tasks)
    with pytest.raises(ParameterError, match="timing = 'x': allowed auto, hardware, software"):
        NidaqmxConfig(timing="x")


def test_a_failing_sample_clock_ends_the_run_as_a_rig_fault_valves_centred() -> None:
    dev = FakeDevice(1_000_000, fail_at=50)
    be, mod = hw_backend(dev)
    be.configure()
    clock = be.pacing_clock()
    assert clock is not None
    rig = RigParams()
    refs = np.tile([rig.paper.F0, rig.paper.x0], (300, 1))
    res = run_loop(be, build_controller(rig, "p"), refs, rig=rig, clock=clock)
    assert res.status.startswith("rig fault: ") and "status -200279" in res.status
    centre = be.calibration.da_volts(be.calibration.centre_counts)
    assert mod.tasks[1].writes[-1] == [centre, centre]
    assert len(res) == 49


def test_the_example_channel_file_in_docs_is_valid_and_names_every_key() -> None:
    import dataclasses

    path = Path(__file__).parent.parent / "docs" / "examples" / "nidaqmx.toml"
    cfg = load_nidaqmx_config(path)
    assert cfg == dataclasses.replace(NidaqmxConfig(), ai_terminal="DIFF")
    text = path.read_text()
    assert all(f"\n{f.name} = " in text for f in dataclasses.fields(NidaqmxConfig))
