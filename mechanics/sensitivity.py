r"""Sensitivity of the endochronic-damage response to its parameters (thesis Ch. 5.5).

:func:`one_at_a_time` repeats the study of Figs 5.4–5.6: each of the branch moduli
:math:`\mu^i_j`, threshold strains :math:`\gamma_j`, scale-function parameters
:math:`c, s, \beta_c, \beta_s` and damage parameters :math:`m, p` is decreased and increased
with all others fixed, and the stable cycle, the peak stress per cycle and the
loading–unloading response are recorded. :func:`sobol_indices` goes beyond the thesis with
variance-based first-order and total Sobol indices (SALib) of scalar outputs over a range
around the calibrated values.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from mechanics._errors import MechanicsError
from mechanics._parameters import EndochronicParameters
from mechanics._paths import cyclic_path, strain_path
from mechanics._uniaxial import simulate_uniaxial

__all__ = ["OUTPUTS", "perturbable", "one_at_a_time", "response_outputs", "sobol_indices"]

#: Scalar outputs of :func:`response_outputs` and :func:`sobol_indices`.
OUTPUTS = ("first_peak_MPa", "stabilized_peak_MPa", "cumulative_energy_MJ_m3", "residual_strain_1")


def perturbable(params: EndochronicParameters) -> list[str]:
    """Names of the parameters of Ch. 5.5: ``mu_i_j`` (branch modulus, all
    :math:`\\mu_{ij}` of branch j scaled together), ``gamma_j``, ``c``, ``s``, ``beta_c``,
    ``beta_s``, and ``m``, ``p`` with damage."""
    names = [f"mu_i_{j + 1}" for j in range(params.N)]
    names += [f"gamma_{j + 1}" for j in range(params.N)]
    if params.N:
        names += ["c", "s", "beta_c", "beta_s"]
    if params.damage:
        names += ["m", "p"]
    return names


def _current(params: EndochronicParameters, name: str) -> float:
    if name not in perturbable(params):
        raise MechanicsError(f"unknown parameter {name!r}; expected one of {perturbable(params)}")
    kind, _, index = name.rpartition("_") if name[-1].isdigit() else (name, "", "")
    if kind == "mu_i":
        return params.branch_moduli[int(index) - 1]
    if kind == "gamma":
        return params.gamma[int(index) - 1]
    return float(getattr(params, name))


def _with(params: EndochronicParameters, values: dict[str, float]) -> EndochronicParameters:
    """``params`` with the named parameters set (branch moduli by scaling their row)."""
    branch_mu = [list(row) for row in params.branch_mu]
    gamma = list(params.gamma)
    scalars = {}
    for name, value in values.items():
        if name.startswith("mu_i_"):
            j = int(name.rsplit("_", 1)[1]) - 1
            factor = value / params.branch_moduli[j]
            branch_mu[j] = [mu * factor for mu in branch_mu[j]]
        elif name.startswith("gamma_"):
            gamma[int(name.rsplit("_", 1)[1]) - 1] = value
        elif name in ("c", "s", "beta_c", "beta_s", "m", "p"):
            scalars[name] = value
        else:
            raise MechanicsError(
                f"unknown parameter {name!r}; expected one of {perturbable(params)}"
            )
    return dataclasses.replace(params, branch_mu=branch_mu, gamma=gamma, **scalars)


def response_outputs(
    params: EndochronicParameters,
    *,
    strain_max: float,
    strain_min: float,
    n_cycles: int = 20,
    step: float = 1e-3,
) -> dict[str, float]:
    r"""Scalar outputs of a cyclic test and of a loading–unloading test.

    Returns
    -------
    dict
        ``first_peak_MPa`` and ``stabilized_peak_MPa`` (peak stress of cycle 1 and of the
        last cycle), ``cumulative_energy_MJ_m3`` (dissipated energy summed over the cycles,
        :math:`\oint \sigma\,d\varepsilon` = loading minus unloading areas, DESIGN.md) and
        ``residual_strain_1`` (strain at which the stress vanishes on unloading from
        ``strain_max`` to 0, or 0 when it never does).
    """
    path = cyclic_path(strain_max, strain_min, n_cycles, step)
    stress = simulate_uniaxial(params, path)
    peaks = stress[np.isclose(path, strain_max, rtol=0.0, atol=1e-12)]
    energy = float(np.sum(0.5 * (stress[1:] + stress[:-1]) * np.diff(path)))
    unload = strain_path([strain_max, 0.0], step)
    s_unload = simulate_uniaxial(params, unload)
    top = int(np.argmax(unload))
    tail_strain, tail_stress = unload[top:], s_unload[top:]
    below = np.flatnonzero(tail_stress <= 0.0)
    if below.size and below[0] > 0:
        k = below[0]
        s0, s1 = tail_stress[k - 1], tail_stress[k]
        e0, e1 = tail_strain[k - 1], tail_strain[k]
        residual = float(e0 + (e1 - e0) * s0 / (s0 - s1))
    else:
        residual = 0.0
    return {
        "first_peak_MPa": float(peaks[0]),
        "stabilized_peak_MPa": float(peaks[-1]),
        "cumulative_energy_MJ_m3": energy,
        "residual_strain_1": residual,
    }


def one_at_a_time(
    params: EndochronicParameters,
    *,
    strain_max: float,
    strain_min: float,
    n_cycles: int = 20,
    relative_change: float = 0.25,
    names: Sequence[str] | None = None,
    step: float = 5e-4,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    r"""One-at-a-time perturbations of Ch. 5.5 (Figs 5.4–5.6).

    Each parameter is multiplied by :math:`1 - \delta`, 1 and :math:`1 + \delta`
    (:math:`s` is kept :math:`\ge 1`, Eq. 5.27), all others fixed.

    Parameters
    ----------
    params : EndochronicParameters
        Reference (calibrated) parameters.
    strain_max, strain_min : float
        Cyclic strain levels (e.g. 0.16 and 0.08 for 85-15, Ch. 4.3).
    n_cycles : int, default 20
    relative_change : float, default 0.25
        :math:`\delta`, in (0, 1).
    names : sequence of str, optional
        Parameters to perturb (default :func:`perturbable`).
    step : float, default 5e-4
        Strain increment of the simulated paths.

    Returns
    -------
    curves : pandas.DataFrame
        Columns ``parameter``, ``factor``, ``value``, ``response`` (``"stable_cycle"``: the
        last cycle, Fig. 5.4; ``"loading_unloading"``: 0 → strain_max → 0, Fig. 5.6),
        ``strain_1``, ``stress_MPa``.
    peaks : pandas.DataFrame
        Columns ``parameter``, ``factor``, ``value``, ``cycle``, ``peak_stress_MPa``
        (Fig. 5.5).
    """
    if not 0.0 < relative_change < 1.0:
        raise MechanicsError(f"relative_change: expected 0 < delta < 1, got {relative_change}")
    names = list(names) if names is not None else perturbable(params)
    path = cyclic_path(strain_max, strain_min, n_cycles, step)
    peak_index = np.flatnonzero(np.isclose(path, strain_max, rtol=0.0, atol=1e-12))
    last_start = int(np.flatnonzero(np.isclose(path, strain_min, rtol=0.0, atol=1e-12))[-2])
    unload = strain_path([strain_max, 0.0], step)
    curve_frames, peak_rows = [], []
    for name in names:
        reference = _current(params, name)
        for factor in (1.0 - relative_change, 1.0, 1.0 + relative_change):
            value = reference * factor
            if name == "s":
                value = min(max(value, 1.0), params.c)
            varied = _with(params, {name: value})
            stress = simulate_uniaxial(varied, path)
            stress_lu = simulate_uniaxial(varied, unload)
            for response, strain, sigma in (
                ("stable_cycle", path[last_start:], stress[last_start:]),
                ("loading_unloading", unload, stress_lu),
            ):
                curve_frames.append(
                    pd.DataFrame(
                        {
                            "parameter": name,
                            "factor": factor,
                            "value": value,
                            "response": response,
                            "strain_1": strain,
                            "stress_MPa": sigma,
                        }
                    )
                )
            for cycle, index in enumerate(peak_index, start=1):
                peak_rows.append(
                    {
                        "parameter": name,
                        "factor": factor,
                        "value": value,
                        "cycle": cycle,
                        "peak_stress_MPa": float(stress[index]),
                    }
                )
    return pd.concat(curve_frames, ignore_index=True), pd.DataFrame(peak_rows)


def sobol_indices(
    params: EndochronicParameters,
    *,
    strain_max: float,
    strain_min: float,
    n_cycles: int = 20,
    relative_range: float = 0.2,
    n_samples: int = 64,
    names: Sequence[str] | None = None,
    seed: int = 0,
    step: float = 1e-3,
) -> pd.DataFrame:
    r"""First-order and total Sobol indices of the :data:`OUTPUTS` (SALib, Saltelli).

    Every parameter of ``names`` (default :func:`perturbable`) is uniform in
    :math:`[(1 - r)v, (1 + r)v]` around its value :math:`v` (:math:`s \ge 1` kept); the
    others are fixed. ``n_samples`` (a power of 2) base samples give
    :math:`n(d + 2)` model runs of :func:`response_outputs`.

    Returns
    -------
    pandas.DataFrame
        Columns ``output``, ``parameter``, ``S1``, ``S1_conf``, ``ST``, ``ST_conf``.

    Notes
    -----
    .. math:: S_i = \frac{\mathrm{Var}_{x_i}(E[Y \mid x_i])}{\mathrm{Var}(Y)}, \qquad
              S_{T,i} = \frac{E_{x_{\sim i}}(\mathrm{Var}[Y \mid x_{\sim i}])}{\mathrm{Var}(Y)}

    estimated with the Saltelli/Jansen estimators of SALib (confidence: 95 % bootstrap).
    """
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    if n_samples < 2 or n_samples & (n_samples - 1):
        raise MechanicsError(f"n_samples: expected a power of 2, got {n_samples}")
    if not 0.0 < relative_range < 1.0:
        raise MechanicsError(f"relative_range: expected 0 < r < 1, got {relative_range}")
    names = list(names) if names is not None else perturbable(params)
    bounds = []
    for name in names:
        value = _current(params, name)
        low, high = value * (1.0 - relative_range), value * (1.0 + relative_range)
        if name == "s":
            low, high = max(low, 1.0), min(max(high, 1.0 + 1e-9), params.c)
        bounds.append([low, high])
    problem = {"num_vars": len(names), "names": names, "bounds": bounds}
    X = sample.sample(problem, n_samples, calc_second_order=False, seed=seed)
    Y = np.array(
        [
            list(
                response_outputs(
                    _with(params, dict(zip(names, row, strict=True))),
                    strain_max=strain_max,
                    strain_min=strain_min,
                    n_cycles=n_cycles,
                    step=step,
                ).values()
            )  # fmt: skip
            for row in X
        ]
    )
    rows = []
    for k, output in enumerate(OUTPUTS):
        y = Y[:, k]
        if not np.ptp(y) > 0.0 or not math.isfinite(float(np.var(y))):
            indices = {
                key: np.full(len(names), np.nan) for key in ("S1", "S1_conf", "ST", "ST_conf")
            }
        else:
            indices = analyze.analyze(problem, y, calc_second_order=False, seed=seed)
        for i, name in enumerate(names):
            rows.append(
                {
                    "output": output,
                    "parameter": name,
                    **{key: float(indices[key][i]) for key in ("S1", "S1_conf", "ST", "ST_conf")},
                }
            )
    return pd.DataFrame(rows)
