"""Material parameters of the endochronic-damage model (thesis Ch. 5.2, Tables 5.1 and 6.1)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mechanics._errors import MechanicsError

_SCALARS = ("c", "s", "beta_c", "beta_s", "m", "p")
_FIELDS = ("mu", "alpha", "branch_mu", "branch_alpha", "gamma", *_SCALARS, "damage")


def _vector(name: str, values: Iterable[float]) -> tuple[float, ...]:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as error:
        raise MechanicsError(f"{name}: expected a sequence of numbers, got {values!r}") from error
    if array.ndim != 1:
        raise MechanicsError(
            f"{name}: expected a 1-D sequence of numbers, got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise MechanicsError(f"{name}: every entry must be finite, got {array.tolist()}")
    return tuple(float(v) for v in array)


def _matrix(name: str, rows: Iterable[Iterable[float]]) -> tuple[tuple[float, ...], ...]:
    rows = [_vector(f"{name}[{j}]", row) for j, row in enumerate(rows)]
    if len({len(row) for row in rows}) > 1:
        raise MechanicsError(
            f"{name}: every branch must have the same number P of Ogden terms, "
            f"got lengths {[len(row) for row in rows]}"
        )
    if rows and not rows[0]:
        raise MechanicsError(f"{name}: each branch needs at least one Ogden term (P >= 1)")
    return tuple(rows)


def _scalar(name: str, value: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise MechanicsError(f"{name}: expected a number, got {value!r}") from error
    if not math.isfinite(number):
        raise MechanicsError(f"{name}: expected a finite number, got {value!r}")
    return number


@dataclass(frozen=True)
class EndochronicParameters:
    r"""Parameters of the endochronic-damage model, in the thesis's symbols (Ch. 5.2, 5.4.2).

    Stresses and moduli are in MPa; every other parameter is dimensionless.

    Parameters
    ----------
    mu, alpha : sequence of float, length M
        Ogden parameters :math:`\mu_k` (MPa) and :math:`\alpha_k` of the elastic branch
        (Eq. 5.10), with :math:`\mu_k \alpha_k > 0` (Eq. 5.11). ``M >= 1``.
    branch_mu, branch_alpha : (N, P) sequence of sequences of float
        Ogden parameters :math:`\mu_{ij}` (MPa) and :math:`\alpha_{ij}` of the
        :math:`N` yield-surface-free endochronic branches, ``branch_mu[j][i]`` being
        :math:`\mu_{i,j+1}` (Eq. 5.21), with :math:`\mu_{ij}\alpha_{ij} > 0`.
        ``N = 0`` (empty sequences: a pure Ogden solid) is allowed.
    gamma : sequence of float, length N
        Memory-kernel parameters (threshold strains) :math:`\gamma_j > 0` (Eq. 5.19).
    c, s, beta_c, beta_s : float
        Material scale function parameters (Eq. 5.27): :math:`c > 0`, :math:`s \ge 1`,
        :math:`\beta_c > 0`, :math:`\beta_s > 0`.
    m, p : float
        Isotropic damage parameters :math:`m > 0`, :math:`p > 0` (Eq. 5.13).
    damage : bool, default True
        Whether the isotropic damage factor :math:`(1 - D)` of Eq. 5.3 is applied.

    Raises
    ------
    MechanicsError
        Naming the field and the violated rule, for inconsistent shapes, non-finite
        values or a violated stability or sign condition.

    Notes
    -----
    The derived quantities of Table 6.1 are

    .. math:: \mu^\mathrm{e} = \sum_{k=1}^M \frac{\mu_k\alpha_k}{2} \quad (5.12), \qquad
              \mu_j^\mathrm{i} = \sum_{i=1}^P \frac{\mu_{ij}\alpha_{ij}}{2} \quad (5.24),
              \qquad \mu = \mu^\mathrm{e} + \sum_{j=1}^N \mu_j^\mathrm{i} \quad (6.2.1)

    and the model has :math:`2M + 2PN + N + 6` material parameters (Ch. 5.4.2).
    """

    mu: tuple[float, ...]
    alpha: tuple[float, ...]
    branch_mu: tuple[tuple[float, ...], ...]
    branch_alpha: tuple[tuple[float, ...], ...]
    gamma: tuple[float, ...]
    c: float
    s: float
    beta_c: float
    beta_s: float
    m: float
    p: float
    damage: bool = field(default=True)

    def __post_init__(self) -> None:
        mu, alpha = _vector("mu", self.mu), _vector("alpha", self.alpha)
        branch_mu = _matrix("branch_mu", self.branch_mu)
        branch_alpha = _matrix("branch_alpha", self.branch_alpha)
        gamma = _vector("gamma", self.gamma)
        scalars = {name: _scalar(name, getattr(self, name)) for name in _SCALARS}
        if not isinstance(self.damage, bool | np.bool_):
            raise MechanicsError(f"damage: expected True or False, got {self.damage!r}")

        # Shapes: M elastic terms, N branches of P terms each, one gamma per branch.
        if len(mu) == 0 or len(mu) != len(alpha):
            raise MechanicsError(
                f"mu, alpha: expected two sequences of the same length M >= 1, "
                f"got lengths {len(mu)} and {len(alpha)}"
            )
        shape_mu = (len(branch_mu), len(branch_mu[0]) if branch_mu else 0)
        shape_alpha = (len(branch_alpha), len(branch_alpha[0]) if branch_alpha else 0)
        if shape_mu != shape_alpha:
            raise MechanicsError(
                f"branch_mu, branch_alpha: expected the same N x P shape, "
                f"got {shape_mu} and {shape_alpha}"
            )
        if len(gamma) != shape_mu[0]:
            raise MechanicsError(
                f"gamma: expected one value per endochronic branch (N = {shape_mu[0]}), "
                f"got {len(gamma)}"
            )

        # Stability and sign conditions of Ch. 5.2.
        for k, (mu_k, alpha_k) in enumerate(zip(mu, alpha, strict=True)):
            if not mu_k * alpha_k > 0.0:
                raise MechanicsError(
                    f"mu, alpha: Ogden stability requires mu_k * alpha_k > 0 (Eq. 5.11), "
                    f"got mu[{k}] = {mu_k}, alpha[{k}] = {alpha_k}"
                )
        for j, (row_mu, row_alpha) in enumerate(zip(branch_mu, branch_alpha, strict=True)):
            for i, (mu_ij, alpha_ij) in enumerate(zip(row_mu, row_alpha, strict=True)):
                if not mu_ij * alpha_ij > 0.0:
                    raise MechanicsError(
                        f"branch_mu, branch_alpha: Ogden stability requires "
                        f"mu_ij * alpha_ij > 0 (Eq. 5.21), got branch_mu[{j}][{i}] = {mu_ij}, "
                        f"branch_alpha[{j}][{i}] = {alpha_ij}"
                    )
        for j, gamma_j in enumerate(gamma):
            if not gamma_j > 0.0:
                raise MechanicsError(
                    f"gamma: expected gamma_j > 0 (Eq. 5.19), got gamma[{j}] = {gamma_j}"
                )
        rules = {
            "c": (scalars["c"] > 0.0, "c > 0 (Eq. 5.27)"),
            "s": (scalars["s"] >= 1.0, "s >= 1 (Eq. 5.27)"),
            "beta_c": (scalars["beta_c"] > 0.0, "beta_c > 0 (Eq. 5.27)"),
            "beta_s": (scalars["beta_s"] > 0.0, "beta_s > 0 (Eq. 5.27)"),
            "m": (scalars["m"] > 0.0, "m > 0 (Eq. 5.13)"),
            "p": (scalars["p"] > 0.0, "p > 0 (Eq. 5.13)"),
        }
        for name, (valid, rule) in rules.items():
            if not valid:
                raise MechanicsError(f"{name}: expected {rule}, got {scalars[name]}")

        for name, value in (
            ("mu", mu),
            ("alpha", alpha),
            ("branch_mu", branch_mu),
            ("branch_alpha", branch_alpha),
            ("gamma", gamma),
            *scalars.items(),
            ("damage", bool(self.damage)),
        ):
            object.__setattr__(self, name, value)

    # -- sizes -------------------------------------------------------------------------

    @property
    def M(self) -> int:
        """Number of Ogden terms of the elastic branch."""
        return len(self.mu)

    @property
    def N(self) -> int:
        """Number of yield-surface-free endochronic branches."""
        return len(self.branch_mu)

    @property
    def P(self) -> int:
        """Number of Ogden terms per endochronic branch (0 when N = 0)."""
        return len(self.branch_mu[0]) if self.branch_mu else 0

    @property
    def n_parameters(self) -> int:
        """Number of material parameters, 2M + 2PN + N + 6 (Ch. 5.4.2)."""
        return 2 * self.M + 2 * self.P * self.N + self.N + 6

    # -- derived quantities of Table 6.1 -----------------------------------------------

    @property
    def ground_state_modulus(self) -> float:
        r"""Initial shear modulus of the elastic branch, :math:`\mu^e = \sum_k \mu_k\alpha_k/2`
        (Eq. 5.12), MPa."""
        return (
            math.fsum(mu_k * alpha_k for mu_k, alpha_k in zip(self.mu, self.alpha, strict=True))
            / 2.0
        )

    @property
    def branch_moduli(self) -> tuple[float, ...]:
        r"""Initial shear moduli of the endochronic branches,
        :math:`\mu_j^i = \sum_i \mu_{ij}\alpha_{ij}/2` (Eq. 5.24), MPa, length N."""
        return tuple(
            math.fsum(m_ij * a_ij for m_ij, a_ij in zip(row_mu, row_alpha, strict=True)) / 2.0
            for row_mu, row_alpha in zip(self.branch_mu, self.branch_alpha, strict=True)
        )

    @property
    def total_stiffness(self) -> float:
        r"""Total stiffness :math:`\mu = \mu^e + \sum_j \mu_j^i` (Ch. 6.2.1), MPa."""
        return math.fsum((self.ground_state_modulus, *self.branch_moduli))

    @property
    def stabilized_saturation(self) -> float:
        r"""Saturation value :math:`c/s` of the scale function at cyclic stabilization,
        :math:`z_\mathrm{ref} \to \infty` in Eq. 5.27."""
        return self.c / self.s

    # -- conversions -------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-compatible dict keyed by field name."""
        return {
            "mu": list(self.mu),
            "alpha": list(self.alpha),
            "branch_mu": [list(row) for row in self.branch_mu],
            "branch_alpha": [list(row) for row in self.branch_alpha],
            "gamma": list(self.gamma),
            **{name: getattr(self, name) for name in _SCALARS},
            "damage": self.damage,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EndochronicParameters:
        """Parameters from a dict as written by :meth:`to_dict` (``damage`` optional).

        Raises
        ------
        MechanicsError
            For a missing or unknown field, or any invalid value.
        """
        unknown = sorted(set(data) - set(_FIELDS))
        if unknown:
            raise MechanicsError(f"unknown parameter field(s) {unknown}; expected {list(_FIELDS)}")
        missing = [name for name in _FIELDS[:-1] if name not in data]
        if missing:
            raise MechanicsError(f"missing parameter field(s) {missing}")
        return cls(**dict(data))

    def to_json(self, indent: int | None = 2) -> str:
        """The parameters as JSON text (floats round-trip exactly)."""
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str) -> EndochronicParameters:
        """Parameters from JSON text as written by :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise MechanicsError(f"parameters: invalid JSON ({error})") from error
        if not isinstance(data, dict):
            raise MechanicsError("parameters: expected a JSON object with one key per field")
        return cls.from_dict(data)

    def to_vector(self) -> np.ndarray:
        r"""The :math:`2M + 2PN + N + 6` parameters as one float64 vector.

        Order as listed in Ch. 5.4.2: :math:`\mu_k, \alpha_k` (k = 1…M),
        :math:`\mu_{ij}` then :math:`\alpha_{ij}` (branch-major, ``branch_mu`` flattened),
        :math:`\gamma_j`, then :math:`c, s, \beta_c, \beta_s, m, p`.
        """
        return np.concatenate(
            [
                self.mu,
                self.alpha,
                np.ravel(self.branch_mu),
                np.ravel(self.branch_alpha),
                self.gamma,
                [getattr(self, name) for name in _SCALARS],
            ]
        ).astype(float)

    @classmethod
    def from_vector(
        cls, vector: Sequence[float], M: int, N: int, P: int, damage: bool = True
    ) -> EndochronicParameters:
        """Inverse of :meth:`to_vector` for the given sizes."""
        vector = np.asarray(vector, dtype=float)
        expected = 2 * M + 2 * P * N + N + 6
        if vector.shape != (expected,):
            raise MechanicsError(
                f"vector: expected {expected} values for M = {M}, N = {N}, P = {P}, "
                f"got shape {vector.shape}"
            )
        pieces = np.split(vector, np.cumsum([M, M, N * P, N * P, N]))
        return cls(
            mu=pieces[0],
            alpha=pieces[1],
            branch_mu=pieces[2].reshape(N, P),
            branch_alpha=pieces[3].reshape(N, P),
            gamma=pieces[4],
            **dict(zip(_SCALARS, pieces[5].tolist(), strict=True)),
            damage=damage,
        )

    def kernel_arguments(self) -> tuple:
        """The flat float64 arrays and scalars in the order of the numba kernel
        ``mechanics._kernel.uniaxial_stress`` (after ``lam3``, before the flags)."""
        N, P = self.N, self.P
        return (
            np.array(self.mu, dtype=np.float64),
            np.array(self.alpha, dtype=np.float64),
            np.array(self.branch_mu, dtype=np.float64).reshape(N, P),
            np.array(self.branch_alpha, dtype=np.float64).reshape(N, P),
            np.array(self.gamma, dtype=np.float64),
            self.c,
            self.s,
            self.beta_c,
            self.beta_s,
            self.m,
            self.p,
        )
