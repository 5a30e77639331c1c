"""The calibration stage (thesis Ch. 5.4–5.5, 6.2): fit, validation, sensitivity.

Each stage function reads the reduced test curves written by the test stage
(``<results>/tests/<test_id>/curve.nc``: ``strain_1`` and ``stress_MPa`` as measured) and
writes one output folder atomically, every file with its provenance. ``compax calibrate``,
``compax validate-calibration`` and ``compax sensitivity`` call :func:`calibrate_formulation`,
:func:`validate_calibration` and :func:`sensitivity_study`.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline._errors import InputError
from pipeline.config import WorkflowConfig
from pipeline.io import atomic_directory, provenance, write_csv_atomic, write_json_atomic
from pipeline.io._files import read_netcdf, read_text, reading

#: Fewest data points per free parameter that a calibration accepts without --force.
POINTS_PER_PARAMETER = 10

#: Test kinds that unload: damage (Eq. 5.13) and the endochronic branches act on unloading.
UNLOADING_KINDS = ("cyclic", "loading_unloading")


def settings(cfg: WorkflowConfig) -> dict[str, Any]:
    """The ``calibration:`` block of the config (its defaults filled in from the schema;
    :func:`pipeline.config.load_config` has refused unknown options)."""
    return copy.deepcopy(cfg.config["calibration"])


def formulation_tests(cfg: WorkflowConfig, formulation: str, kinds: list[str]) -> list[str]:
    """Ids of the virgin tests of a formulation with a kind in ``kinds``, sheet order."""
    if formulation not in cfg.formulations.get("formulations", {}):
        raise InputError(
            f"formulation '{formulation}' is not in the formulations file; expected one of "
            f"{sorted(cfg.formulations.get('formulations', {}))}",
            cfg.config["formulations"],
        )
    ids = []
    for test_id, row in cfg.tests.iterrows():
        specimen = cfg.specimen(row["specimen_id"])
        if (
            specimen["formulation"] == formulation
            and row["state"] == "virgin"
            and row["kind"] in kinds
        ):
            ids.append(str(test_id))
    return ids


def read_curve(results: Path, test_id: str) -> tuple[np.ndarray, np.ndarray, Path]:
    """Measured nominal strain and stress of a reduced test (``curve.nc``)."""
    path = results / "tests" / test_id / "curve.nc"
    if not path.is_file():
        raise InputError("reduced test curve not found (run the test stage first)", path)
    data = read_netcdf(path, f"the reduced curve of test '{test_id}'")
    for name in ("strain_1", "stress_MPa"):
        if name not in data:
            raise InputError(f"variable '{name}' missing; expected a reduced curve", path)
    strain = np.asarray(data["strain_1"].values, dtype=float)
    stress = np.asarray(data["stress_MPa"].values, dtype=float)
    if strain.size < 2 or not (np.all(np.isfinite(strain)) and np.all(np.isfinite(stress))):
        raise InputError("strain_1/stress_MPa: expected finite values, at least 2", path)
    return strain, stress, path


def _preset_branches(cfg: WorkflowConfig, formulation: str) -> int:
    from mechanics import presets

    entry = cfg.formulations["formulations"][formulation]
    return presets.load(entry["preset"]).N if entry.get("preset") else 3


def check_determined(
    cfg: WorkflowConfig, formulation: str, options: dict, n_branches: int, curves: dict
) -> None:
    """Refuse a fit that the data cannot determine (unless ``options["force"]``).

    A fit needs `POINTS_PER_PARAMETER` data points per free parameter, and a test that
    unloads (cyclic or loading-unloading) for the damage parameters and the endochronic
    branches: a monotonic loading alone cannot tell them from the elastic branch.

    Raises
    ------
    InputError
        Naming the config file, the formulation, the tests and the data that are needed.
    """
    from mechanics.calibration import ParameterSpace

    if options["force"]:
        return
    space = ParameterSpace(
        M=options["n_ogden"],
        N=n_branches,
        P=options["n_branch_terms"],
        damage=options["damage"],
        fit_offset=options["fit_offset"],
    )
    kinds = {cfg.test(t)["kind"] for t in curves}
    where = f"calibration of '{formulation}' on {', '.join(curves)}"
    unloading = [name for name, on in (("damage", options["damage"]), (
        "endochronic branches", n_branches > 0)) if on]  # fmt: skip
    if unloading and not kinds & set(UNLOADING_KINDS):
        raise InputError(
            f"{where}: {' and '.join(unloading)} cannot be identified from "
            f"{'/'.join(sorted(kinds))} tests alone; add a test that unloads ("
            f"{' or '.join(UNLOADING_KINDS)}) to calibration.fit_kinds, or set damage: false "
            "and n_branches: 0, or pass --force",
            cfg.path,
        )
    n_points = sum(strain.size for strain, _ in curves.values())
    needed = POINTS_PER_PARAMETER * space.size
    if n_points < needed:
        raise InputError(
            f"{where}: {n_points} data points for {space.size} free parameters; a fit needs "
            f"at least {needed} ({POINTS_PER_PARAMETER} per parameter): add tests or longer "
            "records, fit fewer parameters (n_ogden, n_branches, n_branch_terms, damage, "
            "fit_offset), or pass --force",
            cfg.path,
        )


def _cycle_table(
    cfg: WorkflowConfig, test_id: str, strain, stress, model, path: Path
) -> pd.DataFrame:
    from pipeline.mechanical import reduce_cycles

    row = cfg.test(test_id)
    try:
        measured = reduce_cycles(strain, stress, row["strain_max"], row["strain_min"])
        simulated = reduce_cycles(strain, model, row["strain_max"], row["strain_min"])
    except InputError as error:
        raise InputError(f"test '{test_id}': {error.problem}", path) from None
    table = measured.merge(simulated, on="cycle", suffixes=("", "_model"))
    table.insert(0, "test_id", test_id)
    return table


def calibrate_formulation(
    cfg: WorkflowConfig,
    formulation: str,
    results: str | Path,
    out_dir: str | Path,
    *,
    force: bool = False,
    progress: bool = False,
) -> tuple[Any, list[str], list[str]]:
    """Calibrate the model of one formulation (Eq. 5.41) and write its output folder.

    Fits the model jointly to the virgin tests of the formulation whose kind is in
    ``calibration.fit_kinds`` (cyclic + monotonic, Ch. 6.2) and writes ``result.json``,
    ``parameters.csv`` (Table 6.1 layout with standard errors), ``per_test.csv``,
    ``starts.csv``, ``curves.csv`` and ``cycles.csv`` (measured vs model per-cycle
    metrics, Fig. 5.3b-c) to ``out_dir``.

    Parameters
    ----------
    cfg : WorkflowConfig
    formulation : str
        Formulation name, e.g. ``"85-15"``.
    results : str or Path
        Results folder of the workflow (the test stage's ``tests/<test_id>/curve.nc``).
    out_dir : str or Path
        Output folder, written atomically.
    force : bool
        Fit even when the data cannot determine the model (as ``calibration.force``).
    progress : bool
        Show a progress bar.

    Returns
    -------
    result, tests, warnings
        The :class:`mechanics.calibration.CalibrationResult`, the ids of the fitted tests
        and the messages of the identifiability warnings raised by the fit.

    Raises
    ------
    InputError
        Unknown formulation, no test to fit, a missing or bad curve, or data that cannot
        determine the model (see :func:`check_determined`).
    """
    from mechanics.calibration import CalibrationTest, IdentifiabilityWarning, calibrate

    options = settings(cfg)
    results = Path(results)
    ids = formulation_tests(cfg, formulation, options["fit_kinds"])
    if not ids:
        raise InputError(
            f"no virgin test of formulation '{formulation}' with a kind in "
            f"{options['fit_kinds']} (calibration.fit_kinds)",
            cfg.config["tests"],
        )
    curves, tests, inputs = {}, [], []
    for test_id in ids:
        strain, stress, path = read_curve(results, test_id)
        curves[test_id] = (strain, stress)
        inputs.append(path)
        tests.append(CalibrationTest(strain, stress, name=test_id, kind=cfg.test(test_id)["kind"]))
    n_branches = options["n_branches"]
    if n_branches is None:
        n_branches = _preset_branches(cfg, formulation)
    options["force"] = options["force"] or force
    check_determined(cfg, formulation, options, n_branches, curves)
    record = provenance(inputs, {"calibration": options, "formulation": formulation})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        result = calibrate(
            tests,
            n_ogden=options["n_ogden"],
            n_branches=n_branches,
            n_branch_terms=options["n_branch_terms"],
            fit_offset=options["fit_offset"],
            damage=options["damage"],
            seed=options["seed"],
            n_starts=options["n_starts"],
            max_nfev=options["max_nfev"],
            strain_step=options["strain_step"],
            n_refine=options["n_refine"],
            refine_nfev=options["refine_nfev"],
            n_agree=options["n_agree"],
            workers=options["workers"],
            progress=progress,
            provenance=record,
        )
    with atomic_directory(Path(out_dir)) as tmp:
        write_json_atomic(tmp / "result.json", json.loads(result.to_json()))
        write_csv_atomic(tmp / "parameters.csv", result.table(), record)
        write_csv_atomic(tmp / "per_test.csv", result.per_test, record)
        write_csv_atomic(tmp / "starts.csv", result.starts, record)
        write_csv_atomic(tmp / "curves.csv", _curves(result, curves, cfg), record)
        cycles = [
            _cycle_table(cfg, t, *curves[t], result.simulate(curves[t][0]), path)
            for t, path in zip(ids, inputs, strict=True)
            if cfg.test(t)["kind"] == "cyclic"
        ]
        cycles_frame = pd.concat(cycles, ignore_index=True) if cycles else pd.DataFrame()
        write_csv_atomic(tmp / "cycles.csv", cycles_frame, record)
    return result, ids, [str(warning.message) for warning in caught]


def _curves(result, curves: dict, cfg: WorkflowConfig, step: float = 1e-3) -> pd.DataFrame:
    from mechanics.calibration import decimate

    frames = []
    for test_id, (strain, stress) in curves.items():
        model = result.simulate(strain)
        keep = decimate(strain, step)
        frames.append(
            pd.DataFrame(
                {
                    "test_id": test_id,
                    "kind": cfg.test(test_id)["kind"],
                    "strain_1": strain[keep],
                    "stress_MPa": stress[keep],
                    "model_stress_MPa": model[keep],
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def load_result(path: str | Path) -> tuple[Any, Path]:
    """A calibration written by :func:`calibrate_formulation` (``result.json``) and its path.

    Raises
    ------
    InputError
        The file cannot be read or is not a calibration result.
    """
    from mechanics.calibration import CalibrationResult

    path = Path(path)
    with reading(path, "a calibration result"):
        return CalibrationResult.from_json(read_text(path)), path


def validate_calibration(
    cfg: WorkflowConfig,
    formulation: str,
    results: str | Path,
    calibration: str | Path,
    out_dir: str | Path,
) -> list[str]:
    """Compare a calibration with the formulation's tests that it was not fitted to
    (Ch. 5.4.4).

    Simulates the virgin tests of the formulation whose kind is in
    ``calibration.validate_kinds`` and that the fit did not use, and writes
    ``validation.csv`` (RMSE, R² per test) and ``curves.csv`` to ``out_dir``. Returns the
    ids of the tests compared.
    """
    options = settings(cfg)
    result, result_path = load_result(calibration)
    used = {t["name"] for t in result.provenance.get("tests", [])}
    ids = [
        t for t in formulation_tests(cfg, formulation, options["validate_kinds"])
        if t not in used
    ]  # fmt: skip
    curves, inputs, rows = {}, [result_path], []
    for test_id in ids:
        strain, stress, path = read_curve(Path(results), test_id)
        curves[test_id] = (strain, stress)
        inputs.append(path)
        model = result.simulate(strain)
        error = model - stress
        peak = int(np.argmax(strain))
        unloading = slice(peak, None)
        total = float(np.sum((stress - stress.mean()) ** 2))
        rows.append(
            {
                "test_id": test_id,
                "kind": cfg.test(test_id)["kind"],
                "n_points": strain.size,
                "rmse_MPa": float(np.sqrt(np.mean(error**2))),
                "r2": 1.0 - float(error @ error) / total if total > 0 else float("nan"),
                "unloading_rmse_MPa": float(np.sqrt(np.mean(error[unloading] ** 2))),
                "max_stress_MPa": float(stress.max()),
                "model_max_stress_MPa": float(model.max()),
            }
        )
    record = provenance(inputs, {"calibration": options, "formulation": formulation})
    columns = ["test_id", "kind", "n_points", "rmse_MPa", "r2", "unloading_rmse_MPa",
               "max_stress_MPa", "model_max_stress_MPa"]  # fmt: skip
    with atomic_directory(Path(out_dir)) as tmp:
        write_csv_atomic(tmp / "validation.csv", pd.DataFrame(rows, columns=columns), record)
        frame = _curves(result, curves, cfg) if curves else pd.DataFrame(
            columns=["test_id", "kind", "strain_1", "stress_MPa", "model_stress_MPa"]
        )  # fmt: skip
        write_csv_atomic(tmp / "curves.csv", frame, record)
    return ids


def sensitivity_study(
    cfg: WorkflowConfig, formulation: str, calibration: str | Path, out_dir: str | Path
) -> pd.DataFrame:
    """One-at-a-time (Figs 5.4-5.6) and Sobol sensitivity of a calibration (Ch. 5.5).

    Perturbs the calibrated parameters one at a time and computes Sobol indices of the
    first and stabilized peak stress, the cumulative energy and the residual strain, on
    the strain levels of the formulation's first virgin cyclic test; writes
    ``oat_curves.csv``, ``oat_peaks.csv`` and ``sobol.csv`` to ``out_dir``. Returns the
    one-at-a-time peaks.
    """
    from mechanics.sensitivity import one_at_a_time, sobol_indices

    options = settings(cfg)["sensitivity"]
    result, result_path = load_result(calibration)
    ids = formulation_tests(cfg, formulation, ["cyclic"])
    if not ids:
        raise InputError(
            f"no virgin cyclic test of formulation '{formulation}' for the strain levels",
            cfg.config["tests"],
        )
    row = cfg.test(ids[0])
    levels = dict(
        strain_max=float(row["strain_max"]),
        strain_min=float(row["strain_min"]),
        n_cycles=int(row["n_cycles"]),
    )
    curves, peaks = one_at_a_time(
        result.parameters, relative_change=options["relative_change"], **levels
    )
    sobol = sobol_indices(
        result.parameters,
        relative_range=options["sobol_range"],
        n_samples=options["sobol_samples"],
        seed=settings(cfg)["seed"],
        **levels,
    )
    record = provenance([result_path], {"sensitivity": options, "levels": levels})
    with atomic_directory(Path(out_dir)) as tmp:
        write_csv_atomic(tmp / "oat_curves.csv", curves, record)
        write_csv_atomic(tmp / "oat_peaks.csv", peaks, record)
        write_csv_atomic(tmp / "sobol.csv", sobol, record)
    return peaks
