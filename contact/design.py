r"""Space-filling design of materials and loadings for single-particle FE campaigns (Ch. 3.2).

The thesis planned its 51 finite element simulations (Table 3.2) as a space-filling design
over four continuous variables, Young's modulus *E*, yield stress :math:`\sigma_y`, Poisson's
ratio :math:`\nu` and the ratio :math:`E/\sigma_y`, within the bounds of Table 3.1, tied by
the consistency constraint of Eq. 3.9, and one categorical variable, the loading
configuration, balanced over its levels.  It used JMP's Fast Flexible Filling algorithm
(Ward clusters, then a MaxPro criterion, Eq. 3.10, within each cluster, then a random level
per sub-cluster).  This module builds such designs directly:

* The free coordinates are :math:`(E, \sigma_y, \nu)`; the fourth variable is set to
  :math:`E/\sigma_y` exactly, so Eq. 3.9 holds with zero residual for any tolerance, and the
  bounds of :math:`E/\sigma_y` become the feasible region's constraint
  :math:`(E/\sigma_y)_\mathrm{min} \le E/\sigma_y \le (E/\sigma_y)_\mathrm{max}`.
* The MaxPro criterion is evaluated, as in Eq. 3.10, over all four variables scaled to the
  unit interval by the bounds, so every one-dimensional projection, including
  :math:`\sigma_y` and :math:`E/\sigma_y`, is spread out.
* The objective adds to Eq. 3.10 over the whole design the same sum over the points of each
  loading level (a *sliced* design: each loading's sub-campaign is space-filling on its
  own, which is what the thesis's random level per sub-cluster aims at).  Equivalently,
  pairs at the same level count twice.
* The optimiser starts from Latin hypercube samples (:class:`scipy.stats.qmc.LatinHypercube`,
  infeasible points moved into the feasible :math:`\sigma_y` interval), then alternates
  coordinate exchange (each coordinate of each point is moved to the best feasible value on
  a coarse grid, then on a fine grid around it) with exchanges of the loading labels of two
  points, until the objective stops decreasing; the best of several starts is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import qmc

from ._constants import LOADINGS
from ._errors import ContactError

__all__ = [
    "CONSISTENCY_TOL",
    "TABLE_3_1",
    "Design",
    "DesignBounds",
    "consistency_residual",
    "maxpro_criterion",
    "space_filling_design",
    "unit_coordinates",
]

CONSISTENCY_TOL = 0.005
"""Tolerance TOL of the consistency constraint, Eq. 3.9 (0.5 %)."""


@dataclass(frozen=True)
class DesignBounds:
    r"""Bounds of the continuous design variables (Table 3.1).

    Attributes
    ----------
    E : (float, float)
        Young's modulus, MPa.
    sigma_y : (float, float)
        Uniaxial yield stress, MPa.
    nu : (float, float)
        Poisson's ratio, inside (0, 0.5).
    ratio : (float, float)
        :math:`E/\sigma_y`.
    """

    E: tuple[float, float] = (2000.0, 200000.0)
    sigma_y: tuple[float, float] = (1.0, 500.0)
    nu: tuple[float, float] = (0.2, 0.48)
    ratio: tuple[float, float] = (100.0, 5000.0)

    def __post_init__(self) -> None:
        for name in ("E", "sigma_y", "nu", "ratio"):
            lo, hi = getattr(self, name)
            if not (0.0 < lo < hi):
                raise ContactError(f"bounds.{name} must satisfy 0 < min < max, got {(lo, hi)}")
        if self.nu[1] >= 0.5:
            raise ContactError(f"bounds.nu must stay below 0.5, got {self.nu}")

    def array(self) -> NDArray:
        """(4, 2) array of (min, max) for E, sigma_y, nu, E/sigma_y."""
        return np.array([self.E, self.sigma_y, self.nu, self.ratio], dtype=float)


TABLE_3_1 = DesignBounds()
"""Bounds of Table 3.1."""


def consistency_residual(E: ArrayLike, sigma_y: ArrayLike, ratio: ArrayLike) -> NDArray:
    r"""Relative inconsistency of the variable :math:`E/\sigma_y` (left side of Eq. 3.9).

    Parameters
    ----------
    E, sigma_y : float or ndarray
        Young's modulus and yield stress, MPa (:math:`x_1, x_2`).
    ratio : float or ndarray
        The design variable :math:`E/\sigma_y` (:math:`x_3`).

    Returns
    -------
    residual : ndarray
        A design point is consistent when it is below :data:`CONSISTENCY_TOL`.

    Notes
    -----
    .. math:: \left|\frac{x_1/x_2 - x_3}{x_1/x_2}\right| < \mathrm{TOL} \qquad (3.9)
    """
    E, sigma_y, ratio = (np.asarray(v, dtype=float) for v in (E, sigma_y, ratio))
    quotient = E / sigma_y
    return np.abs((quotient - ratio) / quotient)


def unit_coordinates(
    E: ArrayLike,
    sigma_y: ArrayLike,
    nu: ArrayLike,
    ratio: ArrayLike,
    bounds: DesignBounds = TABLE_3_1,
) -> NDArray:
    r"""Design points scaled to the unit hypercube by the bounds, as Eq. 3.10 needs.

    Parameters
    ----------
    E, sigma_y, nu, ratio : (n,) array_like
        Young's modulus (MPa), yield stress (MPa), Poisson's ratio and :math:`E/\sigma_y`.
    bounds : DesignBounds
        Table 3.1 by default.

    Returns
    -------
    x : (n, 4) float ndarray
        :math:`x_{ik} = (v_{ik} - v_k^\mathrm{min})/(v_k^\mathrm{max} - v_k^\mathrm{min})`;
        a point inside the bounds has all coordinates in [0, 1].
    """
    b = bounds.array()
    v = np.column_stack([np.asarray(c, dtype=float).reshape(-1) for c in (E, sigma_y, nu, ratio)])
    return (v - b[:, 0]) / (b[:, 1] - b[:, 0])


def _pair_terms(x: NDArray) -> NDArray:
    """Symmetric matrix of 1 / prod_k (x_ik - x_jk)^2 with a zero diagonal."""
    d2 = (x[:, None, :] - x[None, :, :]) ** 2
    with np.errstate(divide="ignore"):
        T = 1.0 / np.prod(d2, axis=2)
    np.fill_diagonal(T, 0.0)
    return T


def maxpro_criterion(x: ArrayLike, levels: ArrayLike | None = None) -> float:
    r"""Maximum projection criterion of a design (Eq. 3.10), optionally sliced by levels.

    Parameters
    ----------
    x : (n, p) array_like
        Continuous coordinates scaled to the unit hypercube (:func:`unit_coordinates`).
    levels : (n,) array_like, optional
        Categorical level of each point.  If given, the sum over the pairs of each level is
        added (the objective of :func:`space_filling_design`).

    Returns
    -------
    C : float
        Smaller is better; ``inf`` if two points share a coordinate value.

    Notes
    -----
    .. math:: C_\mathrm{MaxPro} = \sum_{i=1}^{n-1}\sum_{j=i+1}^{n}
              \left[\prod_{k=1}^{p}(x_{ik} - x_{jk})^2\right]^{-1} \qquad (3.10)

    (n = 51, p = 4 in the thesis).  Sliced:
    :math:`C = C_\mathrm{MaxPro}(\text{all}) + \sum_\ell C_\mathrm{MaxPro}(\text{level }\ell)`.
    The criterion of Joseph et al. (2015) is the monotone transform
    :math:`[C/\binom{n}{2}]^{1/p}`; minimising either gives the same design.
    """
    x = np.asarray(x, dtype=float)
    T = _pair_terms(x)
    total = 0.5 * T.sum()
    if levels is not None:
        levels = np.asarray(levels)
        total += 0.5 * np.sum(T * (levels[:, None] == levels[None, :]))
    return float(total)


@dataclass(frozen=True)
class Design:
    r"""A space-filling design of materials and loading configurations.

    Attributes
    ----------
    E, sigma_y, nu, ratio : (n,) float ndarray
        Young's modulus (MPa), yield stress (MPa), Poisson's ratio and
        :math:`E/\sigma_y` (equal to ``E / sigma_y``; Eq. 3.9 holds with zero residual).
    loading : (n,) str ndarray
        Loading configuration of each point, balanced over the levels.
    unit : (n, 4) float ndarray
        The points scaled to the unit hypercube (:func:`unit_coordinates`).
    criterion : float
        :math:`C_\mathrm{MaxPro}` of Eq. 3.10 over all n points (not sliced).
    """

    E: NDArray
    sigma_y: NDArray
    nu: NDArray
    ratio: NDArray
    loading: NDArray
    unit: NDArray
    criterion: float

    def __len__(self) -> int:
        return self.E.shape[0]

    @property
    def lam(self) -> NDArray:
        r""":math:`\lambda = E/((1-\nu^2)\sigma_y)`, the semi-mechanistic law's parameter."""
        return self.E / ((1.0 - self.nu**2) * self.sigma_y)

    @property
    def zeta(self) -> NDArray:
        r""":math:`\zeta = E/(3(1-2\nu)\sigma_y)`, bulk modulus over yield stress."""
        return self.E / (3.0 * (1.0 - 2.0 * self.nu) * self.sigma_y)


