r"""FE-corrected calibration: recalibrate on data corrected for the platen constraint.

The homogeneous model behind Eq. 5.41 assumes that the nominal curve of a specimen is the
material curve. Between platens that hold its faces the specimen barrels, and the nominal
curve is stiffer than the material's. This module removes that bias from the data by the
ratio of the homogeneous to the finite-element model response and recalibrates, until the
parameters stop moving.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mechanics.calibration import CalibrationResult, CalibrationTest, Objective, decimate
from mechanics.calibration._trust import (
    covariance,
    finite_difference_jacobian,
    parameter_statistics,
    per_test_metrics,
)
from mechanics.fe._errors import IncrementError, SpecimenError
from mechanics.fe._mesh import specimen_mesh
from mechanics.fe._specimen import Platens, SpecimenOptions, simulate_specimen

__all__ = [
    "CorrectedCalibration",
    "CorrectionOptions",
    "fe_corrected_calibration",
    "response_ratio",
]


@dataclass(frozen=True)
class CorrectionOptions:
    """Options of :func:`fe_corrected_calibration` and :func:`response_ratio`.

    Attributes
    ----------
    platens : {"bonded", "frictionless"}, default "bonded"
        Platen condition of the FE model whose bias is removed.
    n_radial, n_axial : int, default 4
        Cells of :func:`mechanics.fe.specimen_mesh` along the radius and the half height.
    grading : float, default 1.0
        Cell-size grading towards the platen corner (:func:`mechanics.fe.specimen_mesh`).
    strain_step : float, default 0.004
        Strain travel between the FE increments: the model path is thinned with
        :func:`mechanics.calibration.decimate` (reversals kept) before it is simulated.
    rtol : float, default 0.01
        Stop when every fitted parameter changed by less than this fraction of its value.
    max_iterations : int, default 4
        Recalibrations at most; the result says whether the rule was met by then.
    ratio_floor : float, default 0.01
        Where the FE stress is below this fraction of its largest value (the toe, points
        near zero stress) the ratio is not defined well and is taken as 1.
    max_deviation : float, default 0.25
        The correction stops, not converged, when the ratio departs from 1 by more than
        this fraction at any point of significant stress: the FE specimen then responds
        differently in kind (it localises), not by a bias that scaling the data removes.
    truncation : float, default 1e-4
        Singular values of the calibration's Jacobian below this fraction of the largest
        are directions the data do not determine; the correction does not move them.
    specimen : SpecimenOptions, optional
        Bulk modulus and Newton settings of the FE model.
    """

    platens: Platens = "bonded"
    n_radial: int = 4
    n_axial: int = 4
    grading: float = 1.0
    strain_step: float = 0.004
    rtol: float = 0.01
    max_iterations: int = 4
    ratio_floor: float = 0.01
    max_deviation: float = 0.25
    truncation: float = 1e-4
    specimen: SpecimenOptions | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.strain_step) and self.strain_step > 0.0):
            raise SpecimenError(
                f"options.strain_step: expected a positive strain, got {self.strain_step!r}"
            )
        if not (math.isfinite(self.rtol) and self.rtol > 0.0):
            raise SpecimenError(f"options.rtol: expected a positive fraction, got {self.rtol!r}")
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise SpecimenError(
                f"options.max_iterations: expected a positive integer, got {self.max_iterations!r}"
            )
        if not (math.isfinite(self.max_deviation) and self.max_deviation > 0.0):
            raise SpecimenError(
                f"options.max_deviation: expected a positive fraction, got {self.max_deviation!r}"
            )
        if not (math.isfinite(self.truncation) and 0.0 < self.truncation < 1.0):
            raise SpecimenError(
                f"options.truncation: expected a fraction in (0, 1), got {self.truncation!r}"
            )
        if not 0.0 <= self.ratio_floor < 1.0:
            raise SpecimenError(
                f"options.ratio_floor: expected a fraction in [0, 1), got {self.ratio_floor!r}"
            )


@dataclass(frozen=True, eq=False)
class CorrectedCalibration:
    r"""Result of :func:`fe_corrected_calibration`.

    Attributes
    ----------
    initial : CalibrationResult
        The calibration on the measured data (the homogeneous assumption; iteration 0).
    final : CalibrationResult
        The calibration on the data of the last correction.
    history : pandas.DataFrame
        One row per iteration (0 is ``initial``) and fitted parameter: ``iteration``,
        ``parameter``, ``value``, ``stderr``, ``relative_change`` (against the previous
        iteration; NaN at 0), ``rmse_MPa`` of that calibration.
    converged : bool
        Whether every parameter changed by less than ``options.rtol`` in the last
        iteration.
    ratios : dict of str to ndarray
        Per test name, the last correction factor
        :math:`\sigma_\mathrm{hom}/\sigma_\mathrm{FE}` on the measured points.
    reason : str
        Why the iteration stopped: ``"converged"``, ``"max_iterations"`` or
        ``"deviation"`` (the ratio left ``1 ± options.max_deviation``).
    """

    initial: CalibrationResult
    final: CalibrationResult
    history: pd.DataFrame
    converged: bool
    ratios: dict[str, np.ndarray] = field(repr=False)
    reason: str = "converged"

    @property
    def n_iterations(self) -> int:
        """Recalibrations done."""
        return int(self.history["iteration"].max())

    def table(self) -> pd.DataFrame:
        """Uncorrected and corrected values with their standard errors, per parameter.

        Columns ``parameter``, ``uncorrected``, ``uncorrected_stderr``, ``corrected``,
        ``corrected_stderr``, ``change_pct`` (corrected − uncorrected, % of uncorrected).
        """
        first = self.history[self.history["iteration"] == 0].set_index("parameter")
        last = self.history[self.history["iteration"] == self.n_iterations].set_index("parameter")
        with np.errstate(invalid="ignore", divide="ignore"):
            change = 100.0 * (last["value"] - first["value"]) / first["value"].abs()
        return pd.DataFrame(
            {
                "parameter": first.index,
                "uncorrected": first["value"].to_numpy(),
                "uncorrected_stderr": first["stderr"].to_numpy(),
                "corrected": last["value"].to_numpy(),
                "corrected_stderr": last["stderr"].to_numpy(),
                "change_pct": change.to_numpy(),
            }
        )


def _parameters(result: CalibrationResult) -> dict[str, float]:
    space = result.space
    x = np.array([result.free_vector[name] for name in space.free_names])
    return dict(zip(space.model_names, map(float, space.model_vector(x)), strict=True))


def response_ratio(
    result: CalibrationResult,
    strain: np.ndarray,
    *,
    height_mm: float,
    diameter_mm: float,
    options: CorrectionOptions | None = None,
    progress: bool = False,
) -> np.ndarray:
    r"""Ratio of the homogeneous to the FE model stress along a measured strain path.

    Parameters
    ----------
    result : CalibrationResult
        Parameters and fitted offset :math:`\epsilon_o` of the model.
    strain : (n,) float ndarray
        Measured nominal strain of a test (offset not removed).
    height_mm, diameter_mm : float
        Specimen height and diameter.
    options : CorrectionOptions, optional
    progress : bool, default False
        Progress bar of the FE run.

    Returns
    -------
    (n,) float ndarray
        :math:`r = \sigma_\mathrm{hom}/\sigma_\mathrm{FE}` at every measured point; 1 in
        the toe :math:`\varepsilon \le \epsilon_o` and where :math:`\sigma_\mathrm{FE}`
        is below ``options.ratio_floor`` of its largest value.

    Notes
    -----
    Both responses are taken on the model's strain path
    :math:`\varepsilon_m = \max(\varepsilon - \epsilon_o, 0)` (Ch. 5.4.2), thinned to
    ``options.strain_step`` of travel with its reversals kept; the homogeneous one with
    :func:`mechanics.material.homogeneous_uniaxial` of the same 3D material and the same
    increments as the FE model, so that the ratio carries the platen constraint only.
    The ratio is interpolated to the measured points by sample index, which follows the
    path through its reversals.
    """
    from mechanics.material import EndochronicDamage, homogeneous_uniaxial

    options = CorrectionOptions() if options is None else options
    strain = np.asarray(strain, dtype=float)
    model = np.maximum(strain - result.strain_offset, 0.0)
    keep = decimate(model, options.strain_step)
    path = model[keep]
    material = EndochronicDamage(result.parameters, bulk_modulus=0.0)
    mesh = specimen_mesh(
        height_mm,
        diameter_mm,
        n_radial=options.n_radial,
        n_axial=options.n_axial,
        grading=options.grading,
    )
    fe = (
        simulate_specimen(
            material,
            path,
            height_mm=height_mm,
            diameter_mm=diameter_mm,
            platens=options.platens,
            mesh=mesh,
            options=options.specimen,
            progress=progress,
        )
        .curve["stress_MPa"]
        .values
    )
    homogeneous = homogeneous_uniaxial(material, path)
    floor = options.ratio_floor * np.max(np.abs(fe))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.abs(fe) > floor, homogeneous / fe, 1.0)
    out = np.interp(np.arange(strain.size), keep, ratio)
    out[strain <= result.strain_offset] = 1.0
    return out


def _result_at(
    previous: CalibrationResult, tests: Sequence[CalibrationTest], x: np.ndarray
) -> CalibrationResult:
    """``previous`` moved to the free vector ``x`` on ``tests``: its parameters, residual,
    covariance, propagated standard errors and per-test metrics, computed as
    :func:`mechanics.calibrate` computes them at its optimum."""
    space = previous.space
    elastic = previous.settings.get("initial_internal_stress", "zero") == "elastic"
    objective = Objective(list(tests), space, elastic)
    cov_free, _, _, _ = covariance(objective, x)
    names, _, stderr, corr = parameter_statistics(space, x, cov_free)
    params, offset = space.unpack(x)
    mse = objective.mse(x)
    return dataclasses.replace(
        previous,
        parameters=params,
        strain_offset=offset,
        rmse=float(np.sqrt(mse)),
        stderr=dict(zip(names, map(float, stderr), strict=True)),
        correlation=pd.DataFrame(corr, index=space.model_names, columns=space.model_names),
        per_test=per_test_metrics(objective, x),
        warnings=(),
        free_vector=dict(zip(space.free_names, map(float, x), strict=True)),
        wall_time_s=math.nan,
    )


class _LinearResponse:
    r"""Change of a least-squares optimum with its data, to first order.

    At the optimum :math:`x_0` of :math:`\min_x \|r(x)\|^2`, :math:`r = \sqrt w\,
    (\sigma(x) - T)` (Eq. 5.41), a change :math:`\Delta T` of the data moves the optimum by

    .. math:: \Delta x = J^{+}\, \sqrt w\, \Delta T, \qquad J = \partial r/\partial x
              = U S V^T, \quad J^{+} = V_k S_k^{-1} U_k^T,

    the pseudo-inverse truncated to the singular values above ``truncation`` times the
    largest. Directions the data do not determine (the strongly correlated parameters of
    the endochronic branches and the scale function) do not move, so that the change
    measures the correction and not a slide along a flat valley of the misfit, which a
    new fit from the previous optimum shows for these parameters.
    """

    def __init__(self, initial: CalibrationResult, tests, truncation: float) -> None:
        space = initial.space
        elastic = initial.settings.get("initial_internal_stress", "zero") == "elastic"
        self.objective = Objective(list(tests), space, elastic)
        self.x0 = np.array([initial.free_vector[name] for name in space.free_names])
        self.low, self.high = space.free_bounds()
        jac = finite_difference_jacobian(self.objective.residual, self.x0, self.low, self.high)
        u, singular, vt = np.linalg.svd(jac, full_matrices=False)
        keep = singular > truncation * singular.max(initial=0.0)
        self.rank = int(keep.sum())
        self._u, self._s, self._vt = u[:, keep], singular[keep], vt[keep]

    def optimum(self, corrected: Sequence[CalibrationTest]) -> np.ndarray:
        """Free vector of the optimum on the ``corrected`` data (same tests, new stress)."""
        weights = self.objective.sqrt_weights
        delta = np.concatenate(
            [
                w * (new.stress - old.stress)
                for w, new, old in zip(weights, corrected, self.objective.tests, strict=True)
            ]
        )
        step = self._vt.T @ ((self._u.T @ delta) / self._s)
        return np.clip(self.x0 + step, self.low, self.high)


def fe_corrected_calibration(
    tests: Sequence[CalibrationTest],
    geometry: Mapping[str, tuple[float, float]],
    initial: CalibrationResult,
    *,
    options: CorrectionOptions | None = None,
    progress: bool = False,
    on_iteration: Callable[[int, CalibrationResult], None] | None = None,
) -> CorrectedCalibration:
    r"""Calibrate on data corrected by the homogeneous-to-FE response ratio, to a fixed point.

    Parameters
    ----------
    tests : sequence of CalibrationTest
        The measured tests of the calibration (named, as in ``initial``).
    geometry : mapping of test name to (height_mm, diameter_mm)
        Specimen of each test.
    initial : CalibrationResult
        ``mechanics.calibrate(tests, ...)``: the uncorrected calibration.
    options : CorrectionOptions, optional
    progress : bool, default False
        Progress bars of the FE runs.
    on_iteration : callable, optional
        Called as ``on_iteration(k, result)`` after calibration ``k``.

    Returns
    -------
    CorrectedCalibration

    Notes
    -----
    With :math:`\mathbf v_k` the parameters of calibration :math:`k` (:math:`k = 0` on the
    measured data :math:`T^\mathrm{exp}`), each iteration corrects every test

    .. math:: T^{(k+1)}_n = T^\mathrm{exp}_n\,
              \frac{\sigma_\mathrm{hom}(\varepsilon_n; \mathbf v_k)}
                   {\sigma_\mathrm{FE}(\varepsilon_n; \mathbf v_k)}

    (:func:`response_ratio`) and finds :math:`\mathbf v_{k+1}`, the optimum of Eq. 5.41 on
    :math:`T^{(k+1)}`, as the linear response of the uncorrected optimum to the change of
    its data (:class:`_LinearResponse`: a truncated Gauss–Newton step from
    :math:`\mathbf v_0`, which leaves the directions the data do not determine where they
    are). It stops when :math:`|v_{k+1,i} - v_{k,i}| < \mathrm{rtol}\,|v_{k,i}|` for every
    fitted parameter :math:`i` (``strain_offset`` included), or after
    ``options.max_iterations`` corrections (not converged), or as soon as a ratio leaves
    :math:`1 \pm` ``options.max_deviation`` (not converged: a specimen whose strain
    localises between bonded platens is not a biased homogeneous test, and scaling its data
    by a factor of 2–4 only drives the parameters to their bounds). At the fixed point the FE model
    with :math:`\mathbf v` reproduces the measured curve as well as the homogeneous model
    reproduces the corrected one. A new fit at every iteration (a multi-start, or a local
    fit from the previous optimum) does not meet a 1 % rule: for the poorly identified
    parameters it slides along a flat valley of the misfit by more than the correction.
    """
    options = CorrectionOptions() if options is None else options
    missing = [t.name for t in tests if t.name not in geometry]
    if missing:
        raise SpecimenError(f"geometry: expected height and diameter of tests {missing}")
    rows = []
    response = _LinearResponse(initial, tests, options.truncation)
    previous, result = None, initial
    ratios: dict[str, np.ndarray] = {}
    converged = False
    reason = "max_iterations"
    for k in range(options.max_iterations + 1):
        values = _parameters(result)
        stderr = result.stderr
        for name, value in values.items():
            change = (
                math.nan if previous is None else abs(value - previous[name]) / abs(previous[name])
            )
            rows.append(
                {
                    "iteration": k,
                    "parameter": name,
                    "value": value,
                    "stderr": stderr.get(name, math.nan),
                    "relative_change": change,
                    "rmse_MPa": result.rmse,
                }
            )
        if on_iteration is not None:
            on_iteration(k, result)
        if previous is not None and all(
            abs(values[n] - previous[n]) < options.rtol * abs(previous[n]) for n in values
        ):
            converged, reason = True, "converged"
            break
        if k == options.max_iterations:
            break
        corrected = []
        for test in tests:
            height, diameter = geometry[test.name]
            try:
                ratio = response_ratio(
                    result,
                    test.strain,
                    height_mm=height,
                    diameter_mm=diameter,
                    options=options,
                    progress=progress,
                )
            except IncrementError as error:
                raise IncrementError(
                    f"test '{test.name}' (iteration {k + 1} of the correction): {error}",
                    increment=error.increment,
                    strain=error.strain,
                    residual=error.residual,
                ) from error
            ratios[test.name] = ratio
            corrected.append(
                CalibrationTest(
                    test.strain, test.stress * ratio, test.weight, test.name, test.kind
                )
            )
        if any(np.max(np.abs(r - 1.0)) > options.max_deviation for r in ratios.values()):
            reason = "deviation"
            break
        previous = values
        result = _result_at(initial, corrected, response.optimum(corrected))
    return CorrectedCalibration(
        initial=initial,
        final=result,
        history=pd.DataFrame(rows),
        converged=converged,
        ratios=ratios,
        reason=reason,
    )
