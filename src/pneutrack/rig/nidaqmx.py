"""The ``nidaqmx`` back-end: NI DAQ analog inputs for the sensors, analog outputs for the valves.

.. warning::
   This driver has **not been run on hardware**. It is written against the documented
   nidaqmx-python task API (``nidaqmx.Task()``, ``task.ai_channels.add_ai_voltage_chan``,
   ``task.ao_channels.add_ao_voltage_chan``, ``task.start``, ``task.read``,
   ``task.write``, ``task.stop``, ``task.close``) and tested only against a stand-in
   module in the project's tests. Check wiring, ranges and the safe state with the
   air supply off before the first real run.

**Timing** (``[nidaqmx] timing``; ``docs/nidaqmx.md``). ``"hardware"``: the input task is
hardware-timed single point (``task.timing.cfg_samp_clk_timing(1 / Ts, sample_mode=
AcquisitionType.HW_TIMED_SINGLE_POINT)``): the device's sample clock takes both inputs at
every tick, and the loop is paced by that clock instead of the computer's
(:class:`SampleClock`: ``DAQmxWaitForNextSampleClock`` of the NI-DAQmx C library through
ctypes, which nidaqmx-python does not wrap, on the task handle ``task._handle``; a tick
missed since the previous wait is the driver's ``isLate`` or error -209802/-209803, counted
as ``late_ticks``). The outputs stay on-demand, written as soon as the controller has run:
the centre command of the safe state must take effect at once on every way out, not at a
tick of a clock that may have stopped. ``"software"``: on-demand reads and writes paced by
the loop's clock (:class:`~pneutrack.rig.clock.MonotonicClock`). ``"auto"`` (default):
hardware where the device and driver accept it at configure, software otherwise (the
event ``timing`` in the manifest says which, and why). The hardware path has been run
only against the stand-in of ``tests/test_rig_nidaqmx.py``, never on a device.

One ``read()`` of both input channels and one ``write()`` of both outputs per sample. The
voltages are turned into the rig file's converter counts and back, so the loop and its
interlocks see exactly what they see on the virtual rig::

    c_F = round((v_F - force_v_min) / (force_v_max - force_v_min) * (2^F_bits - 1))
    c_x = round((v_x - position_v_min) / (position_v_max - position_v_min) * (2^x_bits - 1))
    v_valve = da_min + c_u (da_max - da_min) / (2^da_bits - 1)

Inputs beyond the configured voltage range clip to count 0 or full scale (the
``sensor_range`` interlock then trips); a NaN from the driver stays NaN (``sensor_nan``).
Set ``[sensors] F_bits``/``x_bits`` to the device's A/D resolution to keep all of it.

**Hardware watchdog** (``[nidaqmx] watchdog = true``, the default): the device's own
watchdog timer (``nidaqmx.system.WatchdogTask`` on ``watchdog_device``, by default the
device of ``ao_valve_a``) is armed with both valve outputs' expiration states at the
centre voltage, started after the safe state of :meth:`activate`, and reset after every
successful write. If the process stops writing for longer than ``watchdog_timeout``
(``kill -9``, a crash, a hung driver call, a stalled machine), the *device* drives both
valves to centre; this is the only protection against a dead process on a DAQ without a
bridge in between. The device then refuses writes until the expiration is cleared, so a
process that was only stalled ends its run with the fault "hardware watchdog expired"; its
safe state counts as confirmed because the device reports it holds the expiration states.
A device without AO expiration states fails at configure with a one-line error; set
``watchdog = false`` to run without it (then a killed process leaves the valves where
they were; say so in the lab's procedure).

The channel mapping lives in its own small TOML file (``pneutrack run --backend nidaqmx
--nidaqmx-config FILE``), table ``[nidaqmx]``, keys and defaults in :class:`NidaqmxConfig`.
"""

from __future__ import annotations

import ctypes
import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from types import ModuleType
from typing import Any

