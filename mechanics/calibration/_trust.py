r"""How far to trust a calibration: standard errors, correlations, per-test metrics."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from mechanics.calibration._blas import single_threaded_blas
from mechanics.calibration._data import CalibrationTest
from mechanics.calibration._objective import Objective
from mechanics.calibration._space import ParameterSpace

#: A parameter is flagged as not identifiable above this relative standard error ...
RELATIVE_ERROR_LIMIT = 1.0
#: ... and a pair as indistinguishable above this absolute correlation.
CORRELATION_LIMIT = 0.99


def finite_difference_jacobian(
    function: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    step: float = 1e-6,
) -> np.ndarray:
    r"""Central-difference Jacobian :math:`\partial f_i/\partial x_j`, one-sided at a bound.

    The step is :math:`h_j = \mathrm{step} \cdot \max(1, |x_j|)`.
    """
    x = np.asarray(x, dtype=float)
    f0 = np.asarray(function(x))
    jac = np.empty((f0.size, x.size))
    for j in range(x.size):
        h = step * max(1.0, abs(x[j]))
        up, down = x.copy(), x.copy()
        up[j] = min(x[j] + h, high[j])
        down[j] = max(x[j] - h, low[j])
        jac[:, j] = (np.asarray(function(up)) - np.asarray(function(down))) / (up[j] - down[j])
    return jac


def derived_names(space: ParameterSpace) -> list[str]:
    """Names of the derived quantities of Table 6.1 reported with their errors."""
    names = ["mu_e", *(f"mu_i_{j + 1}" for j in range(space.N)), "mu_total"]
    if space.N:
        names.append("c_over_s")
    return names


def quantities(space: ParameterSpace, x: np.ndarray) -> np.ndarray:
    r"""Model parameters (:attr:`ParameterSpace.model_names`) followed by the derived
    quantities :math:`\mu^e` (5.12), :math:`\mu^i_j` (5.24), :math:`\mu` (Ch. 6.2.1) and
    :math:`c/s` for a free vector."""
    params, _ = space.unpack(x)
    derived = [params.ground_state_modulus, *params.branch_moduli, params.total_stiffness]
    if space.N:
        derived.append(params.stabilized_saturation)
    return np.concatenate([space.model_vector(x), derived])


def covariance(
    objective: Objective, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    r"""Covariance of the free vector from the Jacobian at the optimum.

    Notes
    -----
    With :math:`J = U S V^T` the Jacobian of the weighted residual and
    :math:`\hat\sigma^2 = r^T r/(\mathcal N - d)`,

    .. math:: \mathrm{Cov}(x) = \hat\sigma^2 (J^T J)^{-1} = \hat\sigma^2\, V S^{-2} V^T

    Singular values below :math:`10^{-12} S_\max` are raised to that floor, so that a
    direction the data do not constrain shows as a huge standard error rather than a
    failure. Returns the covariance, the Jacobian, :math:`\hat\sigma^2` and the singular
    values.
    """
    space = objective.space
    low, high = space.free_bounds()
    jac = finite_difference_jacobian(objective.residual, x, low, high)
    r = objective.residual(x)
    dof = max(r.size - x.size, 1)
    sigma2 = float(r @ r) / dof
    with single_threaded_blas():
        _, singular, vt = np.linalg.svd(jac, full_matrices=False)
    floor = max(singular.max(initial=0.0) * 1e-12, 1e-300)
    inverse = 1.0 / np.maximum(singular, floor) ** 2
    cov = sigma2 * (vt.T * inverse) @ vt
    return cov, jac, sigma2, singular


def propagate(
    space: ParameterSpace, x: np.ndarray, cov_free: np.ndarray
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Delta-method covariance of :func:`quantities`; returns names, values, covariance."""
    low, high = space.free_bounds()
    values = quantities(space, x)
    T = finite_difference_jacobian(lambda v: quantities(space, v), x, low, high, step=1e-7)
    return space.model_names + derived_names(space), values, T @ cov_free @ T.T


