"""Robustness sweeps: Monte Carlo and design-space studies of a rig and its controllers.

``pneutrack sweep SPEC --out DIR`` draws ``n`` perturbed rigs from a TOML spec
(:mod:`~pneutrack.sweep.spec`), runs every scenario with every controller on each
(:mod:`~pneutrack.sweep.run`), on a local Dask cluster, a Dask scheduler by address, or in
this process (:mod:`~pneutrack.sweep.driver`), writes the rows batch by batch and resumes
(:mod:`~pneutrack.sweep.store`), and summarizes them (:mod:`~pneutrack.sweep.summary`).
``docs/sweeps.md`` has the spec format and what the report shows.
"""

from __future__ import annotations

from pneutrack.sweep.driver import SweepRun, run_sweep
from pneutrack.sweep.spec import SweepSpec, load_spec, parse_spec

__all__ = ["SweepRun", "SweepSpec", "load_spec", "parse_spec", "run_sweep"]
