"""pneutrack: simultaneous position and force tracking with two pneumatic cylinders.

Importing the package loads numpy only; matplotlib, numba kernels and python-control
are imported by the modules that need them. On first import after the kernel sources
change, stale numba cache files are removed (:mod:`pneutrack._jitcache`).
"""

from pneutrack._jitcache import ensure_fresh as _ensure_fresh
from pneutrack.errors import (
    DesignError,
    ParameterError,
    PneutrackError,
    RigFault,
    ScenarioError,
    SimulationDiverged,
)
from pneutrack.params import RigParams, load_rig

__version__ = "0.1.0"

_ensure_fresh()

__all__ = [
    "DesignError",
    "ParameterError",
    "PneutrackError",
    "RigParams",
    "RigFault",
    "ScenarioError",
    "SimulationDiverged",
    "__version__",
    "load_rig",
]
