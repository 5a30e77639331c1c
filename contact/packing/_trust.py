r"""Trust-region Newton minimisation of the Hertz elastic energy of a packing (Ch. 1.2).

For the Hertz law the force balance of a load step is the stationarity of the elastic energy

.. math:: U(\mathbf{x}) = \sum_c \tfrac25\,P_1(\gamma_c)\,\gamma_c,
          \qquad \nabla U = -\mathbf{r},\qquad \nabla^2 U = \mathbf{H} = -\frac{\partial
          \mathbf{r}}{\partial \mathbf{x}}

(Eqs 1.1-1.2: :math:`\mathrm dU/\mathrm d\gamma = P_1`).  The consistent Hessian of every
contact is :math:`k_n\,\mathbf{n}\otimes\mathbf{n} - (P/d)(\mathbf{I} - \mathbf{n}\otimes
\mathbf{n})` on its pair block (normal stiffness :math:`k_n = 2E^*a` and the geometric term of
the turning normal); the geometric term is negative under compression, so :math:`\mathbf{H}` is
indefinite near jamming.  Each iteration minimises the quadratic model
:math:`m(\mathbf{p}) = \mathbf{g}\cdot\mathbf{p} + \tfrac12\mathbf{p}\cdot\mathbf{H}\mathbf{p}`
in the trust region :math:`\|\mathbf{p}\|_\mathbf{M} \le \Delta` by the Steihaug-Toint
conjugate-gradient method (Steihaug 1983; Conn, Gould & Toint 2000, Alg. 7.5.1), which follows
negative curvature to the boundary.  The preconditioner :math:`\mathbf{M}` is the positive
semi-definite stiffness with the geometric term of the pairs taken with the opposite sign,
:math:`k_n\,\mathbf{n}\otimes\mathbf{n} + (P/d)(\mathbf{I} - \mathbf{n}\otimes\mathbf{n})`
(plus a small shift), so the spectrum of :math:`\mathbf{M}^{-1}\mathbf{H}` lies in
:math:`[-1, 1]`, clustered at 1 for the stiff normal directions; CG then needs few iterations
and the trust-region norm weighs the floppy tangential directions by their geometric
stiffness.  Near the solution the step is the Newton step and convergence is quadratic.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["steihaug_cg"]

ZERO_CURVATURE = 1e-3
"""Curvature :math:`d^THd` above ``-ZERO_CURVATURE`` :math:`d^TMd` counts as zero (floppy)."""


def _to_boundary(pMp: float, pMd: float, dMd: float, delta: float) -> float:
    """Positive root tau of :math:`\\|p + \\tau d\\|_M = \\Delta`."""
    gap = max(delta * delta - pMp, 0.0)
    return (-pMd + np.sqrt(pMd * pMd + dMd * gap)) / dMd


def steihaug_cg(
    H: sp.spmatrix,
    g: NDArray,
    precondition: Callable[[NDArray], NDArray],
    delta: float,
    *,
    rtol: float,
    maxiter: int,
) -> tuple[NDArray, float, bool, int]:
    r"""Approximate minimiser of the quadratic model in the trust region (Steihaug-Toint CG).

    Parameters
    ----------
    H : (M, M) sparse matrix
        Symmetric Hessian, possibly indefinite.
    g : (M,) ndarray
        Gradient.
    precondition : callable
        :math:`\mathbf{z} = \mathbf{M}^{-1}\mathbf{r}` for a symmetric positive definite
        :math:`\mathbf{M}`; the trust region is measured in its norm.
    delta : float
        Trust-region radius :math:`\Delta` in the :math:`\mathbf{M}`-norm.
    rtol : float
        Stop once the model gradient :math:`\|\mathbf{g} + \mathbf{H}\mathbf{p}\|_2` is below
        ``rtol`` times :math:`\|\mathbf{g}\|_2` (inexact Newton forcing term).
    maxiter : int
        CG iterations at most.

    Returns
    -------
    p : (M,) ndarray
        Step.
    norm_M : float
        :math:`\|\mathbf{p}\|_\mathbf{M}`.
    boundary : bool
        The step ends on the trust-region boundary (negative curvature or a long step).
    iterations : int

    Notes
    -----
    With :math:`\mathbf{z}_k = \mathbf{M}^{-1}\mathbf{r}_k` and directions
    :math:`\mathbf{d}_{k+1} = -\mathbf{z}_{k+1} + \beta_k\mathbf{d}_k`, the norms follow the
    recurrences :math:`\mathbf{p}_{k+1}^T\mathbf{M}\mathbf{d}_{k+1} = \beta_k(\mathbf{p}_k^T
    \mathbf{M}\mathbf{d}_k + \alpha_k\mathbf{d}_k^T\mathbf{M}\mathbf{d}_k)` and
    :math:`\mathbf{d}_{k+1}^T\mathbf{M}\mathbf{d}_{k+1} = \mathbf{r}_{k+1}^T\mathbf{z}_{k+1}
    + \beta_k^2\mathbf{d}_k^T\mathbf{M}\mathbf{d}_k` (Conn, Gould & Toint 2000, Sec. 7.5.1),
    so :math:`\mathbf{M}` itself is never applied.  A direction of zero curvature after the
    first (a floppy mode: :math:`|\mathbf{d}^T\mathbf{H}\mathbf{d}|` below
    :data:`ZERO_CURVATURE` :math:`\mathbf{d}^T\mathbf{M}\mathbf{d}`, where
    :math:`\mathbf{M}` holds only the small shift) ends the iteration inside the region
    rather than running to its boundary.
    """
    p = np.zeros_like(g)
    r = g.copy()
    z = precondition(r)
    rz = float(r @ z)
    d = -z
    pMp, pMd, dMd = 0.0, 0.0, rz
    stop = rtol * float(np.linalg.norm(g))
    if rz <= 0.0 or not np.isfinite(rz):
        return p, 0.0, False, 0
    for it in range(maxiter):
        Hd = H @ d
        dHd = float(d @ Hd)
        if dHd <= 0.0:
            if it > 0 and dHd > -ZERO_CURVATURE * dMd:
                # a floppy mode (no stiffness in H nor M, e.g. a particle sliding along the
                # frictionless die): the gradient has no component to follow there
                return p, float(np.sqrt(max(pMp, 0.0))), False, it + 1
            tau = _to_boundary(pMp, pMd, dMd, delta)
            return p + tau * d, delta, True, it + 1
        alpha = rz / dHd
        pMp_next = pMp + 2.0 * alpha * pMd + alpha * alpha * dMd
        if pMp_next >= delta * delta:
            tau = _to_boundary(pMp, pMd, dMd, delta)
            return p + tau * d, delta, True, it + 1
        p = p + alpha * d
        pMp = pMp_next
        r = r + alpha * Hd
        if float(np.linalg.norm(r)) <= stop:
            return p, float(np.sqrt(pMp)), False, it + 1
        z = precondition(r)
        rz_next = float(r @ z)
        beta = rz_next / rz
        rz = rz_next
        pMd = beta * (pMd + alpha * dMd)
        dMd = rz + beta * beta * dMd
        d = -z + beta * d
    return p, float(np.sqrt(max(pMp, 0.0))), False, maxiter
