"""The outcome of a calibration: :class:`CalibrationResult`."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from mechanics._errors import MechanicsError
from mechanics._kernel import uniaxial_stress
from mechanics._parameters import EndochronicParameters
from mechanics.calibration._objective import model_strain
from mechanics.calibration._space import ParameterSpace

FORMAT = "compax.calibration/1"


@dataclass(frozen=True)
class CalibrationResult:
    r"""Calibrated parameters of the endochronic-damage model and how far to trust them.

    Attributes
    ----------
    parameters : EndochronicParameters
        Best parameters found.
    strain_offset : float
        Machine–specimen mismatch offset :math:`\epsilon_o` (fitted or fixed).
    rmse : float
        Root of the weighted mean squared error of Eq. 5.41 on the full-resolution tests,
        MPa.
    stderr : dict of str to float
        Standard errors from the Jacobian at the optimum, of the fitted model parameters
        (``mu_1``, ``alpha_1``, ``mu_11``, …, ``gamma_1``, …, ``c``, ``s``, ``beta_c``,
        ``beta_s``, ``m``, ``p``, ``strain_offset``) and of the derived quantities
        ``mu_e`` (Eq. 5.12), ``mu_i_j`` (Eq. 5.24), ``mu_total`` and ``c_over_s``.
    correlation : pandas.DataFrame
        Correlation matrix of the fitted model parameters.
    per_test : pandas.DataFrame
        One row per test: ``test``, ``kind``, ``n_points``, ``weight``, ``rmse_MPa``, ``r2``,
        ``max_stress_MPa``, ``model_max_stress_MPa``.
    starts : pandas.DataFrame
        One row per local run: ``start``, ``stage`` (``"start"``/``"refine"``/``"evolution"``),
        ``rmse_MPa`` (on the fit resolution), ``nfev``, ``success``, ``in_best_basin``.
    warnings : tuple of str
        Parameters the data cannot identify (relative standard error > 100 %, a pair with
        :math:`|\rho| > 0.99`, or ending at a bound).
    settings : dict
        Every option of the call (sizes, bounds, strategy, seed, budgets).
    provenance : dict
        Software, and for each test its name, kind, size and SHA-256 of its data, plus
        what the caller passed.
    n_evaluations : int
        Model evaluations (each: every test once), all stages and workers.
    free_vector : dict of str to float
        The optimiser's variables at the optimum (see :class:`ParameterSpace`).
    wall_time_s : float
        Wall time of the call (not written by :meth:`to_json`, so that reruns of a
        workflow are byte-identical).
    """

    parameters: EndochronicParameters
    strain_offset: float
    rmse: float
    stderr: dict[str, float]
    correlation: pd.DataFrame
    per_test: pd.DataFrame
    starts: pd.DataFrame
    warnings: tuple[str, ...]
    settings: dict[str, Any]
    provenance: dict[str, Any]
    n_evaluations: int
    free_vector: dict[str, float]
    wall_time_s: float = field(default=float("nan"), compare=False)

    # -- derived -------------------------------------------------------------------------

    @property
    def agreement(self) -> float:
        """Fraction of the multi-start runs that ended in the best basin."""
        starts = self.starts[self.starts["stage"] == "start"]
        return float(starts["in_best_basin"].mean()) if len(starts) else float("nan")

    @property
    def evaluation_rate(self) -> float:
        """Model evaluations per second of wall time."""
        return self.n_evaluations / self.wall_time_s

    @property
    def space(self) -> ParameterSpace:
        """The parameter space of the fit."""
        return ParameterSpace.from_settings(self.settings["space"])

    def simulate(self, strain: ArrayLike) -> np.ndarray:
        r"""Model nominal stress along a *measured* strain path (the offset
        :math:`\epsilon_o` is applied and the toe has zero stress), MPa."""
        strain = np.asarray(strain, dtype=float)
        lam3, toe = model_strain(strain, self.strain_offset)
        out = np.empty_like(lam3)
        elastic = self.settings.get("initial_internal_stress", "zero") == "elastic"
        params = self.parameters
        uniaxial_stress(lam3, *params.kernel_arguments(), params.damage, elastic, out)
        out[toe] = 0.0
        return out

    def table(self) -> pd.DataFrame:
        """Parameters and derived quantities laid out like Table 6.1.

        Columns ``group``, ``symbol`` (name), ``value``, ``stderr``, ``unit``.
        """
        p = self.parameters
        rows: list[tuple[str, str, float, str]] = []
        for k in range(p.M):
            rows += [
                ("Elastic branch", f"mu_{k + 1}", p.mu[k], "MPa"),
                ("Elastic branch", f"alpha_{k + 1}", p.alpha[k], ""),
            ]
        rows.append(("Elastic branch", "mu_e", p.ground_state_modulus, "MPa"))
        space = self.space
        for j in range(p.N):
            group = f"Endochronic branch {j + 1}"
            for jj, i, lab in space.branch_labels:
                if jj == j:
                    rows += [
                        (group, f"mu_{lab}", p.branch_mu[j][i], "MPa"),
                        (group, f"alpha_{lab}", p.branch_alpha[j][i], ""),
                    ]
            rows += [
                (group, f"mu_i_{j + 1}", p.branch_moduli[j], "MPa"),
                (group, f"gamma_{j + 1}", p.gamma[j], ""),
            ]
        if p.N:
            rows += [("Material scale function", name, getattr(p, name), "") for name in
                     ("c", "s", "beta_c", "beta_s")]  # fmt: skip
            rows.append(("Material scale function", "c_over_s", p.stabilized_saturation, ""))
        if p.damage:
            rows += [("Isotropic damage", "m", p.m, ""), ("Isotropic damage", "p", p.p, "")]
        rows.append(("Total", "mu_total", p.total_stiffness, "MPa"))
        rows.append(("Mismatch", "strain_offset", self.strain_offset, ""))
        frame = pd.DataFrame(rows, columns=["group", "symbol", "value", "unit"])
        frame.insert(3, "stderr", [self.stderr.get(name, float("nan")) for name in frame.symbol])
        return frame

    # -- JSON ----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (without the wall time)."""
        return {
            "format": FORMAT,
            "parameters": self.parameters.to_dict(),
            "strain_offset": self.strain_offset,
            "rmse_MPa": self.rmse,
            "stderr": {k: _number(v) for k, v in self.stderr.items()},
            "correlation": {
                "names": list(self.correlation.columns),
                "matrix": [[_number(v) for v in row] for row in self.correlation.to_numpy()],
            },
            "per_test": _records(self.per_test),
            "starts": _records(self.starts),
            "warnings": list(self.warnings),
            "settings": self.settings,
            "provenance": self.provenance,
            "n_evaluations": self.n_evaluations,
            "free_vector": self.free_vector,
        }

    def to_json(self, indent: int | None = 2) -> str:
        """JSON text, keys sorted; floats round-trip exactly, non-finite ones as null."""
        return json.dumps(self.to_dict(), indent=indent, sort_keys=True, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> CalibrationResult:
        """A result from JSON text written by :meth:`to_json`.

        Raises
        ------
        MechanicsError
            For invalid JSON or a document of another format.
        """
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise MechanicsError(f"calibration result: invalid JSON ({error})") from error
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise MechanicsError(f"calibration result: expected a document of format {FORMAT!r}")
        names = data["correlation"]["names"]
        matrix = np.array(data["correlation"]["matrix"], dtype=float).reshape(
            len(names), len(names)
        )
        return cls(
            parameters=EndochronicParameters.from_dict(data["parameters"]),
            strain_offset=float(data["strain_offset"]),
            rmse=float(data["rmse_MPa"]),
            stderr={k: _float(v) for k, v in data["stderr"].items()},
            correlation=pd.DataFrame(matrix, index=names, columns=names),
            per_test=pd.DataFrame.from_records(data["per_test"]),
            starts=pd.DataFrame.from_records(data["starts"]),
            warnings=tuple(data["warnings"]),
            settings=data["settings"],
            provenance=data["provenance"],
            n_evaluations=int(data["n_evaluations"]),
            free_vector={k: float(v) for k, v in data["free_vector"].items()},
        )


def _number(value: float) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None


def _float(value: float | None) -> float:
    return float("nan") if value is None else float(value)


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    records = []
    for row in frame.to_dict(orient="records"):
        clean = {}
        for key, value in row.items():
            if isinstance(value, np.generic):
                value = value.item()
            if isinstance(value, float) and not np.isfinite(value):
                value = None
            clean[key] = value
        records.append(clean)
    return records
