"""Global strategies on top of lmfit: multi-start trust-region reflective and
differential evolution, deterministic by seed, parallel over processes; the global-search
and refinement stages of :func:`mechanics.calibrate`."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import lmfit
import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from mechanics._errors import MechanicsError
from mechanics.calibration._blas import single_threaded_blas
from mechanics.calibration._objective import Objective
from mechanics.calibration._options import Refinement, SearchStrategy


@dataclass(frozen=True)
class LocalFit:
    """Outcome of one local least-squares run.

    Attributes
    ----------
    start : int
        Index of the start (-1 for a refinement of the global stage).
    x0, x : (d,) ndarray
        Free vector at the start (after the modulus projection) and at the end.
    mse : float
        Weighted mean squared error of Eq. 5.41 at ``x``, MPa².
    nfev : int
        Model evaluations used, Jacobian columns included.
    success : bool
        Whether the optimiser reported convergence (rather than the evaluation cap).
    message : str
    """

    start: int
    x0: np.ndarray
    x: np.ndarray
    mse: float
    nfev: int
    success: bool
    message: str


def space_filling_starts(objective: Objective, n_starts: int, seed: int) -> np.ndarray:
    """``n_starts`` free vectors from a scrambled Latin hypercube in the bounds.

    The hypercube is optimised for centred discrepancy (``random-cd``) and fully
    determined by ``seed``.
    """
    low, high = objective.space.free_bounds()
    sampler = qmc.LatinHypercube(d=low.size, optimization="random-cd", rng=seed)
    return qmc.scale(sampler.random(n_starts), low, high)


def local_fit(
    objective: Objective,
    x0: np.ndarray,
    *,
    start: int,
    max_nfev: int,
    tolerance: float,
    project: bool = True,
    expressions: bool = False,
    separable: bool = False,
) -> LocalFit:
    r"""Trust-region reflective least squares (lmfit ``least_squares``) from ``x0``.

    The start's moduli are first replaced by their non-negative least-squares optimum
    (:meth:`Objective.project`) when ``project`` is true; then all free variables are
    fitted. With ``expressions`` the lmfit ``Parameters`` also carry the model parameters
    as expression constraints (:meth:`ParameterSpace.parameters`), e.g. for a final run.
    ``tolerance`` is used for ``ftol``, ``xtol`` and ``gtol``; ``max_nfev`` caps the
    model evaluations, finite-difference Jacobian included (lmfit counts every call).
    """
    space = objective.space
    x0 = space.clip(x0)
    if project:
        x0 = space.clip(objective.project(x0)[0])
    if expressions:
        params = space.parameters(x0)
    else:
        params = lmfit.Parameters()
        low, high = space.free_bounds()
        for name, value, lo, hi in zip(space.free_names, x0, low, high, strict=True):
            params.add(name, value=value, min=lo, max=hi)
    names = space.free_names
    elastic, branch = space.modulus_slices
    moduli = set(names[elastic] + names[branch])
    if separable:
        for name in moduli:
            params[name].vary = False

    def residual(p: lmfit.Parameters) -> np.ndarray:
        x = np.array([p[name].value for name in names])
        return objective.separable_residual(x) if separable else objective.residual(x)

    with single_threaded_blas():
        result = lmfit.minimize(
            residual,
            params,
            method="least_squares",
            max_nfev=max_nfev,
            ftol=tolerance,
            xtol=tolerance,
            gtol=tolerance,
            x_scale="jac",
        )
    x = np.array([result.params[name].value for name in names])
    if separable:
        x = space.clip(objective.project(x)[0])
    mse = objective.mse(x)
    return LocalFit(
        start=start,
        x0=x0,
        x=x,
        mse=mse,
        nfev=int(result.nfev),
        success=bool(result.success) and result.nfev < max_nfev,
        message=str(result.message),
    )


# -- parallel execution ---------------------------------------------------------------

_WORKER: dict[str, Objective] = {}


def _initialize(objective: Objective) -> None:
    _WORKER["objective"] = objective


def _run_start(task: tuple[int, np.ndarray, int, float, bool]) -> LocalFit:
    start, x0, max_nfev, tolerance, separable = task
    return local_fit(
        _WORKER["objective"],
        x0,
        start=start,
        max_nfev=max_nfev,
        tolerance=tolerance,
        separable=separable,
    )


def _worker_mse(x: np.ndarray) -> float:
    return _WORKER["objective"].mse(x)


class _SerialExecutor:
    def map(self, fn: Callable, iterable: Sequence) -> Iterator:
        return map(fn, iterable)


@contextmanager
def executor(objective: Objective, workers: int) -> Iterator[Executor | _SerialExecutor]:
    """A process pool of ``workers`` processes holding ``objective`` (serial for 1)."""
    if workers <= 1:
        _initialize(objective)
        try:
            yield _SerialExecutor()
        finally:
            _WORKER.clear()
        return
    with ProcessPoolExecutor(workers, initializer=_initialize, initargs=(objective,)) as pool:
        yield pool


def resolve_workers(workers: int | None) -> int:
    """Number of worker processes: ``None`` means every available core."""
    if workers is None:
        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    if int(workers) != workers or workers < 1:
        raise MechanicsError(f"workers: expected a positive integer or None, got {workers}")
    return int(workers)


def multi_start(
    objective: Objective,
    *,
    n_starts: int,
    seed: int,
    max_nfev: int,
    tolerance: float,
    batch_size: int,
    n_agree: int,
    agree_rtol: float,
    workers: int,
    progress: bool,
    separable: bool = True,
) -> list[LocalFit]:
    r"""Local fits from a space-filling set of starts, in fixed batches, until agreement.

    Stopping rule: the starts run in batches of ``batch_size`` (fixed, so that the
    result does not depend on the number of workers); after each batch the run stops when
    ``n_agree`` starts (``0`` disables the rule) reached an MSE within
    :math:`(1 + \mathrm{agree\_rtol})` of the best MSE so far, or after ``n_starts``.
    With ``separable`` the local runs fit the nonlinear variables only, the moduli being
    projected out at every evaluation (:meth:`Objective.separable_residual`).
    """
    from tqdm.auto import tqdm

    starts = space_filling_starts(objective, n_starts, seed)
    fits: list[LocalFit] = []
    bar = tqdm(total=n_starts, desc="calibration starts", unit="start", disable=not progress)
    with executor(objective, workers) as pool:
        for first in range(0, n_starts, batch_size):
            tasks = [
                (i, starts[i], max_nfev, tolerance, separable)
                for i in range(first, min(first + batch_size, n_starts))
            ]
            for fit in pool.map(_run_start, tasks):
                fits.append(fit)
                bar.update(1)
            best = min(f.mse for f in fits)
            bar.set_postfix(rmse=f"{np.sqrt(best):.4g}")
            if n_agree and sum(f.mse <= best * (1.0 + agree_rtol) for f in fits) >= n_agree:
                break
    bar.close()
    return fits


def global_evolution(
    objective: Objective,
    *,
    seed: int,
    max_iterations: int,
    population: int,
    workers: int,
    progress: bool,
) -> tuple[np.ndarray, int]:
    """Differential evolution (scipy, ``best1bin``, deferred updating) over the bounds.

    Deterministic by ``seed`` for any number of workers (the population is evaluated as
    a whole each generation). Returns the best free vector and the number of model
    evaluations.
    """
    from tqdm.auto import tqdm

    low, high = objective.space.free_bounds()
    bar = tqdm(total=max_iterations, desc="differential evolution", disable=not progress)

    def callback(*_args, **_kwargs) -> None:
        bar.update(1)

    with executor(objective, workers) as pool:
        result = differential_evolution(
            _worker_mse,
            list(zip(low, high, strict=True)),
            maxiter=max_iterations,
            popsize=population,
            rng=seed,
            polish=False,
            init="latinhypercube",
            updating="deferred",
            workers=pool.map,
            callback=callback,
            tol=1e-8,
        )
    bar.close()
    return np.asarray(result.x), int(result.nfev)


# -- stages of a calibration ----------------------------------------------------------


@dataclass(frozen=True)
class StageOutcome:
    """What a stage of :func:`mechanics.calibrate` found.

    Attributes
    ----------
    fits : list of LocalFit
        The global search's candidates, best first (ties by start), or the refined
        optima in the order they were chosen.
    rows : list of dict
        One row of :attr:`CalibrationResult.starts` per local run (or evolution).
    evaluations : int
        Model evaluations of the stage.
    """

    fits: list[LocalFit]
    rows: list[dict[str, Any]]
    evaluations: int


def _row(fit: LocalFit, stage: str) -> dict[str, Any]:
    return {
        "start": fit.start,
        "stage": stage,
        "rmse_MPa": float(np.sqrt(fit.mse)),
        "nfev": fit.nfev,
        "success": fit.success,
    }


def global_search(
    objective: Objective, search: SearchStrategy, *, workers: int, progress: bool
) -> StageOutcome:
    """Global stage: the multi-start or the differential evolution on ``objective``.

    ``objective`` holds the (possibly decimated) tests. The candidates are sorted by MSE,
    ties by start index.
    """
    if search.strategy == "multistart":
        fits = multi_start(
            objective,
            n_starts=search.n_starts,
            seed=search.seed,
            max_nfev=search.max_nfev,
            tolerance=search.tolerance,
            batch_size=search.batch_size,
            n_agree=search.n_agree,
            agree_rtol=(1.0 + search.agree_rtol) ** 2 - 1.0,
            workers=workers,
            progress=progress,
            separable=search.separable,
        )
        evaluations = sum(f.nfev + 2 for f in fits)  # + projection and final MSE
        candidates = sorted(fits, key=lambda f: (f.mse, f.start))
        return StageOutcome(candidates, [_row(f, "start") for f in fits], evaluations)
    x_best, nfev = global_evolution(
        objective,
        seed=search.seed,
        max_iterations=search.evolution_iterations,
        population=search.evolution_population,
        workers=workers,
        progress=progress,
    )
    mse = objective.mse(x_best)
    best = LocalFit(-1, x_best, x_best, mse, nfev, True, "evolution")
    return StageOutcome([best], [_row(best, "evolution")], nfev)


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


def refine_optima(
    objective: Objective,
    candidates: Sequence[LocalFit],
    refinement: Refinement,
    *,
    tolerance: float,
    workers: int,
) -> StageOutcome:
    """Refinement stage: local fits on the full tests from the best distinct candidates.

    The ``n_refine`` best candidates whose MSE differ by more than 1e-6 relative are
    refined (from their optimum, no modulus projection), in parallel.
    """
    chosen: list[LocalFit] = []
    for fit in candidates:
        if all(abs(fit.mse - c.mse) > 1e-6 * c.mse for c in chosen):
            chosen.append(fit)
        if len(chosen) == max(refinement.n_refine, 1):
            break
    tasks = [(objective, c.x, refinement.refine_nfev, tolerance) for c in chosen]
    with executor(objective, min(workers, len(tasks))) as pool:
        refined = list(pool.map(_refine_task, tasks))
    evaluations = sum(f.nfev + 1 for f in refined)
    return StageOutcome(refined, [_row(f, "refine") for f in refined], evaluations)
