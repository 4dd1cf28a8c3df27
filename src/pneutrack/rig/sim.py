"""The ``sim`` back-end: :class:`pneutrack.rig.virtual.VirtualRig` in-process, at count level.

Time on the virtual rig is the sample index: ``write`` advances the plant by one Ts with
the new D/A counts held (zero-order hold). When the loop skips samples (an overrun under
the 'skip' policy), ``read(k)`` first advances the plant over the skipped samples with
the last command held, as a real valve holds its last input. Pacing in real time or
running as fast as possible is the clock's business (:mod:`pneutrack.rig.clock`), not
the back-end's.

The safe state centres the command that the rig holds; the plant does not move in time
until the next write, and every later step (catch-up included) uses the centre command.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pneutrack.errors import RigFault
from pneutrack.plant import Plant
from pneutrack.rig.interface import RigBackend
from pneutrack.rig.virtual import VirtualRig
from pneutrack.sensors import Calibration

__all__ = ["SimBackend"]


class SimBackend(RigBackend):
    """The virtual rig as a rig back-end.

    Parameters
    ----------
    plant : Plant
        Usually ``make_plant(rig, 'rig')``; starts at its equilibrium.
    seed : int
        Sensor-noise seed (the same sequence as :func:`pneutrack.sim.simulate`).
    n_samples : int
        Samples the rig can run (length of its pre-drawn noise).
    """

    name = "sim"
    has_truth = True

    def __init__(self, plant: Plant, seed: int = 0, n_samples: int = 600_000) -> None:
        super().__init__(Calibration.from_rig(plant.rig))
        self.vrig = VirtualRig(plant, seed=seed, n_samples=n_samples)
        self.seed = seed
        c = self.calibration.centre_counts
        self._held: tuple[int, int] = (c, c)
        self.catch_up_samples = 0

    def _on_configure(self) -> None:
        # Warm up (the first plant step loads or compiles numba code), then start at rest.
        c = self.calibration.centre_counts
        self.vrig.read()
        self.vrig.true_outputs()
        self.vrig.write((c, c))
        self.vrig.reset()

    def _read_counts(self, k: int) -> tuple[float, float]:
        gap = k - self.vrig.k
        if gap < 0:
            raise RigFault(f"read of sample {k} after sample {self.vrig.k}: time runs forward only")
        for _ in range(gap):  # skipped samples: the valves hold the last command
            self.vrig.write(self._held)
            self.catch_up_samples += 1
        cF, cx = self.vrig.read()
        return float(cF), float(cx)

    def _write_counts(self, ca: int, cb: int) -> None:
        self._held = (ca, cb)
        self.vrig.write(self._held)

    def _write_safe(self, c: int) -> None:
        # Centre what the valves hold; do not advance the plant (time is the loop's).
        self._held = (c, c)

    @property
    def held_counts(self) -> tuple[int, int]:
        """The D/A counts the virtual valves hold now."""
        return self._held

    def truth(self, out: NDArray[np.float64]) -> None:
        """True F, x and the four chamber pressures now [N, m, Pa]."""
        F, x = self.vrig.true_outputs()
        out[0] = F
        out[1] = x
        out[2:6] = self.vrig.X[2:6]

    def counters(self) -> dict[str, int]:
        return {"catch_up_samples": self.catch_up_samples, "rig_samples": self.vrig.k}
