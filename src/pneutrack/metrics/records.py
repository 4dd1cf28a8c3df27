"""The metrics of one run as frozen records (JSON form: :class:`~pneutrack.codec.Record`).

:func:`pneutrack.metrics.run_metrics` returns a :class:`RunMetrics`; its ``to_dict`` is the
``metrics.json`` of a run directory. Units SI (N, m, s); definitions in
:mod:`pneutrack.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pneutrack.codec import Record

__all__ = [
    "ErrorKey",
    "ERROR_KEYS",
    "ErrorStats",
    "ChannelStats",
    "StepMetrics",
    "Vibration",
    "ChannelVibration",
    "Saturation",
    "CrossErrors",
    "RunInteraction",
    "RunMetrics",
    "Excursion",
    "InteractionMetrics",
    "INTERACTION_NOTE",
]

ErrorKey = Literal["e_f", "e_x"]
"""Error channels: force ``e_f = F_ref - F`` [N] and position ``e_x = x_ref - x`` [m]."""
ERROR_KEYS: tuple[ErrorKey, ErrorKey] = ("e_f", "e_x")

INTERACTION_NOTE = (
    "largest |e| of a channel whose reference is constant while the other steps; None when "
    "every step changes both references at once (see the single-channel interaction runs)"
)


@dataclass(frozen=True)
class ErrorStats(Record):
    """Statistics of an error signal; ``None`` everywhere and ``n = 0`` over no sample.

    Attributes
    ----------
    mean, std, rms, max_abs : float or None
        Mean, population standard deviation (ddof 0), root mean square and largest
        absolute value [N or m].
    n : int
        Number of samples.
    """

    mean: float | None
    std: float | None
    rms: float | None
    max_abs: float | None
    n: int


@dataclass(frozen=True)
class ChannelStats(Record):
    """:class:`ErrorStats` of both channels over the same samples."""

    e_f: ErrorStats
    e_x: ErrorStats

    def of(self, key: ErrorKey) -> ErrorStats:
        """The statistics of channel ``key``."""
        return self.e_f if key == "e_f" else self.e_x


@dataclass(frozen=True)
class StepMetrics(Record):
    """Response to one reference step (:func:`pneutrack.metrics.step_metrics`).

    Attributes
    ----------
    t : float
        Step instant [s].
    channel : {'F', 'x'}
    height : float
        Step height [N or m].
    window : (float, float)
        ``[t_s, t_end]``: to the next step on the channel or the end of the run [s].
    overshoot : float
        ``max(0, max sign(h) (y - r))`` over the window [N or m].
    overshoot_pct : float
        100 overshoot / |h| [%].
    settling_time : float or None
        From the step into the band until the end of the window [s]; None if not settled.
    settled : bool
    band : float
        Half-width of the settling band, ``band_pct / 100 |h|`` [N or m].
    band_pct : float
        [%] of |h|.
    rise_time : float or None
        10 % to 90 % of the step [s]; None when 90 % is never reached.
    peak_error : float
        Largest |e| in the window [N or m].
    simultaneous : bool
        The other channel steps at the same instant.
    cross_max_abs : float or None
        Largest |e| of the other channel over the window when its reference is constant
        there, else None [m or N].
    """

    t: float
    channel: Literal["F", "x"]
    height: float
    window: tuple[float, float]
    overshoot: float
    overshoot_pct: float
    settling_time: float | None
    settled: bool
    band: float
    band_pct: float
    rise_time: float | None
    peak_error: float
    simultaneous: bool
    cross_max_abs: float | None


@dataclass(frozen=True)
class Vibration(Record):
    """The steady window with the largest peak-to-peak of the de-meaned error.

    Attributes
    ----------
    p2p : float or None
        Peak-to-peak [N or m]; None (and every field) when there is no steady window.
    freq_hz : float or None
        Mean zero-crossing frequency [Hz].
    window : (float, float) or None
        The window [s].
    reference_constant : bool or None
        The channel's reference is constant over the window (a vibration about a steady
        state, not a tracking error).
    """

    p2p: float | None = None
    freq_hz: float | None = None
    window: tuple[float, float] | None = None
    reference_constant: bool | None = None


@dataclass(frozen=True)
class ChannelVibration(Record):
    """:class:`Vibration` of both channels."""

    e_f: Vibration
    e_x: Vibration

    def of(self, key: ErrorKey) -> Vibration:
        """The vibration of channel ``key``."""
        return self.e_f if key == "e_f" else self.e_x


@dataclass(frozen=True)
class Saturation(Record):
    """Fraction of samples with ``|u| >= u_max``, per valve [-]."""

    u_a: float
    u_b: float


@dataclass(frozen=True)
class CrossErrors(Record):
    """Largest |e| of each channel while only the other channel steps [N, m]; None if never."""

    e_f: float | None = None
    e_x: float | None = None


@dataclass(frozen=True)
class RunInteraction(Record):
    """Interaction seen in an ordinary run (see :data:`INTERACTION_NOTE`)."""

    cross_max_abs: CrossErrors
    note: str = INTERACTION_NOTE


@dataclass(frozen=True)
class RunMetrics(Record):
    """Every metric of one run (:func:`pneutrack.metrics.run_metrics`), SI.

    Attributes
    ----------
    scenario, controller, plant : str
    status : str
        'ok', or why the run stopped ('diverged: ...').
    samples : int
    duration : float
        Recorded duration [s].
    whole, steady : ChannelStats
        Over every sample, and over the steady windows.
    steady_windows : tuple of (t0, t1)
        The windows used [s].
    steps : tuple of StepMetrics
    vibration : ChannelVibration
    saturation : Saturation
    interaction : RunInteraction
    """

    scenario: str
    controller: str
    plant: str
    status: str
    samples: int
    duration: float
    whole: ChannelStats
    steady: ChannelStats
    steady_windows: tuple[tuple[float, float], ...]
    steps: tuple[StepMetrics, ...]
    vibration: ChannelVibration
    saturation: Saturation
    interaction: RunInteraction

    @property
    def ok(self) -> bool:
        """The run went to its end (``status == 'ok'``)."""
        return self.status == "ok"

    @property
    def key(self) -> str:
        """``<scenario>/<controller>``."""
        return f"{self.scenario}/{self.controller}"


@dataclass(frozen=True)
class Excursion(Record):
    """Largest |e| of the held channel in a single-channel step run.

    Attributes
    ----------
    max_abs : float
        [m or N].
    relative : float
        ``max_abs`` / |held channel's own step height| [-].
    per_unit : float
        ``max_abs`` / |height of the step that caused it| [m/N or N/m].
    """

    max_abs: float
    relative: float
    per_unit: float


@dataclass(frozen=True)
class InteractionMetrics(Record):
    """Interaction from the two single-channel step runs (:func:`interaction_metrics`).

    Attributes
    ----------
    x_from_F : Excursion
        Position error caused by the force step alone [m].
    F_from_x : Excursion
        Force error caused by the position step alone [N].
    F_height, x_height : float
        The step heights [N], [m].
    """

    x_from_F: Excursion
    F_from_x: Excursion
    F_height: float
    x_height: float
