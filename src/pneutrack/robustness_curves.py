"""The loops of :mod:`pneutrack.robustness` over frequency, for the Bode and singular-value figures.

With the plant P (inputs u_a, u_b; outputs F, x) and the controller's feedback part
``K = -C_y`` (``u = -K y``), broken at the plant input::

    S_in(jw) = (I + K P)^-1,   T_in = I - S_in,   l_i = 1 / S_in,ii - 1

``l_i`` is channel i's loop gain with the other loop closed: its Bode plot is where the
loop-at-a-time disk margin at u_i comes from (``alpha_i = 1 / max |S_ii - 1/2|``), and the
singular values of S_in and T_in bound what every simultaneous perturbation does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pneutrack._types import Array
from pneutrack.design import Design, assemble, check_name
from pneutrack.errors import ParameterError
from pneutrack.lti import LoopResponse
from pneutrack.robustness import feedback_part, frequency_matrix, plant_model

__all__ = ["loop_response", "loop_responses", "DEFAULT_OMEGA"]

#: Frequencies of the figures [rad/s]: 0.1 to 1e4, 60 points per decade.
DEFAULT_OMEGA = np.logspace(-1, 4, 301)


def loop_response(
    d: Design, name: str, plant: str = "H", omega: Array = DEFAULT_OMEGA
) -> LoopResponse:
    """:class:`~pneutrack.lti.LoopResponse` of controller ``name`` on ``plant`` ('H', 'rig').

    Raises
    ------
    DesignError
        Unknown name or plant; a closed-loop pole exactly at one of the frequencies.
    ParameterError
        ``plant='rig'`` and the virtual rig has no equilibrium.
    """
    check_name(name)
    w = np.asarray(omega, dtype=np.float64)
    P = plant_model(d, plant)
    K = feedback_part(assemble(d, name), 2)
    s = np.asarray(1j * w, dtype=np.complex128)
    Pj, Kj = frequency_matrix(P, s), frequency_matrix(K, s)
    eye = np.eye(2)[None]
    S = np.linalg.inv(eye + Kj @ Pj)
    T = eye - S
    diag = np.diagonal(S, axis1=1, axis2=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        loop = 1.0 / diag - 1.0
    return LoopResponse(
        controller=name,
        plant=plant,
        omega=w,
        loop=np.asarray(loop, dtype=np.complex128),
        sigma_S=np.asarray(np.linalg.svd(S, compute_uv=False), dtype=np.float64),
        sigma_T=np.asarray(np.linalg.svd(T, compute_uv=False), dtype=np.float64),
    )


def loop_responses(d: Design, controllers: Sequence[str]) -> list[LoopResponse]:
    """:func:`loop_response` of each controller with H(s) and, if the virtual rig has an
    operating point, with its linearization (otherwise the robustness section says why)."""
    out: list[LoopResponse] = []
    for name in controllers:
        out.append(loop_response(d, name, "H"))
        try:
            out.append(loop_response(d, name, "rig"))
        except ParameterError:
            pass
    return out
