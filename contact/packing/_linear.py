r"""Linear solves of the Newton steps: sparse LU for small systems, AMG-preconditioned CG at scale.

The Hertz step matrix :math:`\mathbf{K} + \mu\mathbf{I}` (material stiffness of the contacts,
die-wall geometric stiffness and the floppy-mode shift :math:`\mu`) is symmetric positive
definite.  A sparse LU of a three-dimensional contact network fills in badly (the cost grows
like :math:`N^2` for :math:`N` particles), so above a few thousand unknowns the step is solved
by conjugate gradients preconditioned with smoothed-aggregation algebraic multigrid (``pyamg``;
near-null space: the three rigid translations), whose cost grows like :math:`N`.  The
multigrid hierarchy is kept and reused for later solves, of the same and of later load steps,
until it needs too many CG iterations; the stiffness of a packing changes slowly between
Newton iterations, so most solves reuse it.

Newton's method only needs an inexact step (Eisenstat & Walker 1996): CG stops at a relative
residual ``rtol``; the converged state is set by the force residual alone.
"""

from __future__ import annotations

import numpy as np
import pyamg
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import cg, splu

__all__ = ["LinearSolver"]

DIRECT_MAX = 6000
"""Largest number of unknowns solved by sparse LU."""


AMG_SEED = 0
"""Seed of NumPy's global generator while pyamg builds a hierarchy
(:meth:`LinearSolver._setup`)."""

LU_REBUILD_AFTER = 8
"""CG iterations after which a factorisation used as preconditioner is computed afresh."""


class IterationCount:
    """Callback of a SciPy Krylov solver that counts its iterations in ``n``."""

    def __init__(self):
        self.n = 0

    def __call__(self, _):
        self.n += 1


class LinearSolver:
    """Solver of :math:`\\mathbf{A}\\,\\mathbf{u} = \\mathbf{b}` with a reusable preconditioner.

    Parameters
    ----------
    direct_max : int
        Systems up to this many unknowns, and all non-symmetric ones, use sparse LU.
    rtol : float
        Relative residual at which CG stops.
    rebuild_after : int
        A CG solve that needs more iterations rebuilds the multigrid hierarchy next time.

    Attributes
    ----------
    cg_iterations : list of int
        CG iterations of every iterative solve (for diagnostics).
    setups : int
        Multigrid hierarchies built.
    """

    def __init__(self, direct_max: int = DIRECT_MAX, rtol: float = 1e-3, rebuild_after: int = 40):
        self.direct_max = direct_max
        self.rtol = rtol
        self.rebuild_after = rebuild_after
        self.hierarchy = None
        self.factor = None
        self.stale = True
        self.cg_iterations: list[int] = []
        self.setups = 0

    def solve(self, A: sp.spmatrix, b: NDArray, symmetric: bool) -> NDArray | None:
        """Solve ``A u = b``; ``None`` if the solve fails (singular matrix, no convergence).

        Parameters
        ----------
        A : (M, M) sparse matrix
            Symmetric positive definite if ``symmetric``.
        b : (M,) ndarray
        symmetric : bool
            Allow CG with algebraic multigrid.
        """
        if not symmetric or A.shape[0] <= self.direct_max:
            try:
                u = splu(A.tocsc()).solve(b)
            except RuntimeError:
                return None
            return u if np.all(np.isfinite(u)) else None
        A = A.tocsr()
        count = IterationCount()
        for _attempt in range(2):
            if self.stale or self.hierarchy is None or self.hierarchy.levels[0].A.shape != A.shape:
                self._setup(A)
            count.n = 0
            u, info = cg(
                A,
                b,
                rtol=self.rtol,
                maxiter=400,
                M=self.hierarchy.aspreconditioner(cycle="V"),
                callback=count,
            )
            self.cg_iterations.append(count.n)
            self.stale = count.n > self.rebuild_after
            if info == 0 and np.all(np.isfinite(u)):
                return u
            self.stale = True
        return None

    def preconditioner(self, M: sp.spmatrix):
        """Callable :math:`\\mathbf{r} \\mapsto \\mathbf{M}^{-1}\\mathbf{r}` of an SPD matrix.

        Sparse LU up to ``direct_max`` unknowns (exact when fresh), otherwise one V-cycle of
        the smoothed-aggregation hierarchy; either is kept for later calls until :meth:`report`
        marks it stale (the stiffness changes little between Newton iterations, and fresh
        factorisations at every one dominated the cost of a nonlocal step).  ``None`` if the
        factorisation fails.
        """
        if M.shape[0] <= self.direct_max:
            if self.stale or self.factor is None or self.factor.shape != M.shape:
                try:
                    self.factor = splu(M.tocsc())
                except RuntimeError:
                    return None
                self.stale = False
            return self.factor.solve
        M = M.tocsr()
        if self.stale or self.hierarchy is None or self.hierarchy.levels[0].A.shape != M.shape:
            self._setup(M)
        return self.hierarchy.aspreconditioner(cycle="V").matvec

    def report(self, iterations: int) -> None:
        """Record the Krylov iterations of a preconditioned solve; too many rebuild the
        preconditioner (more than ``rebuild_after`` for multigrid, :data:`LU_REBUILD_AFTER` for
        a factorisation, whose fresh solves take one or two)."""
        self.cg_iterations.append(int(iterations))
        limit = LU_REBUILD_AFTER if self.hierarchy is None else self.rebuild_after
        self.stale = self.stale or iterations > limit

    def _setup(self, A: sp.csr_matrix) -> None:
        """Build the multigrid hierarchy of ``A``, the same for the same matrix.

        pyamg estimates the spectral radius that weights the prolongation smoother from a
        random start vector of NumPy's global generator, so that the hierarchy, and with it
        every later Newton iterate, differed from run to run (and the packings parted from
        there).  The generator is seeded for the set-up and then restored.
        """
        n = A.shape[0]
        B = np.zeros((n, 3))
        for a in range(3):
            B[a::3, a] = 1.0
        # the legacy global generator is the one pyamg draws from
        state = np.random.get_state()  # noqa: NPY002
        np.random.seed(AMG_SEED)  # noqa: NPY002
        try:
            self.hierarchy = pyamg.smoothed_aggregation_solver(
                A.tobsr(blocksize=(3, 3)), B=B, symmetry="hermitian", max_coarse=300
            )
        finally:
            np.random.set_state(state)  # noqa: NPY002
        self.setups += 1
        self.stale = False
