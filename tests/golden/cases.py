"""The golden-run cases and how each one is simulated: the one place both users read.

Used by ``tests/golden/regenerate.py`` (which writes the stored files) and by
``tests/test_golden.py`` (which re-runs every stored case and compares). Both go through
:func:`run_case`, so the stored numbers and the checked numbers come from the same code
path, the one ``pneutrack simulate --scenario NAME --controller C --plant P`` takes with
its defaults: the Table 1 rig (``load_rig(None)``), ``build_controller(rig, C)`` (Tustin,
no anti-windup), the builtin scenario checked against the rig and turned into absolute
references by ``Scenario.references(rig)``, and ``simulate(plant, controller, refs,
seed=0)`` with the plant's default sensors (12-bit noisy converters and one-sample delay
on the rig, ideal sensors and no delay on the paper plant).

A case is stored as ``tests/golden/<scenario>__<controller>.npz`` (rig plant) or
``<scenario>__<controller>__paper.npz`` (paper plant); see :meth:`Run.record` for the
arrays in each file.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from pneutrack.discrete import StateSpaceController
    from pneutrack.params import RigParams
    from pneutrack.plant import Plant
    from pneutrack.results import SimResult

GOLDEN_DIR = Path(__file__).resolve().parent
"""Where the golden files live (this file's directory)."""

README = GOLDEN_DIR / "README.json"
"""Provenance of the stored files (written by regenerate.py)."""

DECIMATION = 10
"""Every DECIMATION-th row (rows 0, 10, 20, ...) of the full-length run is stored."""

SEED = 0
"""Sensor-noise seed: the CLI's default (``--seed 0``)."""

PAPER_SCENARIO = "fig8a"
PAPER_CONTROLLERS = ("proposed", "p")
"""The paper plant (linear-design path, ideal sensors) is frozen on fig8a with these."""


@dataclass(frozen=True)
class Case:
    """One frozen run: a builtin scenario, a controller and a plant ('rig' or 'paper')."""

    scenario: str
    controller: str
    plant: str = "rig"

    @property
    def stem(self) -> str:
        """File name without ``.npz``: ``<scenario>__<controller>[__paper]``."""
        base = f"{self.scenario}__{self.controller}"
        return base if self.plant == "rig" else f"{base}__{self.plant}"

    @property
    def path(self) -> Path:
        return GOLDEN_DIR / f"{self.stem}.npz"

    @property
    def label(self) -> str:
        """``scenario / controller / plant plant``, for messages."""
        return f"{self.scenario} / {self.controller} / {self.plant} plant"


def all_cases() -> list[Case]:
    """Every scenario x every controller on the rig, then the paper-plant cases."""
    from pneutrack._types import CONTROLLERS
    from pneutrack.scenarios import SCENARIOS

    cases = [Case(s, c) for s in SCENARIOS for c in CONTROLLERS]
    cases += [Case(PAPER_SCENARIO, c, "paper") for c in PAPER_CONTROLLERS]
    return cases


@functools.cache
def _rig() -> RigParams:
    from pneutrack.params import load_rig

    return load_rig(None)


@functools.cache
def _plant(name: str) -> Plant:
    # Built once per process, as pneutrack.reproduce does: calibrating the rig costs
    # ~2 s; simulate() copies the equilibrium and never changes the plant.
    from pneutrack.plant import make_plant

    return make_plant(_rig(), name)


@functools.cache
def _controller(name: str) -> StateSpaceController:
    # Built once per process; simulate() resets the controller state before every run.
    from pneutrack.discrete import build_controller

    return build_controller(_rig(), name)


@dataclass(frozen=True)
class Run:
    """The full-length result of a case and how it ended.

    ``status`` is ``'ok'`` or ``'diverged: <message>'``; a diverged run keeps the
    partial result :class:`pneutrack.errors.SimulationDiverged` carries.
    """

    case: Case
    result: SimResult
    status: str

    @property
    def diverged(self) -> bool:
        return self.status != "ok"

    def rms_errors(self) -> tuple[float, float]:
        """RMS of e_f = F_ref - F [N] and e_x = x_ref - x [m] over the whole run."""
        e_f, e_x = self.result.errors()
        return float(np.sqrt(np.mean(e_f**2))), float(np.sqrt(np.mean(e_x**2)))

    def record(self) -> dict[str, NDArray[np.generic]]:
        """The arrays stored in the case's ``.npz`` (no object arrays: loads without pickle).

        channels   (n_channels,) str     column names of ``data`` and ``final_row``
        data       (m, n_channels) f8    rows 0, DECIMATION, 2 DECIMATION, ... of the run
        final_row  (n_channels,) f8      the last row of the full-length run
        n_rows     ()  int               length of the full-length run
        decimation ()  int
        rms_e_f    ()  f8                RMS of F_ref - F over the whole run [N]
        rms_e_x    ()  f8                RMS of x_ref - x over the whole run [m]
        scenario, controller, plant, status  () str
        seed       ()  int
        """
        data = np.asarray(self.result.data, dtype=np.float64)
        rms_f, rms_x = self.rms_errors()
        return {
            "channels": np.array(self.result.channels, dtype=np.str_),
            "data": np.ascontiguousarray(data[::DECIMATION]),
            "final_row": data[-1].copy(),
            "n_rows": np.array(data.shape[0], dtype=np.int64),
            "decimation": np.array(DECIMATION, dtype=np.int64),
            "rms_e_f": np.array(rms_f, dtype=np.float64),
            "rms_e_x": np.array(rms_x, dtype=np.float64),
            "scenario": np.array(self.case.scenario, dtype=np.str_),
            "controller": np.array(self.case.controller, dtype=np.str_),
            "plant": np.array(self.case.plant, dtype=np.str_),
            "status": np.array(self.status, dtype=np.str_),
            "seed": np.array(SEED, dtype=np.int64),
        }


def run_case(case: Case) -> Run:
    """Simulate ``case`` exactly as the CLI's ``simulate`` command would, at seed 0."""
    from pneutrack.errors import SimulationDiverged
    from pneutrack.scenarios import load_scenario
    from pneutrack.sim import simulate

    rig = _rig()
    refs = load_scenario(case.scenario, rig).references(rig)
    try:
        result = simulate(_plant(case.plant), _controller(case.controller), refs, seed=SEED)
        status = "ok"
    except SimulationDiverged as exc:
        result = exc.partial
        status = f"diverged: {exc}"
    return Run(case, result, status)
