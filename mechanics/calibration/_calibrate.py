"""``mechanics.calibrate``: constrained multi-start least squares of Eq. 5.41."""

from __future__ import annotations

import hashlib
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from mechanics._errors import MechanicsError
from mechanics.calibration._data import CalibrationTest, as_test
from mechanics.calibration._objective import Objective
from mechanics.calibration._result import CalibrationResult
from mechanics.calibration._space import CalibrationBounds, ParameterSpace
from mechanics.calibration._strategy import (
    LocalFit,
    executor,
    global_evolution,
    local_fit,
    multi_start,
    resolve_workers,
)
from mechanics.calibration._trust import (
    covariance,
    identifiability_warnings,
    parameter_statistics,
    per_test_metrics,
)


class IdentifiabilityWarning(UserWarning):
    """The data do not identify some calibrated parameters (see ``result.warnings``)."""


def _refine_task(task: tuple[Objective, np.ndarray, int, float]) -> LocalFit:
    objective, x0, max_nfev, tolerance = task
    return local_fit(
        objective,
        x0,
        start=-1,
        max_nfev=max_nfev,
        tolerance=tolerance,
        project=False,
        expressions=True,
    )


def calibrate(
    tests: Sequence[CalibrationTest | tuple[ArrayLike, ArrayLike]],
    *,
    n_ogden: int = 1,
    n_branches: int = 3,
    n_branch_terms: int = 1,
    fit_offset: bool = True,
    damage: bool = True,
    seed: int = 0,
    strain_offset: float = 0.0,
    bounds: CalibrationBounds | Mapping[str, Sequence[float]] | None = None,
    alpha_signs: Sequence[int] | None = None,
    branch_alpha_signs: Sequence[Sequence[int]] | None = None,
    strategy: Literal["multistart", "evolution"] = "multistart",
    n_starts: int = 32,
    max_nfev: int = 1500,
    separable: bool = True,
    tolerance: float = 1e-8,
    n_agree: int = 0,
    agree_rtol: float = 0.01,
    batch_size: int = 8,
    strain_step: float | None = None,
    n_refine: int = 2,
    refine_nfev: int = 2000,
    evolution_iterations: int = 200,
    evolution_population: int = 15,
    workers: int | None = None,
    progress: bool = False,
    initial_internal_stress: Literal["zero", "elastic"] = "zero",
    provenance: Mapping[str, Any] | None = None,
    warn: bool = True,
) -> CalibrationResult:
    r"""Calibrate the endochronic-damage model to uniaxial tests (thesis Eq. 5.41).

    Minimises the (weighted) mean squared error between measured nominal stress and model
    stress over one or several tests fitted jointly, each along its own strain path,
    under the constraints of Eq. 5.41, which hold by reparametrisation
    (:class:`ParameterSpace`): no penalties.

    Parameters
    ----------
    tests : sequence of CalibrationTest or (strain, stress) pairs
        Measured nominal strain (compression positive, offset not removed) and stress
        (MPa) of each test, e.g. a cyclic and a monotonic test (Ch. 6.2).
    n_ogden, n_branches, n_branch_terms : int, default 1, 3, 1
        M Ogden terms, N endochronic branches, P terms per branch. ``n_branches=0`` with
        ``damage=False`` fits a pure Ogden material (tension: negative strains).
    fit_offset : bool, default True
        Fit the machine–specimen mismatch offset :math:`\epsilon_o` (model strain =
        :math:`\varepsilon - \epsilon_o`, stress 0 below :math:`\epsilon_o`); otherwise
        it is fixed at ``strain_offset``.
    damage : bool, default True
        Include the isotropic damage of Eq. 5.13 (and fit :math:`m, p`).
    seed : int, default 0
        Seed of the space-filling starts (or of the differential evolution); the result
        depends on it and on nothing else (not on ``workers``).
    strain_offset : float, default 0.0
        :math:`\epsilon_o` when ``fit_offset`` is false.
    bounds : CalibrationBounds or dict, optional
        Bounds (defaults: :class:`CalibrationBounds`).
    alpha_signs, branch_alpha_signs : optional
        Sign of each :math:`\alpha_k` (length M) and :math:`\alpha_{ij}` (N × P); default +1.
    strategy : {"multistart", "evolution"}, default "multistart"
        ``"multistart"``: trust-region reflective least squares (lmfit ``least_squares``)
        from ``n_starts`` Latin-hypercube starts. ``"evolution"``: differential evolution
        over the bounds, then the refinement.
    n_starts : int, default 32
        Number of starts (multi-start).
    max_nfev : int, default 1500
        Cap of objective evaluations per start (Jacobian columns included).
    separable : bool, default True
        In the multi-start stage, fit only the nonlinear variables and project the
        moduli out at each evaluation (variable projection, :class:`Objective`); one such
        evaluation integrates the model once per modulus scale (M + N times).
    tolerance : float, default 1e-8
        ``ftol = xtol = gtol`` of each local run.
    n_agree, agree_rtol : int, float, default 0, 0.01
        Stopping rule: stop after the batch in which ``n_agree`` starts reached an RMSE
        within ``1 + agree_rtol`` of the best (0: run all starts). ``agree_rtol`` also
        defines the best basin of :attr:`CalibrationResult.agreement`.
    batch_size : int, default 8
        Starts per batch of the stopping rule (fixed, for reproducibility).
    strain_step : float, optional
        Decimate the tests to about this strain spacing for the global stage
        (:func:`decimate`); the best ``n_refine`` local optima are then refined on the
        full tests. ``None``: fit the full tests (thorough, slower).
    n_refine, refine_nfev : int, default 2, 2000
        Optima refined on the full tests (only with ``strain_step`` or the evolution) and
        their evaluation cap.
    evolution_iterations, evolution_population : int, default 200, 15
        Generations and population factor of the differential evolution.
    workers : int, optional
        Worker processes (default: every available core).
    progress : bool, default False
        Show a tqdm progress bar.
    initial_internal_stress : {"zero", "elastic"}, default "zero"
        Start of the internal variables (see :func:`mechanics.simulate_uniaxial`).
    provenance : dict, optional
        Added to the result's provenance record.
    warn : bool, default True
        Emit an :class:`IdentifiabilityWarning` when some parameters are not identified.

    Returns
    -------
    CalibrationResult

    Notes
    -----
    .. math:: \min_{\mathbf v, \epsilon_o} \frac{1}{\sum_t w_t\mathcal N_t} \sum_t w_t
              \sum_{n=1}^{\mathcal N_t} \left[T_{tn}^\mathrm{exp} - \lambda_{3,tn}
              S_{33,tn}\right]^2 \quad (5.41)

    subject to :math:`\mu_k\alpha_k > 0`, :math:`\mu_{ij}\alpha_{ij} > 0`, :math:`s \le c`
    and :math:`\mathbf v \in [\mathbf v^\min, \mathbf v^\max]`. Eq. 5.41 writes
    :math:`\le 0` for the Ogden products; a zero product is a missing term, so the strict
    form of Eq. 5.11 is kept. The thesis solves one local problem with fmincon; here every
    start's moduli are first set to their non-negative least-squares optimum (the stress
    is linear in them, :class:`Objective`) and then all variables are fitted, which makes
    random starts in wide bounds useful.
    """
    began = time.perf_counter()
    tests = [as_test(test, i) for i, test in enumerate(tests)]
    if not tests:
        raise MechanicsError("tests: expected at least one test")
    if isinstance(bounds, Mapping):
        bounds = CalibrationBounds.from_dict(bounds)
    space = ParameterSpace(
        M=n_ogden,
        N=n_branches,
        P=n_branch_terms,
        damage=damage,
        fit_offset=fit_offset,
        strain_offset=strain_offset,
        alpha_signs=tuple(alpha_signs or ()),
        branch_alpha_signs=tuple(tuple(row) for row in (branch_alpha_signs or ())),
        bounds=bounds or CalibrationBounds(),
    )
    if strategy not in ("multistart", "evolution"):
        raise MechanicsError(f"strategy: expected 'multistart' or 'evolution', got {strategy!r}")
    for name, value in (("n_starts", n_starts), ("max_nfev", max_nfev),
                        ("batch_size", batch_size), ("refine_nfev", refine_nfev)):  # fmt: skip
        if int(value) != value or value < 1:
            raise MechanicsError(f"{name}: expected a positive integer, got {value}")
    if initial_internal_stress not in ("zero", "elastic"):
        raise MechanicsError(
            f"initial_internal_stress: expected 'zero' or 'elastic', "
            f"got {initial_internal_stress!r}"
        )
    n_workers = resolve_workers(workers)
    elastic = initial_internal_stress == "elastic"
    full = Objective(tests, space, elastic)
    coarse = Objective([t.decimated(strain_step) for t in tests], space, elastic)

    # Global stage on the (possibly decimated) tests.
    rows: list[dict[str, Any]] = []
    evaluations = 0
    if strategy == "multistart":
        fits = multi_start(
            coarse,
            n_starts=int(n_starts),
            seed=seed,
            max_nfev=int(max_nfev),
            tolerance=tolerance,
            batch_size=int(batch_size),
            n_agree=int(n_agree),
            agree_rtol=(1.0 + agree_rtol) ** 2 - 1.0,
            workers=n_workers,
            progress=progress,
            separable=separable,
        )
        evaluations += sum(f.nfev + 2 for f in fits)  # + projection and final MSE
        candidates = sorted(fits, key=lambda f: (f.mse, f.start))
        rows += [_row(f, "start") for f in fits]
    else:
        x_best, nfev = global_evolution(
            coarse,
            seed=seed,
            max_iterations=int(evolution_iterations),
            population=int(evolution_population),
            workers=n_workers,
            progress=progress,
        )
        evaluations += nfev
        mse = coarse.mse(x_best)
        candidates = [LocalFit(-1, x_best, x_best, mse, nfev, True, "evolution")]
        rows.append(_row(candidates[0], "evolution"))

    # Refinement of the best distinct optima on the full tests.
    refine = strategy == "evolution" or bool(strain_step)
    if refine:
        chosen: list[LocalFit] = []
        for fit in candidates:
            if all(abs(fit.mse - c.mse) > 1e-6 * c.mse for c in chosen):
                chosen.append(fit)
            if len(chosen) == max(int(n_refine), 1):
                break
        tasks = [(full, c.x, int(refine_nfev), tolerance) for c in chosen]
        with executor(full, min(n_workers, len(tasks))) as pool:
            refined = list(pool.map(_refine_task, tasks))
        evaluations += sum(f.nfev + 1 for f in refined)
        rows += [_row(f, "refine") for f in refined]
        best = min(refined, key=lambda f: f.mse)
    else:
        best = candidates[0]
    x = best.x

    # Trust: covariance from the Jacobian at the optimum, propagated to model parameters.
    cov_free, _, _, _ = covariance(full, x)
    evaluations += 2 * space.size + 1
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
    if warn and messages:
        warnings.warn("calibration: " + "; ".join(messages), IdentifiabilityWarning, stacklevel=2)

    params, offset = space.unpack(x)
    starts = pd.DataFrame(rows)
    best_rmse = float(np.sqrt(min(f.mse for f in candidates)))
    starts["in_best_basin"] = (starts["stage"] == "start") & (
        starts["rmse_MPa"] <= best_rmse * (1.0 + agree_rtol)
    )
    settings = {
        "space": space.settings(),
        "strategy": strategy,
        "seed": int(seed),
        "n_starts": int(n_starts),
        "max_nfev": int(max_nfev),
        "separable": bool(separable),
        "tolerance": float(tolerance),
        "n_agree": int(n_agree),
        "agree_rtol": float(agree_rtol),
        "batch_size": int(batch_size),
        "strain_step": strain_step,
        "n_refine": int(n_refine),
        "refine_nfev": int(refine_nfev),
        "evolution_iterations": int(evolution_iterations),
        "evolution_population": int(evolution_population),
        "initial_internal_stress": initial_internal_stress,
    }
    record = {
        "software": "compax.mechanics.calibrate",
        "tests": [_fingerprint(t) for t in tests],
        **dict(provenance or {}),
    }
    return CalibrationResult(
        parameters=params,
        strain_offset=offset,
        rmse=float(np.sqrt(full.mse(x))),
        stderr=dict(zip(names, map(float, stderr_all), strict=True)),
        correlation=pd.DataFrame(corr, index=space.model_names, columns=space.model_names),
        per_test=per_test_metrics(full, x),
        starts=starts,
        warnings=tuple(messages),
        settings=settings,
        provenance=record,
        n_evaluations=int(evaluations),
        free_vector=dict(zip(space.free_names, map(float, x), strict=True)),
        wall_time_s=time.perf_counter() - began,
    )


def _row(fit: LocalFit, stage: str) -> dict[str, Any]:
    return {
        "start": fit.start,
        "stage": stage,
        "rmse_MPa": float(np.sqrt(fit.mse)),
        "nfev": fit.nfev,
        "success": fit.success,
    }


def _fingerprint(test: CalibrationTest) -> dict[str, Any]:
    digest = hashlib.sha256(test.strain.tobytes() + test.stress.tobytes()).hexdigest()
    return {
        "name": test.name,
        "kind": test.kind,
        "n_points": int(test.strain.size),
        "weight": test.weight,
        "sha256": digest,
    }
