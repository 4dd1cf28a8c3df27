"""The packed parameter vector ``pp`` that every compiled plant kernel reads.

The kernels see only arrays and scalars: :func:`pack_parameters` flattens a
:class:`~pneutrack.params.RigParams` (and the rig's valve conductances) into one float64 vector,
and the ``I_*`` constants name its entries (compile-time constants for numba). A few
reciprocals are stored too, because divisions dominate the rig's right-hand side.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from pneutrack.iso6358 import RHO0, T0_ISO, density
from pneutrack.params import RigParams

__all__ = ["PAPER", "RIG", "NX", "NPP", "RHO0", "T0_ISO", "LOAD_CELLS", "pack_parameters"]

Array = NDArray[np.float64]

PAPER = 0
RIG = 1
NX = 10

I_A1, I_A2, I_B, I_FC, I_FS, I_VS, I_M, I_L, I_X0, I_V0 = range(10)
I_KAPPA, I_R, I_T, I_KP0, I_KQA, I_KQB, I_P10, I_P20, I_PS, I_PATM = range(10, 20)
I_BCRIT, I_LAM, I_UMAX, I_DB, I_WN, I_ZETA, I_CA, I_CB, I_CLEAK, I_RHO = range(20, 30)
I_VISCOUS_ONLY = 30
I_INV_PS, I_INV_PATM, I_INV_1MB, I_LAM_SLOPE, I_INV_M, I_INV_VS, I_INV_SPAN = range(31, 38)
I_LOAD_CELL, I_COUPLING_FA = range(38, 40)
#: 1.0: Stribeck friction with breakaway F_s on the paper plant's valves (the fit model of
#: :mod:`pneutrack.identify`); 0.0 for the two plants of :func:`pack_parameters`.
I_STRIBECK = 40
#: Growth of the valve leakage with the opening [1/V]: k_p = k_p0 (1 + pp[I_KP_U] |u|) in
#: Eqs. (7)-(10) of the identification's model; 0.0 (the paper's constant k_p0) otherwise.
I_KP_U = 41
NPP = 42

LOAD_CELLS = ("eq6", "coupling")
"""``[sensors] load_cell`` models; ``pp[I_LOAD_CELL]`` holds the index into this tuple."""


def pack_parameters(
    rig: RigParams, kind: int, C_a: float = 0.0, C_b: float = 0.0, C_leak: float = 0.0
) -> Array:
    """The packed parameters of plant ``kind`` (``PAPER`` or ``RIG``) for ``rig``.

    Parameters
    ----------
    rig : RigParams
        Table 1 and the rig's assumptions.
    kind : int
        ``PAPER`` or ``RIG``; the paper plant's breakaway force is F_c, the rig's F_s.
    C_a, C_b, C_leak : float
        The rig's valve conductances [m^3/(s Pa)] (:mod:`pneutrack.plant.calibration`);
        unused by the paper plant.

    Returns
    -------
    ndarray (NPP,)
        Entry ``pp[I_X]`` holds parameter X in SI units.
    """
    p, s, v, f = rig.paper, rig.supply, rig.valve, rig.friction
    pp = np.zeros(NPP)
    pp[I_A1], pp[I_A2], pp[I_B], pp[I_FC] = p.A1, p.A2, p.B, p.F_c
    pp[I_FS] = f.F_s if kind == RIG else p.F_c
    pp[I_VS], pp[I_M], pp[I_L], pp[I_X0], pp[I_V0] = f.v_s, p.M, p.L, p.x0, p.V0
    pp[I_KAPPA], pp[I_R], pp[I_T], pp[I_KP0] = p.kappa, p.R, p.T_atm, p.k_p0
    pp[I_KQA], pp[I_KQB], pp[I_P10], pp[I_P20] = p.k_qa, p.k_qb, p.P10, p.P20
    pp[I_PS], pp[I_PATM], pp[I_BCRIT], pp[I_LAM] = s.P_s, s.P_atm, v.b, v.laminar_ratio
    pp[I_UMAX], pp[I_DB] = v.u_max, v.dead_band
    pp[I_WN], pp[I_ZETA] = 2.0 * math.pi * v.bandwidth_hz, v.damping
    pp[I_CA], pp[I_CB], pp[I_CLEAK] = C_a, C_b, C_leak
    pp[I_RHO] = density(p.T_atm)
    pp[I_INV_PS], pp[I_INV_PATM] = 1.0 / s.P_s, 1.0 / s.P_atm
    pp[I_INV_1MB] = 1.0 / (1.0 - v.b)
    zl = (v.laminar_ratio - v.b) / (1.0 - v.b)
    pp[I_LAM_SLOPE] = math.sqrt(1.0 - zl * zl) / (1.0 - v.laminar_ratio)
    pp[I_INV_M], pp[I_INV_VS] = 1.0 / p.M, 1.0 / f.v_s
    pp[I_INV_SPAN] = 1.0 / (v.u_max - v.dead_band)
    pp[I_LOAD_CELL] = LOAD_CELLS.index(rig.sensors.load_cell)
    pp[I_COUPLING_FA] = rig.sensors.coupling_friction_a
    return pp
