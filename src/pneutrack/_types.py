"""Shared array types and name vocabularies, the bottom layer of the package.

One home for every name that crosses module boundaries, so the command line's choices
and the library's checks are the same tuples:

* log channels of a closed-loop run (:data:`CHANNELS`) and of a real-time run
  (:data:`LOOP_CHANNELS`, the same plus :data:`TIMING_CHANNELS`);
* controller input and output names (:data:`CONTROLLER_INPUTS`, :data:`CONTROLLER_OUTPUTS`);
* controller, discretization and plant names (:data:`CONTROLLERS`, :data:`METHODS`,
  :data:`PLANTS`);
* how a run ends (:data:`ENDINGS`, :func:`ending_of`): the words ``run`` prints, its
  manifest's ``ended`` and ``status`` hold and ``report`` shows.

Conventions (kept everywhere): outputs y = (F, x), inputs u = (u_a, u_b), references
r = (F_ref, x_ref), in this order; SI units; arrays float64, time-major.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Array",
    "FIT_MODELS",
    "CArray",
    "BoolArray",
    "CHANNELS",
    "TIMING_CHANNELS",
    "LOOP_CHANNELS",
    "CONTROLLER_INPUTS",
    "CONTROLLER_OUTPUTS",
    "CONTROLLERS",
    "METHODS",
    "PLANTS",
    "OVERRUN_POLICIES",
    "ENDED_COMPLETED",
    "ENDED_TRIPPED",
    "ENDED_RIG_FAULT",
    "ENDED_LOG_FAILURE",
    "ENDED_INTERRUPTED",
    "ENDED_DIVERGED",
    "ENDED_ERROR",
    "ENDINGS",
    "OK_ENDINGS",
    "ending_of",
    "JSON",
    "JSONObject",
    "JsonDict",
]

Array = NDArray[np.float64]
"""Real float64 array (SI units)."""
CArray = NDArray[np.complex128]
"""Complex array (frequency responses, poles)."""
BoolArray = NDArray[np.bool_]
JSON: TypeAlias = "None | bool | int | float | str | Sequence[JSON] | Mapping[str, JSON]"
"""A JSON value as :func:`json.loads` returns it (or as a ``to_dict()`` builds it)."""
JSONObject: TypeAlias = Mapping[str, JSON]
"""A JSON object, read-only."""
JsonDict: TypeAlias = dict[str, JSON]
"""A JSON object being built for a file (a manifest, a log header). Not for data that flows
between modules: that has a dataclass."""

CHANNELS: tuple[str, ...] = (
    "t", "F_ref", "x_ref", "F", "x", "F_meas", "x_meas",
    "u_a", "u_b", "P_a1", "P_a2", "P_b1", "P_b2",
)  # fmt: skip
"""Columns of a closed-loop log: time [s], references [N, m], true and measured outputs
[N, m], valve commands about centre [V], chamber pressures [Pa]."""

TIMING_CHANNELS: tuple[str, ...] = ("lateness", "compute_time", "missed")
"""Extra columns of a real-time log: wake-up lateness [s], compute time [s], missed (0/1)."""

LOOP_CHANNELS: tuple[str, ...] = CHANNELS + TIMING_CHANNELS
"""Columns of a real-time run's log."""

CONTROLLER_INPUTS: tuple[str, ...] = ("F_ref", "x_ref", "F", "x")
"""Controller inputs w, as deviations from the operating point (F0, x0) [N, m, N, m]."""

CONTROLLER_OUTPUTS: tuple[str, ...] = ("u_a", "u_b")
"""Controller outputs: valve commands about the valve centre [V]."""

CONTROLLERS: tuple[str, ...] = ("p", "noninteracting", "proposed")
"""The paper's controllers: proportional (Fig. 6), non-interacting (Eq. 18, Fig. 3) and the
proposed one (Eqs. 25-27, Figs. 4-5)."""

METHODS: tuple[str, ...] = ("tustin", "zoh")
"""Discretizations of a continuous controller."""

PLANTS: tuple[str, ...] = ("paper", "rig")
"""Plant models: the paper's Eqs. (1)-(10), and the virtual rig."""

FIT_MODELS: tuple[str, ...] = ("rig", "paper")
"""Models ``identify`` fits: the rig file's orifice valves, or the linear flows of Eqs.
(7)-(10) (:data:`pneutrack.identify.model.MODELS`)."""

OVERRUN_POLICIES: tuple[str, ...] = ("skip", "catch-up")
"""What a real-time loop does after a cycle overruns the next deadline."""

ENDED_COMPLETED = "completed"
"""The run served its last sample (also when late samples were skipped on the way)."""
ENDED_TRIPPED = "tripped"
"""An interlock stopped the run, valves centred: ``tripped: <interlock>``."""
ENDED_RIG_FAULT = "rig fault"
"""The back-end was lost or reported a fault, valves centred: ``rig fault: <reason>``."""
ENDED_LOG_FAILURE = "log failure"
"""The log could not be written, valves centred: ``log failure: <file>: <error>``."""
ENDED_INTERRUPTED = "interrupted"
"""SIGINT, SIGTERM or SIGHUP stopped the run, valves centred."""
ENDED_DIVERGED = "diverged"
"""A simulation left the plant's valid range: ``diverged: <reason>``."""
ENDED_ERROR = "error"
"""An unexpected exception ended the run: ``error: <exception>``."""

ENDINGS: tuple[str, ...] = (
    ENDED_COMPLETED, ENDED_TRIPPED, ENDED_RIG_FAULT, ENDED_LOG_FAILURE, ENDED_INTERRUPTED,
    ENDED_DIVERGED, ENDED_ERROR,
)  # fmt: skip
"""How a run ends: the first words of a manifest's ``ended`` (and ``status``), before an
optional ``: <detail>``."""

OK_ENDINGS: tuple[str, ...] = (ENDED_COMPLETED, "ok")
"""Endings of a run that reached its end ('ok': a simulation's status in manifests)."""


def ending_of(status: str) -> str:
    """The member of :data:`ENDINGS` that ``status`` names, or ``'unknown'``.

    ``'tripped: force_limit'`` is ``'tripped'``; ``'ok'`` (a simulation's status) is
    ``'completed'``; ``'running'`` and anything else is ``'unknown'``.
    """
    if status == "ok":
        return ENDED_COMPLETED
    head = status.split(":", 1)[0]
    return head if head in ENDINGS else "unknown"