from pneutrack._types import JsonDict
from pneutrack.errors import ParameterError, RigFault
from pneutrack.params import RigParams
from pneutrack.rig.clock import Clock
from pneutrack.rig.interface import RigBackend
from pneutrack.sensors import Calibration

__all__ = ["NidaqmxConfig", "NidaqmxBackend", "SampleClock", "load_nidaqmx_config"]

_TERMINALS = ("DEFAULT", "RSE", "NRSE", "DIFF", "PSEUDO_DIFF")
TIMINGS = ("auto", "hardware", "software")
#: DAQmxWaitForNextSampleClock's "a sample clock was missed" (error, and the warning it
#: becomes with the Convert Late Errors to Warnings property) and "3 or more were missed".
LATE_CODES = (-209802, 209802, -209803)
#: Bounds of ``[nidaqmx] watchdog_timeout`` [s].
WATCHDOG_TIMEOUT_MIN, WATCHDOG_TIMEOUT_MAX = 0.002, 1.0
#: The watchdog timeout must cover at least this many sampling periods.
WATCHDOG_MIN_PERIODS = 5


@dataclass(frozen=True)
class NidaqmxConfig:
    """Channel mapping and input voltage ranges (table ``[nidaqmx]`` of its own file).

    Attributes
    ----------
    ai_force, ai_position : str
        Physical input channels of the load-cell amplifier and the potentiometer.
    ao_valve_a, ao_valve_b : str
        Physical output channels of valve a (force) and valve b (position).
    force_v_min, force_v_max : float
        Input voltages [V] at load-cell count 0 (``[sensors] F_min``) and full scale.
    position_v_min, position_v_max : float
        Input voltages [V] at potentiometer count 0 (``x_min``) and full scale.
    ai_terminal : str
        Input terminal configuration: DEFAULT (the device's), RSE, NRSE, DIFF, PSEUDO_DIFF.
    read_timeout : float
        Timeout of one on-demand read [s].
    watchdog : bool
        Arm the device's hardware watchdog (module docstring).
    watchdog_device : str
        Device that owns the watchdog timer; ``"auto"``: the device part of ``ao_valve_a``
        (``"Dev1"`` of ``"Dev1/ao0"``). On CompactDAQ it is the chassis (``"cDAQ1"``).
    watchdog_timeout : float
        Time without a write after which the device centres the valves [s], in
        [0.002, 1]; at least 5 sampling periods of the rig file.
    timing : str
        ``"auto"`` (default), ``"hardware"`` or ``"software"`` (module docstring).
    """

    ai_force: str = "Dev1/ai0"
    ai_position: str = "Dev1/ai1"
    ao_valve_a: str = "Dev1/ao0"
    ao_valve_b: str = "Dev1/ao1"
    force_v_min: float = -10.0
    force_v_max: float = 10.0
    position_v_min: float = 0.0
    position_v_max: float = 10.0
    ai_terminal: str = "DEFAULT"
    read_timeout: float = 0.01
    watchdog: bool = True
    watchdog_device: str = "auto"
    watchdog_timeout: float = 0.1
    timing: str = "auto"

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "bool":
                if not isinstance(v, bool):
                    raise ParameterError(f"[nidaqmx] {f.name} = {v!r}: must be true or false")
            elif f.type == "str":
                if not isinstance(v, str) or not v:
                    raise ParameterError(f"[nidaqmx] {f.name} = {v!r}: must be a non-empty string")
            else:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ParameterError(f"[nidaqmx] {f.name} = {v!r}: must be a finite number")
                object.__setattr__(self, f.name, float(v))
        for lo, hi in (("force_v_min", "force_v_max"), ("position_v_min", "position_v_max")):
            if not getattr(self, hi) != getattr(self, lo):
                raise ParameterError(
                    f"[nidaqmx] {hi} = {getattr(self, hi)!r}: must differ from {lo}"
                )
        if self.timing not in TIMINGS:
            raise ParameterError(
                f"[nidaqmx] timing = {self.timing!r}: allowed {', '.join(TIMINGS)}"
            )
        if self.ai_terminal not in _TERMINALS:
            raise ParameterError(
                f"[nidaqmx] ai_terminal = {self.ai_terminal!r}: allowed {', '.join(_TERMINALS)}"
            )
        if not 0 < self.read_timeout <= 1.0:
            raise ParameterError(
                f"[nidaqmx] read_timeout = {self.read_timeout!r}: must be in (0, 1] s"
            )
        if not WATCHDOG_TIMEOUT_MIN <= self.watchdog_timeout <= WATCHDOG_TIMEOUT_MAX:
            raise ParameterError(
                f"[nidaqmx] watchdog_timeout = {self.watchdog_timeout!r}: must be in "
                f"[{WATCHDOG_TIMEOUT_MIN:g}, {WATCHDOG_TIMEOUT_MAX:g}] s"
            )

    @property
    def watchdog_device_name(self) -> str:
        """The device that owns the watchdog timer (``"auto"`` resolved)."""
        if self.watchdog_device != "auto":
            return self.watchdog_device
        return self.ao_valve_a.split("/", 1)[0]


