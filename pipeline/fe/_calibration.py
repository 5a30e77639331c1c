"""FE-corrected calibration of a formulation: the workflow's tests and calibration settings."""

from __future__ import annotations

import hashlib
from pathlib import Path

from mechanics.calibration import CalibrationResult, CalibrationTest
from mechanics.fe import CorrectedCalibration, CorrectionOptions, fe_corrected_calibration
from pipeline._errors import InputError
from pipeline.calibration import read_curve
from pipeline.config import WorkflowConfig
from pipeline.fe._settings import specimen_size


def calibration_tests(
    cfg: WorkflowConfig, results: Path, initial: CalibrationResult, source: Path
) -> tuple[list[CalibrationTest], dict[str, tuple[float, float]], list[Path]]:
    """The tests a calibration was fitted to, read again from the test stage's curves.

    Parameters
    ----------
    cfg : WorkflowConfig
    results : Path
        Results folder of the workflow (``<results>/tests/<test_id>/curve.nc``).
    initial : CalibrationResult
        The calibration (``compax calibrate``); its provenance names its tests and the
        SHA-256 of their data.
    source : Path
        The calibration's file, named in errors.

    Returns
    -------
    tests, geometry, inputs
        The tests (as :func:`pipeline.calibration.read_curve` reads them for
        ``compax calibrate``), each test's specimen (height, diameter) in mm, and the
        curve files read.

    Raises
    ------
    InputError
        The calibration names no tests, or a curve differs from the one it was fitted to.
    """
    records = initial.provenance.get("tests") or []
    if not records:
        raise InputError("provenance.tests: expected the tests of the calibration", source)
    tests, geometry, inputs = [], {}, []
    for record in records:
        name = str(record["name"])
        strain, stress, path = read_curve(results, name)
        digest = hashlib.sha256(strain.tobytes() + stress.tobytes()).hexdigest()
        if digest != record.get("sha256"):
            raise InputError(
                f"test '{name}': the curve is not the one the calibration was fitted to "
                "(rerun compax calibrate)",
                path,
            )
        tests.append(CalibrationTest(strain, stress, record["weight"], name, record["kind"]))
        geometry[name] = specimen_size(cfg, name)
        inputs.append(path)
    return tests, geometry, inputs


def corrected_calibration(
    cfg: WorkflowConfig,
    results: Path,
    initial: CalibrationResult,
    source: Path,
    options: CorrectionOptions,
    *,
    progress: bool = False,
) -> tuple[CorrectedCalibration, list[Path]]:
    """FE-corrected calibration (:func:`mechanics.fe.fe_corrected_calibration`) of the tests
    of ``initial``, each on its own specimen; returns it and the curves read."""
    tests, geometry, inputs = calibration_tests(cfg, results, initial, source)
    corrected = fe_corrected_calibration(
        tests, geometry, initial, options=options, progress=progress
    )
    return corrected, inputs
