"""pneutrack: simultaneous position and force tracking with two pneumatic cylinders.

Importing the package loads numpy only; matplotlib, numba kernels and python-control
are imported by the modules that need them.
"""

from pneutrack.errors import (
    DesignError,
    ParameterError,
    PneutrackError,
    RigFault,
    ScenarioError,
    SimulationDiverged,
)
from pneutrack.params import Rig, load_rig

__version__ = "0.1.0"

__all__ = [
    "DesignError",
    "ParameterError",
    "PneutrackError",
    "Rig",
    "RigFault",
    "ScenarioError",
    "SimulationDiverged",
    "__version__",
    "load_rig",
]