def load_nidaqmx_config(path: str | Path | None) -> NidaqmxConfig:
    """Read ``[nidaqmx]`` from a TOML file (``None``: the defaults).

    Raises
    ------
    ParameterError
        Missing or invalid file, other tables, unknown keys, bad values.
    """
    if path is None:
        return NidaqmxConfig()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"nidaqmx config {str(p)!r} not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"nidaqmx config {str(p)!r}: {exc}") from None
    extra = set(data) - {"nidaqmx"}
    if extra:
        raise ParameterError(
            f"nidaqmx config {str(p)!r}: unknown table(s) {sorted(extra)}: allowed [nidaqmx]"
        )
    table = data.get("nidaqmx", {})
    known = {f.name for f in fields(NidaqmxConfig)}
    for key in table:
        if key not in known:
            raise ParameterError(f"unknown key [nidaqmx] {key}: allowed {', '.join(sorted(known))}")
    return NidaqmxConfig(**table)


def _daqmx_library() -> Any:
    """The NI-DAQmx C library as nidaqmx-python loaded it (``nicai_utf8``/``nicaiu``, or
    ``libnidaqmx.so``; ``nidaqmx._lib.lib_importer.windll``: StdCall on Windows)."""
    from nidaqmx._lib import lib_importer

    return lib_importer.windll


def wait_for_next_sample_clock(library: Any, handle: Any) -> Callable[[float], bool]:
    """``timeout [s] -> late``: ``DAQmxWaitForNextSampleClock(taskHandle, timeout, *isLate)``.

    The call waits for the next tick of the task's sample clock; a tick missed since the
    previous call makes it report late (``isLate``, or one of :data:`LATE_CODES`) and
    still wait for the next one. Any other negative status is a :class:`RigFault`.
    """
    c_func = library.DAQmxWaitForNextSampleClock
    c_func.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.POINTER(ctypes.c_uint32)]
    c_func.restype = ctypes.c_int32
    is_late = ctypes.c_uint32(0)
    ptr = ctypes.pointer(is_late)

    def wait(timeout: float) -> bool:
        is_late.value = 0
        status = int(c_func(handle, timeout, ptr))
        if status in LATE_CODES:
            return True
        if status < 0:
            raise RigFault(f"nidaqmx: DAQmxWaitForNextSampleClock failed with status {status}")
        return bool(is_late.value)

    return wait