class _Problem:
    """Feasible region and objective in the free unit coordinates (E, sigma_y, nu)."""

    def __init__(self, bounds: DesignBounds) -> None:
        self.b = bounds.array()

    def full(self, u: NDArray) -> tuple[NDArray, NDArray]:
        """Unit coordinates (..., 4) of free unit coordinates (..., 3) and feasibility."""
        b = self.b
        E = b[0, 0] + u[..., 0] * (b[0, 1] - b[0, 0])
        sigma_y = b[1, 0] + u[..., 1] * (b[1, 1] - b[1, 0])
        t = (E / sigma_y - b[3, 0]) / (b[3, 1] - b[3, 0])
        x = np.concatenate([u, t[..., None]], axis=-1)
        return x, (t >= 0.0) & (t <= 1.0)

    def repair(self, u: NDArray, rng: np.random.Generator) -> NDArray:
        """Move sigma_y of infeasible points into [E/ratio_max, E/ratio_min]."""
        b = self.b
        u = u.copy()
        E = b[0, 0] + u[:, 0] * (b[0, 1] - b[0, 0])
        lo = np.maximum(b[1, 0], E / b[3, 1])
        hi = np.minimum(b[1, 1], E / b[3, 0])
        empty = lo > hi
        if np.all(empty):
            raise ContactError(f"the bounds admit no material with E/sigma_y in {tuple(b[3])}")
        # rows whose E admits no sigma_y take the E of a random admissible row
        if np.any(empty):
            donors = rng.choice(np.flatnonzero(~empty), size=int(empty.sum()))
            u[empty, 0], lo[empty], hi[empty] = u[donors, 0], lo[donors], hi[donors]
        sigma_y = b[1, 0] + u[:, 1] * (b[1, 1] - b[1, 0])
        inside = (sigma_y >= lo) & (sigma_y <= hi)
        # keep the stratified value when feasible, else a uniform draw in the interval
        redraw = lo + rng.random(u.shape[0]) * (hi - lo)
        sigma_y = np.where(inside, sigma_y, redraw)
        u[:, 1] = (sigma_y - b[1, 0]) / (b[1, 1] - b[1, 0])
        return u