def parameter_statistics(
    space: ParameterSpace, x: np.ndarray, cov_free: np.ndarray
) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """Standard errors and the correlation matrix of the model parameters at ``x``.

    Returns the names and values of :func:`quantities`, their standard errors, and the
    correlation matrix of the model parameters (``space.model_names``; a parameter with
    no spread correlates 0 with the others, 1 with itself).
    """
    names, values, cov = propagate(space, x, cov_free)
    stderr = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    n_model = len(space.model_names)
    std = stderr[:n_model]
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov[:n_model, :n_model] / np.outer(std, std)
    corr = np.clip(np.nan_to_num(corr, nan=0.0), -1.0, 1.0)
    np.fill_diagonal(corr, 1.0)
    return names, values, stderr, corr


def identifiability_warnings(
    names: Sequence[str],
    values: np.ndarray,
    stderr: np.ndarray,
    correlation: np.ndarray,
    at_bound: Sequence[str],
) -> list[str]:
    """Human-readable warnings for parameters the data cannot identify."""
    messages = []
    for name, value, error in zip(names, values, stderr, strict=True):
        if not np.isfinite(error) or error > RELATIVE_ERROR_LIMIT * abs(value):
            messages.append(
                f"{name} = {value:.4g} is not identified by the data "
                f"(standard error {error:.3g}, above {RELATIVE_ERROR_LIMIT:.0%} of the value)"
            )
    n = len(names)
    for a in range(n):
        for b in range(a + 1, n):
            if abs(correlation[a, b]) > CORRELATION_LIMIT:
                messages.append(
                    f"{names[a]} and {names[b]} are not separately identified "
                    f"(correlation {correlation[a, b]:+.4f})"
                )
    for name in at_bound:
        messages.append(f"{name} ends at a bound; its standard error is not meaningful")
    return messages


def per_test_metrics(objective: Objective, x: np.ndarray) -> pd.DataFrame:
    r"""Per-test RMSE (MPa) and coefficient of determination :math:`R^2`.

    :math:`R^2 = 1 - \sum (T - \sigma)^2 / \sum (T - \bar T)^2` per test, unweighted.
    """
    params, offset = objective.space.unpack(x)
    rows = []
    tests: list[CalibrationTest] = objective.tests
    for test in tests:
        model = objective.stress(params, offset, test)
        error = model - test.stress
        total = float(np.sum((test.stress - test.stress.mean()) ** 2))
        rows.append(
            {
                "test": test.name,
                "kind": test.kind,
                "n_points": test.strain.size,
                "weight": test.weight,
                "rmse_MPa": float(np.sqrt(np.mean(error**2))),
                "r2": 1.0 - float(error @ error) / total if total > 0 else float("nan"),
                "max_stress_MPa": float(test.stress.max()),
                "model_max_stress_MPa": float(model.max()),
            }
        )
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class Uncertainty:
    """The uncertainty stage of :func:`mechanics.calibrate` at the optimum.

    Attributes
    ----------
    names : list of str
        The model parameters and the derived quantities (:func:`quantities`).
    stderr : (len(names),) ndarray
        Their standard errors.
    correlation : (n_model, n_model) ndarray
        Correlation matrix of the model parameters.
    warnings : list of str
        Parameters the data do not identify (:func:`identifiability_warnings`).
    evaluations : int
        Model evaluations of the stage (the Jacobian's).
    """

    names: list[str]
    stderr: np.ndarray
    correlation: np.ndarray
    warnings: list[str]
    evaluations: int


def uncertainty(objective: Objective, x: np.ndarray) -> Uncertainty:
    """Covariance from the Jacobian at the optimum ``x``, propagated to the model parameters.

    A free variable within 1e-6 of the width of its bounds from a bound is reported as
    ending at the bound, except the moduli and the ``|alpha|`` (their bounds are wide
    and not physical limits).
    """
    space = objective.space
    cov_free, _, _, _ = covariance(objective, x)
    evaluations = 2 * space.size + 1
    names, values, stderr_all, corr = parameter_statistics(space, x, cov_free)
    n_model = len(space.model_names)
    std = stderr_all[:n_model]
    low, high = space.free_bounds()
    span = high - low
    at_bound = [
        name
        for name, value, lo, hi, width in zip(space.free_names, x, low, high, span, strict=True)
        if not name.startswith(("a", "lg_G"))
        and (value - lo < 1e-6 * width or hi - value < 1e-6 * width)
    ]
    messages = identifiability_warnings(space.model_names, values[:n_model], std, corr, at_bound)
    return Uncertainty(names, stderr_all, corr, messages, evaluations)