class SampleClock:
    """The device's sample clock as the loop's :class:`~pneutrack.rig.clock.Clock`.

    Time is counted in the device's ticks: after the wait that serves deadline d, the
    clock reads d plus the time since that wait returned (``perf_ns``), so the loop's
    lateness is the delay from the wait's return to its reading of the clock, and its
    overrun check (``--overrun``) compares the cycle with the tick period. A deadline is
    served by the first tick after the previous one unless the loop is behind:
    ``sleep_until_ns`` waits ``round((d - t_last) / Ts) - floor(elapsed / Ts)`` ticks (at
    least one; ticks that passed while the loop computed are not waited for again), and a
    deadline already passed returns at once (the loop counts it missed). ``late_ticks``
    counts the waits the driver reported late.

    Parameters
    ----------
    wait : callable
        ``timeout [s] -> late``, e.g. :func:`wait_for_next_sample_clock`.
    Ts_ns : int
        Tick period [ns].
    timeout : float
        Longest wait for one tick [s]; a clock that stops is a :class:`RigFault`.
    perf_ns : callable, optional
        Monotonic ns between ticks (default :func:`time.perf_counter_ns`).
    """

    realtime = True

    def __init__(
        self,
        wait: Callable[[float], bool],
        Ts_ns: int,
        timeout: float,
        perf_ns: Callable[[], int] | None = None,
    ) -> None:
        self._wait = wait
        self.Ts_ns = int(Ts_ns)
        self.timeout = float(timeout)
        self._perf = perf_ns if perf_ns is not None else time.perf_counter_ns
        self.late_ticks = 0
        self.ticks = 0
        self.restart()

    def restart(self) -> None:
        """Count from now (the input task has just started its clock)."""
        self._t = 0
        self._p = self._perf()

    def now_ns(self) -> int:
        """The last tick's time plus the time since the wait for it returned [ns]."""
        return self._t + self._perf() - self._p

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Wait for the tick that serves ``deadline_ns`` (class docstring)."""
        elapsed = self._perf() - self._p
        if self._t + elapsed >= deadline_ns:
            return
        n = max(1, round((deadline_ns - self._t) / self.Ts_ns) - elapsed // self.Ts_ns)
        for _ in range(n):
            if self._wait(self.timeout):
                self.late_ticks += 1
            self.ticks += 1
        self._p = self._perf()
        self._t = deadline_ns


def _import_nidaqmx() -> ModuleType:
    try:
        import nidaqmx
    except ImportError:
        raise ParameterError(
            "backend nidaqmx: the nidaqmx package is not installed "
            "(pip install 'pneutrack[nidaqmx]', plus the NI-DAQmx driver from ni.com)"
        ) from None
    return nidaqmx  # type: ignore[no-any-return]


class NidaqmxBackend(RigBackend):
    """NI DAQ device as a rig back-end (module docstring; **not run on hardware**).

    Parameters
    ----------
    rig : RigParams
        Calibration of ``[sensors]``.
    config : NidaqmxConfig
        Channels and input voltage ranges.
    module : module, optional
        The ``nidaqmx`` module or a stand-in with the same task API (tests).
    library : object, optional
        The NI-DAQmx C library (its ``DAQmxWaitForNextSampleClock``) or a stand-in;
        default: the one nidaqmx-python loaded.
    perf_ns : callable, optional
        The time base of :class:`SampleClock` between ticks (default
        :func:`time.perf_counter_ns`; a stand-in device's own in tests).
    """

    name = "nidaqmx"

    def __init__(
        self,
        rig: RigParams,
        config: NidaqmxConfig | None = None,
        module: Any = None,
        library: Any = None,
        perf_ns: Callable[[], int] | None = None,
    ) -> None:
        super().__init__(Calibration.from_rig(rig))
        self.config = config if config is not None else NidaqmxConfig()
        self._module = module
        self.ai_task: Any = None
        self.ao_task: Any = None
        c = self.config
        cal = self.calibration
        self._f_scale = cal.F_top / (c.force_v_max - c.force_v_min)
        self._x_scale = cal.x_top / (c.position_v_max - c.position_v_min)
        self.non_finite_readings = 0
        self.wd_task: Any = None
        self.watchdog_resets = 0
        self.watchdog_expired = False
        self._library = library
        self._perf_ns = perf_ns
        self.sample_clock: SampleClock | None = None
        self.timing = "software"  # resolved at configure
        Ts = rig.timing.Ts
        self._Ts = Ts
        if c.watchdog and c.watchdog_timeout < WATCHDOG_MIN_PERIODS * Ts:
            raise ParameterError(
                f"[nidaqmx] watchdog_timeout = {c.watchdog_timeout:g}: must be at least "
                f"{WATCHDOG_MIN_PERIODS} sampling periods ([timing] Ts = {Ts:g} s)"
            )

    def _on_configure(self) -> None:
        nd = self._module if self._module is not None else _import_nidaqmx()
        self._module = nd
        c, cal = self.config, self.calibration
        kw: JsonDict = {}
        if c.ai_terminal != "DEFAULT":
            kw["terminal_config"] = getattr(nd.constants.TerminalConfiguration, c.ai_terminal)
        try:
            self.ai_task = nd.Task()
            for chan, lo, hi in (
                (c.ai_force, c.force_v_min, c.force_v_max),
                (c.ai_position, c.position_v_min, c.position_v_max),
            ):
                self.ai_task.ai_channels.add_ai_voltage_chan(
                    chan, min_val=min(lo, hi), max_val=max(lo, hi), **kw
                )
            self.ao_task = nd.Task()
            for chan in (c.ao_valve_a, c.ao_valve_b):
                self.ao_task.ao_channels.add_ao_voltage_chan(
                    chan, min_val=cal.da_min, max_val=cal.da_min + cal.da_lsb * cal.da_top
                )
            self._configure_timing(nd)
        except Exception:
            self._on_close()
            raise
        if c.watchdog:
            self._configure_watchdog(nd)

    def _configure_timing(self, nd: Any) -> None:
        """Hardware-timed single-point inputs paced by :class:`SampleClock`, if asked for."""
        c = self.config
        self.timing, self.sample_clock = "software", None
        if c.timing == "software":
            self._event("timing", timing="software", why="[nidaqmx] timing = software")
            return
        try:
            hw = nd.constants.AcquisitionType.HW_TIMED_SINGLE_POINT
            self.ai_task.timing.cfg_samp_clk_timing(1.0 / self._Ts, sample_mode=hw)
            library = self._library if self._library is not None else _daqmx_library()
            wait = wait_for_next_sample_clock(library, self.ai_task._handle)
        except Exception as exc:
            if c.timing == "hardware":
                raise RigFault(
                    f"nidaqmx: hardware-timed single point refused ({exc}); set [nidaqmx] "
                    'timing = "software" (or "auto") to pace the loop on the computer\'s clock'
                ) from exc
            self._event("timing", timing="software", why=f"hardware timing refused: {exc}")
            return
        Ts_ns = round(self._Ts * 1e9)
        self.sample_clock = SampleClock(wait, Ts_ns, c.read_timeout, self._perf_ns)
        self.timing = "hardware"
        self._event("timing", timing="hardware", rate_hz=1.0 / self._Ts)

    def pacing_clock(self) -> Clock | None:
        """The device's :class:`SampleClock` when the inputs are hardware-timed, else None."""
        return self.sample_clock

    def _configure_watchdog(self, nd: Any) -> None:
        """Create the device's watchdog task with both valves' expiration states at centre."""
        c, cal = self.config, self.calibration
        dev = c.watchdog_device_name
        centre_v = cal.da_volts(cal.centre_counts)
        try:
            wd = nd.system.WatchdogTask(dev, timeout=c.watchdog_timeout)
            self.wd_task = wd
            states = [
                nd.system.watchdog.AOExpirationState(
                    physical_channel=chan,
                    expiration_state=centre_v,
                    output_type=nd.constants.WatchdogAOExpirState.VOLTAGE,
                )
                for chan in (c.ao_valve_a, c.ao_valve_b)
            ]
            wd.cfg_watchdog_ao_expir_states(states)
        except Exception as exc:
            self._on_close()
            raise RigFault(
                f"nidaqmx: the hardware watchdog on {dev!r} could not be configured ({exc}); "
                "set [nidaqmx] watchdog_device to the device or chassis that owns the timer, "
                "or watchdog = false to run without it (a killed process then leaves the "
                "valves where they were)"
            ) from exc
        self._event(
            "hardware_watchdog_configured",
            device=dev, timeout_s=c.watchdog_timeout, expiration_volts=centre_v,
        )  # fmt: skip

    def _on_activate(self) -> None:
        self.ai_task.start()
        if self.sample_clock is not None:
            self.sample_clock.restart()
        self.ao_task.start()
        if self.wd_task is not None:
            self.watchdog_expired = False
            self.wd_task.start()
            self.wd_task.reset_timer()

    def _on_deactivate(self) -> None:
        try:
            if self.wd_task is not None:
                self.wd_task.stop()
        finally:
            self.ai_task.stop()
            self.ao_task.stop()

    def _on_close(self) -> None:
        for name in ("wd_task", "ao_task", "ai_task"):
            task = getattr(self, name)
            if task is not None:
                try:
                    task.close()
                finally:
                    setattr(self, name, None)

    def _counts(self, v: float, v_min: float, scale: float, top: int) -> float:
        if not math.isfinite(v):
            self.non_finite_readings += 1
            return math.nan
        c = math.floor((v - v_min) * scale + 0.5)
        return float(min(max(c, 0), top))

    def _read_counts(self, k: int) -> tuple[float, float]:
        data = self.ai_task.read(timeout=self.config.read_timeout)
        if len(data) != 2:
            raise RigFault(f"read returned {len(data)} values, expected 2 (F, x)")
        c, cal = self.config, self.calibration
        return (
            self._counts(float(data[0]), c.force_v_min, self._f_scale, cal.F_top),
            self._counts(float(data[1]), c.position_v_min, self._x_scale, cal.x_top),
        )

    def _expired(self) -> bool:
        """True if the device reports its watchdog expired (outputs at centre)."""
        if self.wd_task is None:
            return False
        try:
            expired = bool(self.wd_task.expired)
        except Exception:  # noqa: BLE001 - the device cannot confirm anything then
            return False
        if expired and not self.watchdog_expired:
            self.watchdog_expired = True
            self._event("hardware_watchdog_expired", timeout_s=self.config.watchdog_timeout)
        return expired

    def _write_counts(self, ca: int, cb: int) -> None:
        cal = self.calibration
        try:
            self.ao_task.write([cal.da_volts(ca), cal.da_volts(cb)])
        except Exception as exc:
            if self._expired():
                raise RigFault(
                    "hardware watchdog expired (no write for more than "
                    f"{self.config.watchdog_timeout:g} s); the device holds the valves centred"
                ) from exc
            raise
        if self.wd_task is not None:
            self.wd_task.reset_timer()
            self.watchdog_resets += 1

    def _write_safe(self, c: int) -> None:
        if self.ao_task is None:
            raise RigFault("nidaqmx: no output task")
        v = self.calibration.da_volts(c)
        try:
            self.ao_task.write([v, v])
        except Exception:
            # An expired watchdog refuses writes but holds the expiration states, which
            # are the centre voltage: the safe state is confirmed by the device itself.
            if self._expired():
                return
            raise

    def counters(self) -> dict[str, int]:
        out = {"non_finite_readings": self.non_finite_readings}
        if self.sample_clock is not None:
            out["sample_clock_ticks"] = self.sample_clock.ticks
            out["late_ticks"] = self.sample_clock.late_ticks
        if self.config.watchdog:
            out["watchdog_resets"] = self.watchdog_resets
            out["watchdog_expired"] = int(self.watchdog_expired)
        return out
