"""Exceptions raised by pneutrack.

Every error the package raises on purpose derives from :class:`PneutrackError`; the
CLI turns these into one line on stderr and exit code 2.
"""

from __future__ import annotations

from typing import Any


class PneutrackError(Exception):
    """Base class of every error pneutrack raises on purpose."""


class ParameterError(PneutrackError, ValueError):
    """A rig parameter, rig file or command-line value is missing, mistyped or non-physical."""


class DesignError(PneutrackError, ValueError):
    """A controller cannot be designed or realized from the given parameters."""


class ScenarioError(PneutrackError, ValueError):
    """A scenario is unknown, malformed, or leaves the stroke or the force range."""


class SimulationDiverged(PneutrackError, RuntimeError):
    """The closed-loop simulation produced NaN or left physical bounds.

    Attributes
    ----------
    partial : Any
        The :class:`pneutrack.results.SimResult` up to the last good sample.
    """

    def __init__(self, message: str, partial: Any = None) -> None:
        super().__init__(message)
        self.partial = partial


class RigFault(PneutrackError, RuntimeError):
    """The rig (real, UDP or simulated) reported a fault or an interlock tripped."""
