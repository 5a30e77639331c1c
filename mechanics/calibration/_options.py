r"""Options of :func:`mechanics.calibrate`, one frozen dataclass per stage.

:class:`SearchStrategy` is the global search (multi-start or differential evolution) and
:class:`Refinement` the refinement of its best optima on the full tests; the bounds are a
:class:`~mechanics.calibration.CalibrationBounds` inside the
:class:`~mechanics.calibration.ParameterSpace`. Each field is also a keyword of
:func:`~mechanics.calibrate` (:data:`KEYWORDS`), so that ``calibrate(tests, n_starts=8)``
and ``calibrate(tests, search=SearchStrategy(n_starts=8))`` are the same call.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal

from mechanics._errors import MechanicsError

STRATEGIES = ("multistart", "evolution")


def _positive_integer(name: str, value: Any) -> int:
    if int(value) != value or value < 1:
        raise MechanicsError(f"{name}: expected a positive integer, got {value}")
    return int(value)


@dataclass(frozen=True)
class SearchStrategy:
    r"""Global search for the minimum of Eq. 5.41 (the stage before the refinement).

    Attributes
    ----------
    strategy : {"multistart", "evolution"}, default "multistart"
        ``"multistart"``: trust-region reflective least squares (lmfit ``least_squares``)
        from ``n_starts`` Latin-hypercube starts. ``"evolution"``: differential evolution
        over the bounds, then always the :class:`Refinement`.
    seed : int, default 0
        Seed of the space-filling starts (or of the differential evolution); the result
        depends on it and on nothing else (not on the number of workers).
    n_starts : int, default 32
        Number of starts (multi-start).
    max_nfev : int, default 1500
        Cap of objective evaluations per start (Jacobian columns included).
    separable : bool, default True
        Fit only the nonlinear variables and project the moduli out at each evaluation
        (variable projection, :class:`~mechanics.calibration.Objective`); one such
        evaluation integrates the model once per modulus scale (M + N times).
    tolerance : float, default 1e-8
        ``ftol = xtol = gtol`` of every local run, those of the refinement included.
    n_agree, agree_rtol : int, float, default 0, 0.01
        Stopping rule: stop after the batch in which ``n_agree`` starts reached an RMSE
        within ``1 + agree_rtol`` of the best (0: run all starts). ``agree_rtol`` also
        defines the best basin of :attr:`CalibrationResult.agreement`.
    batch_size : int, default 8
        Starts per batch of the stopping rule (fixed, for reproducibility).
    evolution_iterations, evolution_population : int, default 200, 15
        Generations and population factor of the differential evolution.

    Raises
    ------
    MechanicsError
        For an unknown strategy or a budget that is not a positive integer.
    """

    strategy: Literal["multistart", "evolution"] = "multistart"
    seed: int = 0
    n_starts: int = 32
    max_nfev: int = 1500
    separable: bool = True
    tolerance: float = 1e-8
    n_agree: int = 0
    agree_rtol: float = 0.01
    batch_size: int = 8
    evolution_iterations: int = 200
    evolution_population: int = 15

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise MechanicsError(
                f"strategy: expected 'multistart' or 'evolution', got {self.strategy!r}"
            )
        for name in ("n_starts", "max_nfev", "batch_size"):
            object.__setattr__(self, name, _positive_integer(name, getattr(self, name)))
        for name in ("seed", "n_agree", "evolution_iterations", "evolution_population"):
            object.__setattr__(self, name, int(getattr(self, name)))
        object.__setattr__(self, "separable", bool(self.separable))
        object.__setattr__(self, "tolerance", float(self.tolerance))
        object.__setattr__(self, "agree_rtol", float(self.agree_rtol))


@dataclass(frozen=True)
class Refinement:
    """Refinement of the best optima of the global search on the full tests.

    It runs after a differential evolution, and after a multi-start on decimated tests
    (``strain_step``); a multi-start on the full tests is its own refinement.

    Attributes
    ----------
    strain_step : float, optional
        Decimate the tests to about this strain spacing for the global search
        (:func:`~mechanics.calibration.decimate`); the best ``n_refine`` local optima are
        then refined on the full tests. ``None``: search on the full tests (thorough,
        slower).
    n_refine : int, default 2
        Distinct optima refined on the full tests.
    refine_nfev : int, default 2000
        Cap of objective evaluations of each refinement.

    Raises
    ------
    MechanicsError
        For a ``refine_nfev`` that is not a positive integer.
    """

    strain_step: float | None = None
    n_refine: int = 2
    refine_nfev: int = 2000

    def __post_init__(self) -> None:
        object.__setattr__(self, "refine_nfev", _positive_integer("refine_nfev", self.refine_nfev))
        object.__setattr__(self, "n_refine", int(self.n_refine))


#: The keywords of :func:`~mechanics.calibrate` that set the fields of a stage's options:
#: keyword -> (group, field). The parameter space's group is a ``ParameterSpace``.
KEYWORDS: dict[str, tuple[str, str]] = {
    "n_ogden": ("space", "M"),
    "n_branches": ("space", "N"),
    "n_branch_terms": ("space", "P"),
    "fit_offset": ("space", "fit_offset"),
    "damage": ("space", "damage"),
    "strain_offset": ("space", "strain_offset"),
    "bounds": ("space", "bounds"),
    "alpha_signs": ("space", "alpha_signs"),
    "branch_alpha_signs": ("space", "branch_alpha_signs"),
    **{f.name: ("search", f.name) for f in fields(SearchStrategy)},
    **{f.name: ("refinement", f.name) for f in fields(Refinement)},
}
