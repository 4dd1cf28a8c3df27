"""The anti-windup gain of the discrete controller: an observer gain on its feedback states.

The derivation (why L acts on the feedback states only, and why the prefilter's
eigenvalues stay as designed) is the docstring of :mod:`pneutrack.discrete`, which
re-exports both public functions and is where the gain acts
(:class:`~pneutrack.discrete.StateSpaceController`).

References
----------
K. J. Astrom and L. Rundqwist, "Integrator windup and how to avoid it", ACC 1989.
K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Sec. 9.4.
"""

from __future__ import annotations

import numpy as np

from pneutrack._types import Array
from pneutrack.errors import DesignError

__all__ = ["anti_windup_gain", "feedback_subspace"]


def feedback_subspace(A: Array, B_y: Array, rtol: float = 1e-10) -> Array:
    """Orthonormal basis (n, r) of the controllable subspace of ``(A, B_y)``.

    Block Krylov iteration with re-orthogonalization: each new block ``A V_k`` is
    orthogonalized against the basis so far (twice, for round-off) and its directions
    with a norm below ``rtol`` of the largest kept; the iteration stops when no new
    direction appears. The subspace is A-invariant by construction.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    scale = max(float(np.max(np.abs(B_y))), 1e-300)
    basis = np.zeros((n, 0))
    block = B_y / scale
    for _ in range(n):
        for _ in range(2):
            block = block - basis @ (basis.T @ block)
        if block.size == 0:
            break
        U, sv, _ = np.linalg.svd(block, full_matrices=False)
        keep = sv > rtol * max(1.0, float(sv[0]) if sv.size else 0.0)
        if not np.any(keep):
            break
        new = U[:, keep]
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A @ new
    return basis[:, :n]


def _kalman_gain(A: Array, C: Array) -> Array:
    from scipy.linalg import solve_discrete_are

    n = A.shape[0]
    try:
        P = solve_discrete_are(A.T, C.T, np.eye(n), np.eye(C.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(
            f"anti-windup gain: (A, C) of the controller is not detectable ({exc})"
        ) from None
    return np.asarray(A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + np.eye(C.shape[0])))


def anti_windup_gain(A: Array, C: Array, B_y: Array | None = None) -> Array:
    """Observer gain L (n, 2) with ``A - L C`` Schur stable, on the feedback states only.

    ``B_y`` (n, k) are the columns of B for the measured inputs; L then lies in the
    controllable subspace of ``(A, B_y)`` (module docstring). ``None``: every state (the
    steady-state Kalman gain of ``(A, C)``).

    Raises
    ------
    DesignError
        The feedback part is not detectable, or the states outside it (the prefilter)
        are not stable, so no such gain exists.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, C.shape[0]))
    if B_y is None:
        L = _kalman_gain(A, C)
    else:
        V = feedback_subspace(A, B_y)
        if V.shape[1] == 0:
            raise DesignError("anti-windup gain: no controller state is reached from (F, x)")
        L = V @ _kalman_gain(V.T @ A @ V, C @ V)
    rho = max(abs(np.linalg.eigvals(A - L @ C)))
    if not rho < 1.0:
        raise DesignError(f"anti-windup gain leaves A - L C with spectral radius {rho:.6g} >= 1")
    return np.asarray(L, dtype=np.float64)