def _optimise(
    problem: _Problem,
    u: NDArray,
    labels: NDArray,
    rng: np.random.Generator,
    sweeps: int,
    grid: int,
) -> tuple[NDArray, NDArray, float]:
    n = u.shape[0]
    x, _ = problem.full(u)
    T = _pair_terms(x)
    same = labels[:, None] == labels[None, :]
    W = 1.0 + same
    objective = 0.5 * np.sum(W * T)
    for _ in range(sweeps):
        start = objective
        # coordinate exchange
        for i in rng.permutation(n):
            w_i = W[i]
            current = T[i] @ w_i
            for k in range(3):
                best_val, best_cost, best_row = u[i, k], current, None
                centre, width = 0.5, 1.0
                for m in (grid, grid // 4):
                    values = centre + width * ((np.arange(m) + rng.random()) / m - 0.5)
                    values = values[(values >= 0.0) & (values <= 1.0)]
                    cand = np.repeat(u[i][None, :], values.size, axis=0)
                    cand[:, k] = values
                    xc, feasible = problem.full(cand)
                    d2 = (xc[:, None, :] - x[None, :, :]) ** 2
                    with np.errstate(divide="ignore"):
                        terms = 1.0 / np.prod(d2, axis=2)
                    terms[:, i] = 0.0
                    cost = np.where(feasible, terms @ w_i, np.inf)
                    j = int(np.argmin(cost))
                    if cost[j] < best_cost:
                        best_val, best_cost, best_row = values[j], cost[j], terms[j]
                    centre, width = best_val, 2.0 / m
                if best_row is not None:
                    u[i, k] = best_val
                    x[i] = problem.full(u[i])[0]
                    T[i, :] = best_row
                    T[:, i] = best_row
                    current = best_cost
        # exchange loading labels of two points while it pays
        onehot = labels[:, None] == np.unique(labels)[None, :]
        while True:
            M = T @ onehot  # M[i, l]: sum of T_ij over the points j at level l
            own = M[np.arange(n), labels]
            gain = (
                M[:, labels] + M[:, labels].T - own[:, None] - own[None, :] - 2.0 * T
            )  # change of the sliced sum when i and j swap labels
            gain[same] = 0.0
            i, j = np.unravel_index(np.argmin(gain), gain.shape)
            if not gain[i, j] < -1e-12 * objective:
                break
            labels[i], labels[j] = labels[j], labels[i]
            onehot[[i, j]] = onehot[[j, i]]
            same = labels[:, None] == labels[None, :]
        W = 1.0 + same
        objective = 0.5 * np.sum(W * T)
        if objective > (1.0 - 1e-6) * start:
            break
    return u, labels, float(objective)


def space_filling_design(
    n: int,
    *,
    seed: int = 0,
    bounds: DesignBounds = TABLE_3_1,
    loadings: tuple[str, ...] = LOADINGS,
    starts: int = 4,
    sweeps: int = 25,
    grid: int = 64,
) -> Design:
    r"""MaxPro space-filling design of materials and loading configurations (Ch. 3.2).

    Parameters
    ----------
    n : int
        Number of design points (FE simulations); the thesis used 51.
    seed : int
        Seed of the random generator; the design is reproducible for a given seed.
    bounds : DesignBounds
        Bounds of E, :math:`\sigma_y`, :math:`\nu`, :math:`E/\sigma_y` (Table 3.1 by default).
    loadings : tuple of str
        Levels of the categorical variable; each gets ``n // len(loadings)`` points, the
        first ``n % len(loadings)`` levels one more.
    starts : int
        Number of Latin hypercube starts; the best optimised design is returned.
    sweeps : int
        Maximum number of coordinate-exchange sweeps per start.
    grid : int
        Candidate values per coordinate in the coarse search (a quarter of it in the fine
        search around the best candidate).

    Returns
    -------
    Design
        Points inside the bounds with :math:`E/\sigma_y` equal to ``E / sigma_y`` (Eq. 3.9)
        and ``criterion`` = :math:`C_\mathrm{MaxPro}` (Eq. 3.10).

    Notes
    -----
    Minimises the sliced criterion
    :math:`C_\mathrm{MaxPro}(\text{all}) + \sum_\ell C_\mathrm{MaxPro}(\text{level }\ell)`
    (Eq. 3.10) over the feasible set
    :math:`\{E, \sigma_y, \nu, E/\sigma_y \text{ within bounds},\ x_3 = x_1/x_2\}`.
    Table 3.1's bounds imply :math:`\lambda \ge 100`, well above the law's
    :math:`\lambda_\mathrm{min}` (Eq. 3.29); other bounds may not.
    """
    if n < 2:
        raise ContactError(f"a design needs n >= 2 points, got {n}")
    if len(loadings) == 0 or len(set(loadings)) != len(loadings):
        raise ContactError(f"loadings must be distinct and non-empty, got {loadings}")
    if starts < 1 or sweeps < 1 or grid < 8:
        raise ContactError(f"need starts >= 1, sweeps >= 1, grid >= 8; got {starts, sweeps, grid}")
    rng = np.random.default_rng(seed)
    balanced = np.arange(n) % len(loadings)
    problem = _Problem(bounds)
    best = None
    for _ in range(starts):
        u0 = qmc.LatinHypercube(d=3, seed=rng).random(n)
        u0 = problem.repair(u0, rng)
        labels = rng.permutation(balanced)
        u, labels, objective = _optimise(problem, u0, labels, rng, sweeps, grid)
        if best is None or objective < best[2]:
            best = (u, labels, objective)
    u, labels, _ = best
    b = bounds.array()
    E = b[0, 0] + u[:, 0] * (b[0, 1] - b[0, 0])
    sigma_y = b[1, 0] + u[:, 1] * (b[1, 1] - b[1, 0])
    nu = b[2, 0] + u[:, 2] * (b[2, 1] - b[2, 0])
    ratio = E / sigma_y
    order = np.lexsort((ratio, labels))
    E, sigma_y, nu, ratio, labels = (v[order] for v in (E, sigma_y, nu, ratio, labels))
    unit = unit_coordinates(E, sigma_y, nu, ratio, bounds)
    return Design(
        E=E,
        sigma_y=sigma_y,
        nu=nu,
        ratio=ratio,
        loading=np.array(loadings)[labels],
        unit=unit,
        criterion=maxpro_criterion(unit),
    )
