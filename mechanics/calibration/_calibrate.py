"""``mechanics.calibrate``: constrained multi-start least squares of Eq. 5.41.

A calibration runs five stages, each a function with its own options:

1. data: the tests (:func:`~mechanics.calibration._data.as_tests`);
2. parameter space: the free vector, its maps and bounds (:class:`ParameterSpace`,
   :class:`CalibrationBounds`);
3. global search on the (possibly decimated) tests (:class:`SearchStrategy`,
   :func:`~mechanics.calibration._strategy.global_search`);
4. refinement of the best optima on the full tests (:class:`Refinement`,
   :func:`~mechanics.calibration._strategy.refine_optima`);
5. uncertainty: standard errors, correlations and identifiability at the optimum
   (:func:`~mechanics.calibration._trust.uncertainty`).
"""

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
from mechanics.calibration._data import CalibrationTest, as_tests
from mechanics.calibration._objective import Objective
from mechanics.calibration._options import KEYWORDS, Refinement, SearchStrategy
from mechanics.calibration._result import CalibrationResult
from mechanics.calibration._space import ParameterSpace
from mechanics.calibration._strategy import global_search, refine_optima, resolve_workers
from mechanics.calibration._trust import per_test_metrics, uncertainty


class IdentifiabilityWarning(UserWarning):
    """The data do not identify some calibrated parameters (see ``result.warnings``)."""


