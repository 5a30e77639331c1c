r"""Least-squares objective of the parameter identification (thesis Eq. 5.41)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import nnls

from mechanics._kernel import uniaxial_stress
from mechanics._parameters import EndochronicParameters
from mechanics.calibration._data import CalibrationTest
from mechanics.calibration._space import ParameterSpace

_EMPTY2 = np.empty((0, 0))
_EMPTY1 = np.empty(0)


def model_strain(strain: np.ndarray, strain_offset: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Model strain :math:`\varepsilon - \epsilon_o` and the mask of the mismatch toe.

    Returns the model stretch :math:`\lambda_3 = 1 - \max(\varepsilon - \epsilon_o, 0)` and
    the boolean mask of points with :math:`\varepsilon \le \epsilon_o`, whose model stress is
    set to zero (Ch. 5.4.2). With :math:`\epsilon_o = 0` the strain is used as it is, so that
    tension (negative strain) is allowed.
    """
    if strain_offset > 0.0:
        toe = strain <= strain_offset
        lam3 = 1.0 - np.where(toe, 0.0, strain - strain_offset)
    else:
        toe = np.zeros(strain.shape, dtype=bool)
        lam3 = 1.0 - strain
    return np.ascontiguousarray(lam3), toe


class Objective:
    r"""Weighted residual vector of Eq. 5.41 over one or several tests.

    Parameters
    ----------
    tests : sequence of CalibrationTest
        Tests fitted jointly, each along its own strain path.
    space : ParameterSpace
        Map from the free vector to the model parameters.
    elastic_start : bool, default False
        Start the internal variables at :math:`\tilde{\mathbf S}_j(0) =
        \mathbf S^e_{\mathrm{iso},j}(\mathbf I)` in place of zero (see
        :func:`mechanics.simulate_uniaxial`).

    Notes
    -----
    With :math:`w_t` the weight of test :math:`t` and :math:`\mathcal N_t` its number of
    points, the residual entries are :math:`r_{tn} = \sqrt{w_t}\,(\sigma_{tn} -
    T^\mathrm{exp}_{tn})` with :math:`\sigma = \lambda_3 S_{33}` the model nominal stress
    on the model strain :math:`\varepsilon - \epsilon_o` (zero in the toe,
    :func:`model_strain`), so that

    .. math:: \mathrm{MSE} = \frac{\sum_t \sum_n r_{tn}^2}{\sum_t w_t \mathcal N_t}
              \quad (5.41)

    equals Eq. 5.41 for unit weights.

    The model stress is linear in the Ogden moduli: it is homogeneous of degree one in
    the elastic :math:`\mu_k` and, branch by branch, in :math:`(\mu_{1j}, \dots, \mu_{Pj})`
    (Eq. 5.31 is linear in :math:`\mathbf S^e_{\mathrm{iso},j}`, and
    :math:`\bar{\mathbb C}_j / 2\mu_j` is invariant), while :math:`z`, :math:`f(z)` and
    :math:`D` do not depend on the moduli. :meth:`separable_residual` uses this
    (variable projection): for given nonlinear parameters the :math:`M + N` modulus scales
    solve a non-negative linear least-squares problem.
    """

    def __init__(
        self,
        tests: Sequence[CalibrationTest],
        space: ParameterSpace,
        elastic_start: bool = False,
    ) -> None:
        self.tests = list(tests)
        self.space = space
        self.elastic_start = bool(elastic_start)
        self.sqrt_weights = [np.sqrt(t.weight) for t in self.tests]
        self.total_weight = float(sum(t.weight * t.strain.size for t in self.tests))
        self.size = int(sum(t.strain.size for t in self.tests))
        self.target = np.concatenate(
            [w * t.stress for w, t in zip(self.sqrt_weights, self.tests, strict=True)]
        )
        self.n_evaluations = 0

    # -- model ---------------------------------------------------------------------------

    def stress(
        self, params: EndochronicParameters, strain_offset: float, test: CalibrationTest
    ) -> np.ndarray:
        """Model nominal stress along a test's strain path, zero in the toe, MPa."""
        lam3, toe = model_strain(test.strain, strain_offset)
        out = np.empty_like(lam3)
        uniaxial_stress(lam3, *params.kernel_arguments(), params.damage, self.elastic_start, out)
        out[toe] = 0.0
        return out

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Weighted residual vector :math:`r` for the free vector ``x`` (all variables)."""
        params, offset = self.space.unpack(x)
        self.n_evaluations += 1
        model = np.concatenate(
            [
                w * self.stress(params, offset, t)
                for w, t in zip(self.sqrt_weights, self.tests, strict=True)
            ]
        )
        return model - self.target

    def mse(self, x: np.ndarray) -> float:
        """Weighted mean squared error of Eq. 5.41, MPa²."""
        r = self.residual(x)
        return float(r @ r) / self.total_weight

    # -- variable projection -------------------------------------------------------------

    def basis(self, x: np.ndarray) -> np.ndarray:
        """Weighted stress columns of unit modulus scales, shape (n, M + N).

        Column k < M: elastic term k with :math:`\\mu_k\\alpha_k/2 = 1`; column M + j:
        branch j with :math:`\\mu^i_j = 1` and the within-branch shares of ``x``.
        """
        space = self.space
        params, offset = space.unpack(x)
        M, N, P = space.M, space.N, space.P
        self.n_evaluations += 1
        alpha = np.array(params.alpha)
        branch_alpha = np.array(params.branch_alpha).reshape(N, P)
        shares = np.array(params.branch_mu).reshape(N, P) * branch_alpha / 2.0
        shares = shares / shares.sum(axis=1, keepdims=True)
        gamma = np.array(params.gamma)
        scalars = (params.c, params.s, params.beta_c, params.beta_s, params.m, params.p)
        columns = np.empty((self.size, M + N))
        row = 0
        for w, test in zip(self.sqrt_weights, self.tests, strict=True):
            lam3, toe = model_strain(test.strain, offset)
            rows = slice(row, row + lam3.size)
            out = np.empty_like(lam3)
            for k in range(M):
                mu = np.zeros(M)
                mu[k] = 2.0 / alpha[k]
                uniaxial_stress(
                    lam3, mu, alpha, _EMPTY2, _EMPTY2, _EMPTY1, *scalars,
                    params.damage, self.elastic_start, out,
                )  # fmt: skip
                out[toe] = 0.0
                columns[rows, k] = w * out
            for j in range(N):
                branch_mu = (2.0 * shares[j] / branch_alpha[j]).reshape(1, P)
                uniaxial_stress(
                    lam3, np.zeros(1), np.ones(1), branch_mu,
                    np.ascontiguousarray(branch_alpha[j].reshape(1, P)), gamma[j : j + 1],
                    *scalars, params.damage, self.elastic_start, out,
                )  # fmt: skip
                out[toe] = 0.0
                columns[rows, M + j] = w * out
            row += lam3.size
        return columns

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x`` with its modulus entries replaced by the non-negative least-squares
        optimum for the other (nonlinear) entries, and the residual there."""
        space = self.space
        x = np.array(x, dtype=float)
        A = self.basis(x)
        scale = np.maximum(np.abs(A).max(axis=0), 1e-300)
        coef, _ = nnls(A / scale, self.target)
        coef = coef / scale
        low, high = space.bounds.modulus
        elastic, branch = space.modulus_slices
        x[elastic] = np.log10(np.clip(coef[: space.M], low, high))
        if space.N:
            params, _ = space.unpack(x)
            G = np.array(params.branch_mu).reshape(space.N, space.P)
            G = G * np.array(params.branch_alpha).reshape(space.N, space.P) / 2.0
            shares = G / G.sum(axis=1, keepdims=True)
            Gnew = np.clip(shares * coef[space.M :, None], low, high)
            x[branch] = np.log10(Gnew).ravel()
            coef = np.concatenate([coef[: space.M], Gnew.sum(axis=1)])
        coef[: space.M] = 10.0 ** x[elastic]
        return x, A @ coef - self.target

    def separable_residual(self, x: np.ndarray) -> np.ndarray:
        """Residual at the projected moduli (the modulus entries of ``x`` are ignored)."""
        return self.project(x)[1]
