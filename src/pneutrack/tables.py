"""The tables of a rig file, one frozen dataclass each, with their own range checks.

Each table is a TOML table of a rig file (``[paper]``, ``[design]``, ...); its fields carry
their unit and meaning (or the source of the assumption) as metadata. A table checks its
own values; checks across tables and the derivation of defaults that depend on the rest of
the rig belong to :class:`pneutrack.params.RigParams`.

References
----------
Paper, Table 1 and Eqs. (1)-(11), (28), (31).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from pneutrack.errors import ParameterError

__all__ = [
    "PaperParams",
    "DesignParams",
    "SupplyParams",
    "ValveParams",
    "FrictionParams",
    "SensorParams",
    "TimingParams",
    "SafetyParams",
    "TABLES",
    "Table",
    "require",
]


def _doc(unit: str, text: str) -> dict[str, str]:
    return {"unit": unit, "doc": text}


def _number(table: str, name: str, value: Any, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "an integer" if integer else "a number"
        raise ParameterError(f"[{table}] {name} = {value!r}: must be {kind}")
    if integer and not (isinstance(value, int) or float(value).is_integer()):
        raise ParameterError(f"[{table}] {name} = {value!r}: must be an integer")
    if not math.isfinite(float(value)):
        raise ParameterError(f"[{table}] {name} = {value!r}: must be finite")
    return float(value)


def require(table: str, name: str, value: float, ok: bool, allowed: str) -> None:
    if not ok:
        raise ParameterError(f"[{table}] {name} = {value!r}: allowed {allowed}")


class _Table:
    """Mixin: type-check every field, then run the table's own range checks.

    A field named in ``DERIVABLE`` may hold NaN, meaning "derive it from the rest of the rig"
    (:class:`RigParams` does); a table holding NaN defers its range checks until then.
    """

    TABLE = ""
    INTEGER_FIELDS: tuple[str, ...] = ()
    DERIVABLE: tuple[str, ...] = ()
    # Plausibility bounds on |value|: far beyond any pneumatic rig, tight enough that the
    # design's arithmetic stays finite (1e300 used to overflow it into a traceback).
    UPPER: dict[str, float] = {}
    # Lower plausibility bounds on positive values: a gain or coefficient of 1e-300 made the
    # design's arithmetic overflow (a traceback); values <= 0 are the range checks' to refuse.
    LOWER: dict[str, float] = {}

    def __post_init__(self) -> None:
        pending = False
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if f.name in self.DERIVABLE and isinstance(v, float) and math.isnan(v):
                pending = True
                continue
            if isinstance(v, bool) and f.type in ("bool",):
                continue
            if f.type == "bool":
                if not isinstance(v, bool):
                    raise ParameterError(f"[{self.TABLE}] {f.name} = {v!r}: must be true or false")
                continue
            if f.type == "str":
                if not isinstance(v, str):
                    raise ParameterError(f"[{self.TABLE}] {f.name} = {v!r}: must be a string")
                continue
            num = _number(self.TABLE, f.name, v, integer=f.name in self.INTEGER_FIELDS)
            object.__setattr__(self, f.name, int(num) if f.name in self.INTEGER_FIELDS else num)
        for name, hi in self.UPPER.items():
            v = getattr(self, name)
            if isinstance(v, float) and math.isnan(v):
                continue
            if abs(v) > hi:
                unit = next(f.metadata.get("unit", "") for f in fields(self) if f.name == name)  # type: ignore[arg-type]
                raise ParameterError(
                    f"[{self.TABLE}] {name} = {v!r}: allowed |{name}| <= {hi:g} {unit} "
                    "(plausibility bound)"
                )
        for name, lo in self.LOWER.items():
            v = getattr(self, name)
            if isinstance(v, float) and 0.0 < v < lo:
                unit = next(f.metadata.get("unit", "") for f in fields(self) if f.name == name)  # type: ignore[arg-type]
                raise ParameterError(
                    f"[{self.TABLE}] {name} = {v!r}: allowed >= {lo:g} {unit} (plausibility bound)"
                )
        if not pending:
            self._check()

    def _check(self) -> None:  # pragma: no cover - overridden
        pass

    def _positive(self, *names: str) -> None:
        for n in names:
            v = getattr(self, n)
            require(self.TABLE, n, v, v > 0, "> 0")

    def _non_negative(self, *names: str) -> None:
        for n in names:
            v = getattr(self, n)
            require(self.TABLE, n, v, v >= 0, ">= 0")


@dataclass(frozen=True)
class PaperParams(_Table):
    """The paper's Table 1, its friction force and the operating point (table ``[paper]``).

    All values SI. Keys are the paper's symbols; this table's format is stable.
    """

    TABLE = "paper"
    DERIVABLE = ("F_c",)
    UPPER = {
        "A1": 0.1, "A2": 0.1, "B": 1e5, "F_c": 1e4, "k_p0": 1e-5, "k_qa": 1.0, "k_qb": 1.0,
        "L": 5.0, "M": 1e3, "P10": 2e6, "P20": 2e6, "R": 1e4, "T_atm": 1e3, "V0": 0.1,
        "x0": 5.0, "F0": 1e5,
    }  # fmt: skip
    LOWER = {
        "A1": 1e-8, "A2": 1e-8, "k_p0": 1e-16, "k_qa": 1e-8, "k_qb": 1e-8, "L": 1e-4,
        "M": 1e-4, "P10": 1e3, "P20": 1e3, "R": 1.0, "T_atm": 1.0, "V0": 1e-9,
    }  # fmt: skip
    A1: float = field(default=1.26e-3, metadata=_doc("m^2", "cap-side piston area, Table 1"))
    A2: float = field(default=1.14e-3, metadata=_doc("m^2", "rod-side piston area, Table 1"))
    B: float = field(default=223.0, metadata=_doc("N/(m/s)", "viscous friction, Eq. (5), Table 1"))
    F_c: float = field(
        default=30.0,
        metadata=_doc(
            "N",
            "Coulomb friction of Eq. (5). ASSUMPTION: not in Table 1; 30 N is the low end of "
            "the 25-50 N typical of two 40 mm cylinders' seals (the paper gives no value). "
            "Derived when not given: 30 N times the bore over Table 1's, sqrt(A1 / 1.26e-3), "
            "seal friction growing with the seal's perimeter",
        ),
    )
    k_p0: float = field(
        default=3.09e-9,
        metadata=_doc("(kg/s)/Pa", "valve flow-pressure coefficient, Eqs. (7)-(10)"),
    )
    k_qa: float = field(default=1.95e-3, metadata=_doc("(kg/s)/V", "flow gain of valve a, Eq. (7)"))
    k_qb: float = field(default=1.44e-3, metadata=_doc("(kg/s)/V", "flow gain of valve b, Eq. (9)"))
    L: float = field(default=0.3, metadata=_doc("m", "full stroke, Table 1"))
    M: float = field(default=1.0, metadata=_doc("kg", "moving mass of pistons and rods, Eq. (5)"))
    P10: float = field(default=3.5e5, metadata=_doc("Pa", "cap-side pressure at x0 (absolute)"))
    P20: float = field(
        default=3.8e5,
        metadata=_doc(
            "Pa",
            "rod-side pressure at x0 (absolute); at rest Eq. (6) with equal cylinders puts it "
            "at (A1 P10 - F0/2) / A2 (P20_balanced), which the virtual rig holds",
        ),
    )
    R: float = field(default=287.0, metadata=_doc("J/(kg K)", "gas constant of air"))
    T_atm: float = field(default=293.0, metadata=_doc("K", "air temperature, Eqs. (1)-(4)"))
    V0: float = field(
        default=2.8e-4, metadata=_doc("m^3", "every chamber volume at x0, dead volume included")
    )
    kappa: float = field(default=1.4, metadata=_doc("-", "specific heat ratio"))
    x0: float = field(
        default=0.143, metadata=_doc("m", "operating point; the paper's text swaps the units")
    )
    F0: float = field(default=0.0, metadata=_doc("N", "force at the operating point"))

    def _check(self) -> None:
        self._positive("A1", "A2", "k_p0", "k_qa", "k_qb", "L", "M", "P10", "P20")
        self._positive("R", "T_atm", "V0")
        self._non_negative("B", "F_c")
        require(
            "paper", "A2", self.A2, self.A2 < self.A1, f"< A1 = {self.A1!r} (single-rod cylinder)"
        )
        require("paper", "kappa", self.kappa, 1.0 <= self.kappa <= 5.0 / 3.0, "in [1, 5/3]")
        require("paper", "x0", self.x0, 0.0 < self.x0 < self.L, f"in (0, L = {self.L!r}) m")
        # Chamber volumes V_a1 = V0 - A1 (x - x0), ... must stay positive over the stroke.
        worst = min(
            self.V0 - self.A1 * (self.L - self.x0),
            self.V0 - self.A2 * (self.L - self.x0),
            self.V0 - self.A1 * self.x0,
            self.V0 - self.A2 * self.x0,
        )
        require(
            "paper",
            "V0",
            self.V0,
            worst > 0.0,
            f"> {self.V0 - worst:.4g} m^3 so that every chamber volume stays positive "
            "over the stroke",
        )

    # Derived quantities of Eq. (11).
    @property
    def eta(self) -> float:
        """eta = kappa R T_atm / V0 [Pa/kg], Eq. (11)."""
        return self.kappa * self.R * self.T_atm / self.V0

    @property
    def P20_balanced(self) -> float:
        """The rod pressure that balances P10 at F0: ``(A1 P10 - F0/2) / A2`` [Pa].

        At rest each of the two equal cylinders carries F0/2 (Eqs. 5, 6). Table 1's
        P10 = 3.5 bar and F0 = 0 give 3.868 bar, 1.8 % above its P20 = 3.8 bar: the table's
        two pressures are not exactly consistent with F0 = 0.
        """
        return (self.A1 * self.P10 - 0.5 * self.F0) / self.A2

    @property
    def K_E(self) -> float:
        """Pneumatic stiffness K_E = kappa (A1^2 P10 + A2^2 P20) / V0 [N/m], Eq. (11)."""
        return self.kappa * (self.A1**2 * self.P10 + self.A2**2 * self.P20) / self.V0


@dataclass(frozen=True)
class DesignParams(_Table):
    """Design gains of Eqs. (28) and (31) (table ``[design]``)."""

    TABLE = "design"
    UPPER = {"K_PF": 10.0, "K_PX": 1e6, "omega_f": 1e5}
    LOWER = {"K_PF": 1e-9, "K_PX": 1e-6, "omega_f": 1e-6}
    K_PF: float = field(default=0.0125, metadata=_doc("V/N", "force gain, Eq. (28)"))
    K_PX: float = field(default=200.0, metadata=_doc("V/m", "position gain, Eq. (28)"))
    omega_f: float = field(default=40.0, metadata=_doc("rad/s", "corner of C_f, Eq. (31)"))
    J_factor_F: float = field(
        default=3.0,
        metadata=_doc(
            "-", "bandwidth of J's force channel over Hm's, Eq. (29): J_a = k beta/(s + k beta); "
            "the paper's 3 (other values go beyond the paper)",
        ),
    )  # fmt: skip
    J_factor_x: float = field(
        default=3.0,
        metadata=_doc(
            "-", "the same for J's position channel: J_b = k alpha/(s + (k alpha)^(1/3))^3; "
            "the paper's 3",
        ),
    )  # fmt: skip

    def _check(self) -> None:
        self._positive("K_PF", "K_PX", "omega_f")
        for n in ("J_factor_F", "J_factor_x"):
            v = getattr(self, n)
            require(self.TABLE, n, v, 1.0 < v <= 100.0, "in (1, 100]: J must be faster than Hm")


@dataclass(frozen=True)
class SupplyParams(_Table):
    """Air supply and exhaust (table ``[supply]``), virtual rig only."""

    TABLE = "supply"
    DERIVABLE = ("P_s",)
    P_s: float = field(
        default=4.9e5,
        metadata=_doc(
            "Pa",
            "supply pressure, absolute; not in the paper. Derived when not given: the supply "
            "at which the rig's centred valves hold the cap chambers at P10 and the rod "
            "chambers at P20_balanced (pneutrack.iso6358.holding_supply; 4.877 bar for "
            "Table 1)",
        ),
    )
    P_atm: float = field(default=1.013e5, metadata=_doc("Pa", "exhaust (atmospheric) pressure"))

    def _check(self) -> None:
        self._positive("P_atm")
        require("supply", "P_s", self.P_s, self.P_s > self.P_atm, f"> P_atm = {self.P_atm!r} Pa")


@dataclass(frozen=True)
class ValveParams(_Table):
    """Proportional 5/3 flow valves, MPYE-5 class (table ``[valve]``).

    The sonic conductances are not set here: the virtual rig calibrates them so that its
    linearization at the operating point reproduces Table 1's k_qa, k_qb and k_p0
    (see :func:`pneutrack.plant.calibrate_valves`).
    """

    TABLE = "valve"
    u_max: float = field(default=5.0, metadata=_doc("V", "command limit about the 5 V centre"))
    bandwidth_hz: float = field(
        default=100.0,
        metadata=_doc("Hz", "spool natural frequency. ASSUMPTION: MPYE-class data, ~100 Hz"),
    )
    damping: float = field(default=0.7, metadata=_doc("-", "spool damping ratio. ASSUMPTION"))
    dead_band: float = field(
        default=0.0,
        metadata=_doc(
            "V",
            "half-width of the spool overlap about centre in which the main orifices stay shut. "
            "ASSUMPTION: 0, MPYE valves are zero-lap; a dead band removes the small-signal flow "
            "gain at centre, so the rig linearization then no longer matches Table 1",
        ),
    )
    b: float = field(default=0.3, metadata=_doc("-", "critical pressure ratio, ISO 6358"))
    laminar_ratio: float = field(
        default=0.995,
        metadata=_doc("-", "pressure ratio above which the flow is linearized (laminar), ISO 6358"),
    )

    def _check(self) -> None:
        self._positive("u_max", "bandwidth_hz", "damping")
        self._non_negative("dead_band")
        require(
            "valve",
            "dead_band",
            self.dead_band,
            self.dead_band < self.u_max,
            f"< u_max = {self.u_max!r} V",
        )
        require("valve", "b", self.b, 0.0 < self.b < 1.0, "in (0, 1)")
        require(
            "valve",
            "laminar_ratio",
            self.laminar_ratio,
            self.b < self.laminar_ratio < 1.0,
            f"in (b = {self.b!r}, 1)",
        )


@dataclass(frozen=True)
class FrictionParams(_Table):
    """Stribeck friction with stiction, virtual rig only (table ``[friction]``).

    F_fric = B v + (F_c + (F_s - F_c) exp(-(v/v_s)^2)) sgn(v) while sliding; while stuck
    the friction balances the driving force up to the breakaway force F_s.
    """

    TABLE = "friction"
    DERIVABLE = ("F_s",)
    F_s: float = field(
        default=50.0,
        metadata=_doc(
            "N",
            "breakaway (static) force. ASSUMPTION: 40-70 N, typical of seals. Derived when "
            "not given: 5/3 of [paper] F_c (50 N for 30 N)",
        ),
    )
    v_s: float = field(
        default=0.01, metadata=_doc("m/s", "Stribeck velocity. ASSUMPTION: 5-25 mm/s typical")
    )

    def _check(self) -> None:
        self._non_negative("F_s")
        self._positive("v_s")


@dataclass(frozen=True)
class SensorParams(_Table):
    """Sensors, A/D and D/A (table ``[sensors]``).

    Counts map linearly onto the ranges: value = min + counts (max - min) / (2^bits - 1).
    """

    TABLE = "sensors"
    INTEGER_FIELDS = ("x_bits", "F_bits", "da_bits")
    DERIVABLE = ("x_max", "x_noise", "F_min", "F_max", "F_noise")
    x_min: float = field(default=0.0, metadata=_doc("m", "potentiometer reading at count 0"))
    x_max: float = field(
        default=0.3,
        metadata=_doc("m", "potentiometer reading at full scale. Derived when not given: L"),
    )
    x_bits: int = field(default=12, metadata=_doc("bit", "A/D resolution of x (paper: 12)"))
    x_noise: float = field(
        default=2.0e-5,
        metadata=_doc(
            "m",
            "potentiometer noise, std. ASSUMPTION: 0.02 mm over 300 mm; derived when not "
            "given: the same fraction of L, L (2e-5 / 0.3)",
        ),
    )
    F_min: float = field(
        default=-1000.0,
        metadata=_doc("N", "load-cell reading at count 0. Derived when not given: -F_max"),
    )
    F_max: float = field(
        default=1000.0,
        metadata=_doc(
            "N",
            "load-cell reading at full scale. Derived when not given: the 1-2-5 series value "
            "at or above both cylinders' full push, 2 A1 (P_s - P_atm) (1000 N, a 100 kgf "
            "cell, for Table 1)",
        ),
    )
    F_bits: int = field(default=12, metadata=_doc("bit", "A/D resolution of F (paper: 12)"))
    F_noise: float = field(
        default=1.0,
        metadata=_doc(
            "N",
            "load-cell noise, std. ASSUMPTION: 0.1 % of full scale; derived when not given: "
            "F_max / 1000",
        ),
    )
    da_bits: int = field(default=12, metadata=_doc("bit", "D/A resolution (paper: 12)"))
    da_min: float = field(default=0.0, metadata=_doc("V", "D/A output at count 0"))
    da_max: float = field(default=10.0, metadata=_doc("V", "D/A output at full scale"))
    load_cell: str = field(
        default="eq6",
        metadata=_doc("-", "'eq6' (Eq. 6) or 'coupling' (the rod force, docs/load-cell.md)"),
    )
    coupling_friction_a: float = field(
        default=0.5,
        metadata=_doc("-", "coupling: friction share of cylinder a. ASSUMPTION: 0.5, same seals"),
    )

    def _check(self) -> None:
        if self.load_cell not in ("eq6", "coupling"):
            raise ParameterError(
                f"[sensors] load_cell = {self.load_cell!r}: allowed 'eq6' or 'coupling'"
            )
        v = self.coupling_friction_a
        require("sensors", "coupling_friction_a", v, 0.0 <= v <= 1.0, "in [0, 1]")
        for n in ("x_bits", "F_bits", "da_bits"):
            v = getattr(self, n)
            require("sensors", n, v, 1 <= v <= 24, "an integer in [1, 24]")
        for lo, hi in (("x_min", "x_max"), ("F_min", "F_max"), ("da_min", "da_max")):
            require(
                "sensors", hi, getattr(self, hi), getattr(self, hi) > getattr(self, lo), f"> {lo}"
            )
        self._non_negative("x_noise", "F_noise")

    def lsb(self, channel: str) -> float:
        """Size of one count of ``channel`` ('x', 'F' or 'da') in SI units."""
        lo, hi, bits = (
            getattr(self, f"{channel}_min"),
            getattr(self, f"{channel}_max"),
            getattr(self, f"{channel}_bits"),
        )
        return float((hi - lo) / (2**bits - 1))


@dataclass(frozen=True)
class TimingParams(_Table):
    """Sampling (table ``[timing]``)."""

    TABLE = "timing"
    INTEGER_FIELDS = ("substeps", "delay_samples")
    Ts: float = field(default=1e-3, metadata=_doc("s", "control sampling period (1 kHz)"))
    substeps: int = field(
        default=2,
        metadata=_doc(
            "-",
            "RK4 steps of the plant per control sample; 2 (0.5 ms) is the largest step that "
            "keeps the rig's closed-loop response within 0.1 % of a ten times finer step "
            "(measured by the project's simulator benchmark and tests)",
        ),
    )
    delay_samples: int = field(
        default=0, metadata=_doc("-", "computation delay of the virtual rig, 0 or 1 sample")
    )

    def _check(self) -> None:
        require("timing", "Ts", self.Ts, 1e-5 <= self.Ts <= 0.1, "in [1e-5, 0.1] s")
        require("timing", "substeps", self.substeps, 1 <= self.substeps <= 1000, "in [1, 1000]")
        require(
            "timing", "delay_samples", self.delay_samples, self.delay_samples in (0, 1), "0 or 1"
        )


@dataclass(frozen=True)
class SafetyParams(_Table):
    """Interlocks of the real-time loop (table ``[safety]``)."""

    TABLE = "safety"
    INTEGER_FIELDS = ("watchdog_missed", "stuck_samples")
    DERIVABLE = (
        "x_soft_min", "x_soft_max", "F_limit", "ref_rate_x", "ref_rate_F", "frozen_travel",
    )  # fmt: skip
    x_soft_min: float = field(
        default=0.01,
        metadata=_doc(
            "m", "soft lower position limit. Derived when not given: min(L / 30, x0 / 2)"
        ),
    )
    x_soft_max: float = field(
        default=0.29,
        metadata=_doc(
            "m",
            "soft upper position limit. Derived when not given: max(L - L / 30, (x0 + L) / 2)",
        ),
    )
    F_limit: float = field(
        default=900.0,
        metadata=_doc(
            "N",
            "|F| above which the loop trips. Derived when not given: 0.9 of the load-cell range",
        ),
    )
    watchdog_missed: int = field(
        default=10, metadata=_doc("-", "consecutive missed deadlines that trip the watchdog")
    )
    stuck_samples: int = field(
        default=500,
        metadata=_doc("-", "samples of a bit-identical sensor reading that count as stuck"),
    )
    ref_rate_x: float = field(
        default=2.0,
        metadata=_doc(
            "m/s",
            "rate limit applied to the position reference. Derived when not given: the full "
            "stroke in 0.15 s, L / 0.15",
        ),
    )
    ref_rate_F: float = field(
        default=2.0e5,
        metadata=_doc(
            "N/s",
            "rate limit applied to the force reference. Derived when not given: the load "
            "cell's full scale in 5 ms, 200 F_max",
        ),
    )

    frozen_travel: float = field(
        default=0.01,
        metadata=_doc(
            "m",
            "travel the linear model (Eq. 11) predicts from the valve commands while the "
            "position reading stays on one count, at which the loop trips 'sensor_frozen'. "
            "Derived when not given: max(L / 30, (F_c + F_s) / K_E), twice the travel the "
            "frictionless model predicts while stiction holds the pistons (15 mm for Table 1)",
        ),
    )

    def _check(self) -> None:
        self._positive("frozen_travel")
        require(
            "safety",
            "x_soft_max",
            self.x_soft_max,
            self.x_soft_max > self.x_soft_min,
            "> x_soft_min",
        )
        self._positive("F_limit", "watchdog_missed", "stuck_samples", "ref_rate_x", "ref_rate_F")


TABLES: dict[str, type[_Table]] = {
    "paper": PaperParams,
    "design": DesignParams,
    "supply": SupplyParams,
    "valve": ValveParams,
    "friction": FrictionParams,
    "sensors": SensorParams,
    "timing": TimingParams,
    "safety": SafetyParams,
}

Table = _Table
