r"""Reparametrisation of the endochronic-damage parameters for a constrained fit (Eq. 5.41).

The constraints of Eq. 5.41 hold by construction, so that the optimiser sees a plain box:

- :math:`\mu_k\alpha_k > 0` and :math:`\mu_{ij}\alpha_{ij} > 0` (Eqs 5.11, 5.21): each Ogden
  term is fitted as its ground-state modulus contribution :math:`G = \mu\alpha/2 > 0`
  (log-scaled) and :math:`|\alpha|`, with the sign of :math:`\alpha` fixed per term;
  :math:`\mu = 2G/\alpha`.
- :math:`s \le c` (Eq. 5.41) with :math:`s \ge 1` (Eq. 5.27): :math:`s` and the slack
  :math:`c/s \ge 1` (the stabilized saturation of the scale function) are fitted,
  :math:`c = s \cdot (c/s)`.
- :math:`\gamma_1 < \gamma_2 < \dots < \gamma_N` within :math:`[\gamma_\min, \gamma_\max]`:
  branches are interchangeable, so without an order every optimum would appear
  :math:`N!` times. :math:`\log\gamma_j = \log\gamma_\min + t_j(\log\gamma_\max -
  \log\gamma_\min)` with :math:`t_1 = u_1`, :math:`t_j = t_{j-1} + (1 - t_{j-1})u_j`,
  :math:`u_j \in [0, 1]`.
- Positive scalars spanning decades (:math:`G, s, c/s, \beta_c, \beta_s, m, p`) are fitted
  as :math:`\log_{10}`; :math:`|\alpha|` and :math:`\epsilon_o` linearly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import lmfit
import numpy as np

from mechanics._errors import MechanicsError
from mechanics._parameters import EndochronicParameters

# Values of parameters that have no effect (scale function when N = 0, damage when off).
_INERT = {"c": 1.0, "s": 1.0, "beta_c": 1.0, "beta_s": 1.0, "m": 1.0, "p": 1.0}


@dataclass(frozen=True)
class CalibrationBounds:
    r"""Bounds of the fitted quantities (defaults cover Tables 5.1, 6.1 and rubbers).

    Each field is a ``(low, high)`` pair in model units.

    Attributes
    ----------
    modulus : (float, float), default (1e-6, 1e3)
        Ground-state modulus contribution :math:`\mu\alpha/2` of every Ogden term, MPa
        (Table 6.1: 1e-4 … 7.2; filled rubbers: 0.1 … 10).
    alpha : (float, float), default (0.01, 30)
        :math:`|\alpha|` of every Ogden term (Table 6.1: 0.05 … 17.4).
    gamma : (float, float), default (1e-4, 1)
        Threshold strains :math:`\gamma_j` (Table 6.1: 0.001 … 0.34).
    s : (float, float), default (1, 1e3)
        Scale-function softening :math:`s` (Table 6.1: 1.26 … 5.97).
    saturation : (float, float), default (1, 1e3)
        Stabilized saturation :math:`c/s \ge 1` (the slack of :math:`s \le c`; Table 6.1:
        11.9 … 99.1).
    beta_c, beta_s : (float, float), default (0.1, 1e4)
        Scale-function rates (Table 6.1: 2.09 … 944).
    m : (float, float), default (1e-3, 1)
        Damage parameter :math:`m` (Table 6.1: 0.0195 … 0.0863).
    p : (float, float), default (0.05, 5)
        Damage exponent :math:`p` (Table 6.1: 0.32 … 0.76).
    strain_offset : (float, float), default (0, 0.05)
        Machine–specimen mismatch offset :math:`\epsilon_o` (Ch. 5.4.3: 1.2 %).
    """

    modulus: tuple[float, float] = (1e-6, 1e3)
    alpha: tuple[float, float] = (0.01, 30.0)
    gamma: tuple[float, float] = (1e-4, 1.0)
    s: tuple[float, float] = (1.0, 1e3)
    saturation: tuple[float, float] = (1.0, 1e3)
    beta_c: tuple[float, float] = (0.1, 1e4)
    beta_s: tuple[float, float] = (0.1, 1e4)
    m: tuple[float, float] = (1e-3, 1.0)
    p: tuple[float, float] = (0.05, 5.0)
    strain_offset: tuple[float, float] = (0.0, 0.05)

    def __post_init__(self) -> None:
        minimum = {"modulus": 0.0, "alpha": 0.0, "gamma": 0.0, "s": 1.0, "saturation": 1.0}
        for name, (low, high) in asdict(self).items():
            low, high = float(low), float(high)
            floor = minimum.get(name, 0.0)
            strict = name not in ("s", "saturation", "strain_offset")
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise MechanicsError(f"bounds.{name}: expected finite low < high, got {low, high}")
            if low < floor or (strict and low <= floor):
                relation = ">" if strict else ">="
                raise MechanicsError(f"bounds.{name}: lower bound must be {relation} {floor}")
            object.__setattr__(self, name, (low, high))

    def to_dict(self) -> dict[str, list[float]]:
        """The bounds as a JSON-compatible dict."""
        return {name: list(value) for name, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Sequence[float]]) -> CalibrationBounds:
        """Bounds from a (partial) dict as written by :meth:`to_dict`."""
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise MechanicsError(f"bounds: unknown field(s) {unknown}")
        return cls(**{name: tuple(value) for name, value in data.items()})


def _label(i: int, j: int, N: int, P: int) -> str:
    return f"{i}{j}" if max(N, P) < 10 else f"{i}_{j}"


@dataclass(frozen=True)
class ParameterSpace:
    r"""Map between the free vector of the optimiser and the model parameters.

    Parameters
    ----------
    M, N, P : int, default 1, 3, 1
        Ogden terms of the elastic branch, endochronic branches, terms per branch
        (``n_ogden``, ``n_branches``, ``n_branch_terms`` of :func:`mechanics.calibrate`).
        ``N = 0`` with ``damage=False`` is a pure Ogden material.
    damage : bool, default True
        Whether the damage parameters :math:`m, p` of Eq. 5.13 are fitted (otherwise
        inert).
    fit_offset : bool, default True
        Whether the machine–specimen mismatch offset :math:`\epsilon_o` is fitted (model
        strain :math:`\varepsilon - \epsilon_o`, stress 0 below :math:`\epsilon_o`);
        otherwise it is fixed at ``strain_offset``.
    strain_offset : float, default 0.0
        Value of :math:`\epsilon_o` when it is not fitted.
    alpha_signs : (M,) sequence of {+1, -1}, optional
        Sign of :math:`\alpha_k` per elastic term (default +1).
    branch_alpha_signs : (N, P) sequence of {+1, -1}, optional
        Sign of :math:`\alpha_{ij}` per branch term (default +1).
    bounds : CalibrationBounds or dict, optional
        Bounds (defaults: :class:`CalibrationBounds`; a dict as
        :meth:`CalibrationBounds.from_dict` reads it).

    Notes
    -----
    Free vector :math:`x` (names as in :attr:`free_names`): ``lg_G{k}``, ``a{k}`` per elastic
    term, ``lg_G{ij}``, ``a{ij}`` per branch term, ``u{j}`` per branch, then
    ``lg_s, lg_cs, lg_beta_c, lg_beta_s`` (when N > 0), ``lg_m, lg_p`` (with damage) and
    ``strain_offset`` (when fitted). See the module docstring for the maps.
    """

    M: int = 1
    N: int = 3
    P: int = 1
    damage: bool = True
    fit_offset: bool = True
    strain_offset: float = 0.0
    alpha_signs: tuple[int, ...] = ()
    branch_alpha_signs: tuple[tuple[int, ...], ...] = ()
    bounds: CalibrationBounds = field(default_factory=CalibrationBounds)

    def __post_init__(self) -> None:
        if self.bounds is None:
            object.__setattr__(self, "bounds", CalibrationBounds())
        elif isinstance(self.bounds, Mapping):
            object.__setattr__(self, "bounds", CalibrationBounds.from_dict(self.bounds))
        if int(self.M) != self.M or self.M < 1:
            raise MechanicsError(f"n_ogden: expected an integer M >= 1, got {self.M}")
        if int(self.N) != self.N or self.N < 0:
            raise MechanicsError(f"n_branches: expected an integer N >= 0, got {self.N}")
        if int(self.P) != self.P or (self.N > 0 and self.P < 1):
            raise MechanicsError(f"n_branch_terms: expected an integer P >= 1, got {self.P}")
        P = self.P if self.N else 0
        object.__setattr__(self, "P", int(P))
        signs = tuple(self.alpha_signs or ()) or (1,) * self.M
        branch_signs = tuple(tuple(row) for row in (self.branch_alpha_signs or ())) or (
            ((1,) * P,) * self.N
        )
        if len(signs) != self.M or any(v not in (1, -1) for v in signs):
            raise MechanicsError(f"alpha_signs: expected {self.M} values of +1 or -1, got {signs}")
        if len(branch_signs) != self.N or any(
            len(row) != P or any(v not in (1, -1) for v in row) for row in branch_signs
        ):
            raise MechanicsError(
                f"branch_alpha_signs: expected {self.N} rows of {P} values of +1 or -1, "
                f"got {branch_signs}"
            )
        if not self.fit_offset and not (0.0 <= self.strain_offset < 1.0):
            raise MechanicsError(
                f"strain_offset: expected 0 <= strain_offset < 1, got {self.strain_offset}"
            )
        object.__setattr__(self, "alpha_signs", signs)
        object.__setattr__(self, "branch_alpha_signs", branch_signs)
        object.__setattr__(self, "strain_offset", float(self.strain_offset))

    # -- names ---------------------------------------------------------------------------

    @property
    def branch_labels(self) -> list[tuple[int, int, str]]:
        """``(j, i, "ij")`` for each branch term, branch-major as in ``to_vector``."""
        return [
            (j, i, _label(i + 1, j + 1, self.N, self.P))
            for j in range(self.N)
            for i in range(self.P)
        ]

    @property
    def free_names(self) -> list[str]:
        """Names of the free (optimiser) variables, in vector order."""
        names = [f"lg_G{k + 1}" for k in range(self.M)] + [f"a{k + 1}" for k in range(self.M)]
        names += [f"lg_G{lab}" for *_, lab in self.branch_labels]
        names += [f"a{lab}" for *_, lab in self.branch_labels]
        names += [f"u{j + 1}" for j in range(self.N)]
        if self.N:
            names += ["lg_s", "lg_cs", "lg_beta_c", "lg_beta_s"]
        if self.damage:
            names += ["lg_m", "lg_p"]
        if self.fit_offset:
            names.append("strain_offset")
        return names

    @property
    def model_names(self) -> list[str]:
        """Names of the fitted model parameters (thesis symbols), in ``to_vector`` order,
        plus ``strain_offset`` when fitted; inert parameters are left out."""
        names = [f"mu_{k + 1}" for k in range(self.M)] + [f"alpha_{k + 1}" for k in range(self.M)]
        names += [f"mu_{lab}" for *_, lab in self.branch_labels]
        names += [f"alpha_{lab}" for *_, lab in self.branch_labels]
        names += [f"gamma_{j + 1}" for j in range(self.N)]
        if self.N:
            names += ["c", "s", "beta_c", "beta_s"]
        if self.damage:
            names += ["m", "p"]
        if self.fit_offset:
            names.append("strain_offset")
        return names

    @property
    def size(self) -> int:
        """Number of free variables."""
        return len(self.free_names)

    @property
    def modulus_slices(self) -> tuple[slice, slice]:
        """Slices of the elastic and the branch ``lg_G`` entries of the free vector."""
        n_branch = self.N * self.P
        return slice(0, self.M), slice(2 * self.M, 2 * self.M + n_branch)

    # -- bounds and starts ---------------------------------------------------------------

    def free_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the free vector."""
        b = self.bounds
        lg = np.log10
        pairs = [lg(b.modulus)] * self.M + [b.alpha] * self.M
        pairs += [lg(b.modulus)] * (self.N * self.P) + [b.alpha] * (self.N * self.P)
        pairs += [(0.0, 1.0)] * self.N
        if self.N:
            pairs += [lg(b.s), lg(b.saturation), lg(b.beta_c), lg(b.beta_s)]
        if self.damage:
            pairs += [lg(b.m), lg(b.p)]
        if self.fit_offset:
            pairs.append(b.strain_offset)
        array = np.array(pairs, dtype=float).reshape(-1, 2)
        return array[:, 0].copy(), array[:, 1].copy()

    def clip(self, x: np.ndarray) -> np.ndarray:
        """``x`` clipped into the bounds."""
        low, high = self.free_bounds()
        return np.clip(np.asarray(x, dtype=float), low, high)

    # -- maps ----------------------------------------------------------------------------

    def gammas(self, u: np.ndarray) -> np.ndarray:
        r"""Ordered :math:`\gamma_j` from the stick-breaking fractions :math:`u_j`."""
        low, high = np.log10(self.bounds.gamma)
        t = np.empty(len(u))
        previous = 0.0
        for j, u_j in enumerate(u):
            previous = previous + (1.0 - previous) * float(u_j)
            t[j] = previous
        return 10.0 ** (low + (high - low) * t)

    def unpack(self, x: np.ndarray) -> tuple[EndochronicParameters, float]:
        """Model parameters and strain offset :math:`\\epsilon_o` of a free vector."""
        x = np.asarray(x, dtype=float)
        M, N, P = self.M, self.N, self.P
        n = N * P
        G = 10.0 ** x[:M]
        alpha = x[M : 2 * M] * np.array(self.alpha_signs, dtype=float)
        Gb = 10.0 ** x[2 * M : 2 * M + n]
        signs = np.array(self.branch_alpha_signs, dtype=float).reshape(n)
        alpha_b = x[2 * M + n : 2 * M + 2 * n] * signs
        position = 2 * M + 2 * n
        gamma = self.gammas(x[position : position + N])
        position += N
        scalars = dict(_INERT)
        if N:
            lg_s, lg_cs, lg_bc, lg_bs = x[position : position + 4]
            position += 4
            scalars.update(
                s=10.0**lg_s, c=10.0 ** (lg_s + lg_cs), beta_c=10.0**lg_bc, beta_s=10.0**lg_bs
            )
        if self.damage:
            scalars.update(m=10.0 ** x[position], p=10.0 ** x[position + 1])
            position += 2
        offset = float(x[position]) if self.fit_offset else self.strain_offset
        params = EndochronicParameters(
            mu=2.0 * G / alpha,
            alpha=alpha,
            branch_mu=(2.0 * Gb / alpha_b).reshape(N, P),
            branch_alpha=alpha_b.reshape(N, P),
            gamma=gamma,
            damage=self.damage,
            **scalars,
        )
        return params, offset

    def model_vector(self, x: np.ndarray) -> np.ndarray:
        """Values of :attr:`model_names` for a free vector."""
        params, offset = self.unpack(x)
        values = dict(zip(_vector_names(params), params.to_vector(), strict=True))
        values["strain_offset"] = offset
        return np.array([values[name] for name in self.model_names])

    def pack(self, params: EndochronicParameters, strain_offset: float = 0.0) -> np.ndarray:
        """Free vector of given model parameters (inverse of :meth:`unpack`).

        Raises
        ------
        MechanicsError
            When the sizes, the signs of :math:`\\alpha` or the order of :math:`\\gamma_j`
            do not match this space.
        """
        if (params.M, params.N, params.P) != (self.M, self.N, self.P):
            raise MechanicsError(
                f"parameters: expected M, N, P = {self.M, self.N, self.P}, "
                f"got {params.M, params.N, params.P}"
            )
        alpha = np.array(params.alpha)
        alpha_b = np.ravel(params.branch_alpha)
        if np.any(np.sign(alpha) != self.alpha_signs) or np.any(
            np.sign(alpha_b) != np.ravel(self.branch_alpha_signs)
        ):
            raise MechanicsError("parameters: the signs of alpha differ from those of this space")
        gamma = np.array(params.gamma)
        if np.any(np.diff(gamma) < 0):
            raise MechanicsError(f"parameters: gamma must increase with j, got {gamma.tolist()}")
        G = np.array(params.mu) * alpha / 2.0
        Gb = np.ravel(params.branch_mu) * alpha_b / 2.0
        low, high = np.log10(self.bounds.gamma)
        t = (np.log10(gamma) - low) / (high - low)
        u = np.empty(self.N)
        previous = 0.0
        for j, t_j in enumerate(t):
            u[j] = 0.0 if previous >= 1.0 else (t_j - previous) / (1.0 - previous)
            previous = t_j
        pieces = [np.log10(G), np.abs(alpha), np.log10(Gb), np.abs(alpha_b), u]
        if self.N:
            pieces.append(np.log10([params.s, params.c / params.s, params.beta_c, params.beta_s]))
        if self.damage:
            pieces.append(np.log10([params.m, params.p]))
        if self.fit_offset:
            pieces.append([strain_offset])
        return np.concatenate(pieces).astype(float)

    def parameters(self, x: np.ndarray) -> lmfit.Parameters:
        """lmfit ``Parameters``: the free variables with their bounds, and the model
        parameters as expression constraints of them (same maps as :meth:`unpack`)."""
        low, high = self.free_bounds()
        params = lmfit.Parameters()
        for name, value, lo, hi in zip(self.free_names, x, low, high, strict=True):
            params.add(name, value=float(np.clip(value, lo, hi)), min=lo, max=hi)
        for k in range(self.M):
            sign = "" if self.alpha_signs[k] > 0 else "-"
            params.add(f"alpha_{k + 1}", expr=f"{sign}a{k + 1}")
            params.add(f"mu_{k + 1}", expr=f"2*10**lg_G{k + 1}/alpha_{k + 1}")
        for j, i, lab in self.branch_labels:
            sign = "" if self.branch_alpha_signs[j][i] > 0 else "-"
            params.add(f"alpha_{lab}", expr=f"{sign}a{lab}")
            params.add(f"mu_{lab}", expr=f"2*10**lg_G{lab}/alpha_{lab}")
        g_low, g_high = (float(v) for v in np.log10(self.bounds.gamma))
        previous = "0"
        for j in range(self.N):
            params.add(f"t{j + 1}", expr=f"{previous} + (1 - {previous})*u{j + 1}")
            params.add(f"gamma_{j + 1}", expr=f"10**({g_low!r} + {g_high - g_low!r}*t{j + 1})")
            previous = f"t{j + 1}"
        if self.N:
            params.add("s", expr="10**lg_s")
            params.add("c", expr="10**(lg_s + lg_cs)")
            params.add("beta_c", expr="10**lg_beta_c")
            params.add("beta_s", expr="10**lg_beta_s")
        if self.damage:
            params.add("m", expr="10**lg_m")
            params.add("p", expr="10**lg_p")
        return params

    def settings(self) -> dict[str, Any]:
        """JSON-compatible description of this space."""
        return {
            "n_ogden": self.M,
            "n_branches": self.N,
            "n_branch_terms": self.P,
            "damage": self.damage,
            "fit_offset": self.fit_offset,
            "strain_offset": self.strain_offset,
            "alpha_signs": list(self.alpha_signs),
            "branch_alpha_signs": [list(row) for row in self.branch_alpha_signs],
            "bounds": self.bounds.to_dict(),
        }

    @classmethod
    def from_settings(cls, data: Mapping[str, Any]) -> ParameterSpace:
        """Inverse of :meth:`settings`."""
        return cls(
            M=int(data["n_ogden"]),
            N=int(data["n_branches"]),
            P=int(data["n_branch_terms"]),
            damage=bool(data["damage"]),
            fit_offset=bool(data["fit_offset"]),
            strain_offset=float(data["strain_offset"]),
            alpha_signs=tuple(int(v) for v in data["alpha_signs"]),
            branch_alpha_signs=tuple(
                tuple(int(v) for v in row) for row in data["branch_alpha_signs"]
            ),
            bounds=CalibrationBounds.from_dict(data["bounds"]),
        )


def _vector_names(params: EndochronicParameters) -> list[str]:
    """Keys of ``params.to_vector()`` entries, thesis order (Ch. 5.4.2)."""
    N, P = params.N, params.P
    labels = [_label(i + 1, j + 1, N, P) for j in range(N) for i in range(P)]
    return [
        *(f"mu_{k + 1}" for k in range(params.M)),
        *(f"alpha_{k + 1}" for k in range(params.M)),
        *(f"mu_{lab}" for lab in labels),
        *(f"alpha_{lab}" for lab in labels),
        *(f"gamma_{j + 1}" for j in range(N)),
        "c",
        "s",
        "beta_c",
        "beta_s",
        "m",
        "p",
    ]