def calibrate(
    tests: Sequence[CalibrationTest | tuple[ArrayLike, ArrayLike]],
    *,
    space: ParameterSpace | None = None,
    search: SearchStrategy | None = None,
    refinement: Refinement | None = None,
    workers: int | None = None,
    progress: bool = False,
    initial_internal_stress: Literal["zero", "elastic"] = "zero",
    provenance: Mapping[str, Any] | None = None,
    warn: bool = True,
    **options: Any,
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
    space : ParameterSpace, optional
        Model form, fitted offset, signs of :math:`\alpha` and bounds (default
        ``ParameterSpace()``: M = 1 Ogden term, N = 3 branches of P = 1 term, with damage
        and a fitted offset, the default :class:`CalibrationBounds`).
    search : SearchStrategy, optional
        The global search: multi-start or differential evolution, seed, budgets, stopping
        rule (default ``SearchStrategy()``).
    refinement : Refinement, optional
        Decimation of the global search and refinement of its best optima on the full
        tests (default ``Refinement()``: no decimation).
    workers : int, optional
        Worker processes (default: every available core). The result does not depend on
        it.
    progress : bool, default False
        Show a tqdm progress bar.
    initial_internal_stress : {"zero", "elastic"}, default "zero"
        Start of the internal variables (see :func:`mechanics.simulate_uniaxial`).
    provenance : dict, optional
        Added to the result's provenance record.
    warn : bool, default True
        Emit an :class:`IdentifiabilityWarning` when some parameters are not identified.
    **options
        The fields of the three groups as keywords, in place of the group:
        ``n_ogden``, ``n_branches``, ``n_branch_terms`` (M, N, P), ``fit_offset``,
        ``damage``, ``strain_offset``, ``bounds`` (a :class:`CalibrationBounds` or a dict),
        ``alpha_signs``, ``branch_alpha_signs`` of :class:`ParameterSpace`; ``strategy``,
        ``seed``, ``n_starts``, ``max_nfev``, ``separable``, ``tolerance``, ``n_agree``,
        ``agree_rtol``, ``batch_size``, ``evolution_iterations``,
        ``evolution_population`` of :class:`SearchStrategy`; ``strain_step``,
        ``n_refine``, ``refine_nfev`` of :class:`Refinement`. A group is given either as
        an object or by its keywords, not both.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    MechanicsError
        For bad tests or options (a ``ValueError``).
    TypeError
        For an unknown keyword, or a group given both as an object and by keywords.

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
    # 1. Data.
    tests = as_tests(tests)
    # 2. Parameter space (and the options of the later stages).
    space, search, refinement = _groups(space, search, refinement, options)
    if initial_internal_stress not in ("zero", "elastic"):
        raise MechanicsError(
            f"initial_internal_stress: expected 'zero' or 'elastic', "
            f"got {initial_internal_stress!r}"
        )
    n_workers = resolve_workers(workers)
    elastic = initial_internal_stress == "elastic"
    full = Objective(tests, space, elastic)
    coarse = Objective([t.decimated(refinement.strain_step) for t in tests], space, elastic)
    # 3. Global search on the (possibly decimated) tests.
    found = global_search(coarse, search, workers=n_workers, progress=progress)
    candidates, rows, evaluations = found.fits, list(found.rows), found.evaluations
    # 4. Refinement of the best distinct optima on the full tests.
    if search.strategy == "evolution" or bool(refinement.strain_step):
        refined = refine_optima(
            full, candidates, refinement, tolerance=search.tolerance, workers=n_workers
        )
        evaluations += refined.evaluations
        rows += refined.rows
        best = min(refined.fits, key=lambda f: f.mse)
    else:
        best = candidates[0]
    x = best.x
    # 5. Uncertainty at the optimum.
    trust = uncertainty(full, x)
    evaluations += trust.evaluations
    if warn and trust.warnings:
        warnings.warn(
            "calibration: " + "; ".join(trust.warnings), IdentifiabilityWarning, stacklevel=2
        )

    params, offset = space.unpack(x)
    starts = pd.DataFrame(rows)
    best_rmse = float(np.sqrt(min(f.mse for f in candidates)))
    starts["in_best_basin"] = (starts["stage"] == "start") & (
        starts["rmse_MPa"] <= best_rmse * (1.0 + search.agree_rtol)
    )
    record = {
        "software": "compax.mechanics.calibrate",
        "tests": [_fingerprint(t) for t in tests],
        **dict(provenance or {}),
    }
    return CalibrationResult(
        parameters=params,
        strain_offset=offset,
        rmse=float(np.sqrt(full.mse(x))),
        stderr=dict(zip(trust.names, map(float, trust.stderr), strict=True)),
        correlation=pd.DataFrame(
            trust.correlation, index=space.model_names, columns=space.model_names
        ),
        per_test=per_test_metrics(full, x),
        starts=starts,
        warnings=tuple(trust.warnings),
        settings=_settings(space, search, refinement, initial_internal_stress),
        provenance=record,
        n_evaluations=int(evaluations),
        free_vector=dict(zip(space.free_names, map(float, x), strict=True)),
        wall_time_s=time.perf_counter() - began,
    )


def _groups(
    space: ParameterSpace | None,
    search: SearchStrategy | None,
    refinement: Refinement | None,
    options: Mapping[str, Any],
) -> tuple[ParameterSpace, SearchStrategy, Refinement]:
    """The three option groups, from the objects given or from the keywords."""
    unknown = sorted(set(options) - set(KEYWORDS))
    if unknown:
        raise TypeError(f"calibrate() got unexpected keyword argument(s) {unknown}")
    given = {"space": space, "search": search, "refinement": refinement}
    keywords: dict[str, dict[str, Any]] = {group: {} for group in given}
    for name, value in options.items():
        group, field = KEYWORDS[name]
        if given[group] is not None:
            raise TypeError(f"calibrate(): {name} is a field of {group}=; give one or the other")
        keywords[group][field] = value
    return (
        space if space is not None else ParameterSpace(**keywords["space"]),
        search if search is not None else SearchStrategy(**keywords["search"]),
        refinement if refinement is not None else Refinement(**keywords["refinement"]),
    )


def _settings(
    space: ParameterSpace, search: SearchStrategy, refinement: Refinement, initial: str
) -> dict[str, Any]:
    """Every option of the call, as :attr:`CalibrationResult.settings` records it."""
    return {
        "space": space.settings(),
        "strategy": search.strategy,
        "seed": search.seed,
        "n_starts": search.n_starts,
        "max_nfev": search.max_nfev,
        "separable": search.separable,
        "tolerance": search.tolerance,
        "n_agree": search.n_agree,
        "agree_rtol": search.agree_rtol,
        "batch_size": search.batch_size,
        "strain_step": refinement.strain_step,
        "n_refine": refinement.n_refine,
        "refine_nfev": refinement.refine_nfev,
        "evolution_iterations": search.evolution_iterations,
        "evolution_population": search.evolution_population,
        "initial_internal_stress": initial,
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
