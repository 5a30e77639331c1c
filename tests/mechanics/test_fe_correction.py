"""FE-corrected calibration (issue 21 item 4) on synthetic tests with known ground truth."""

from __future__ import annotations

import numpy as np
import pytest

import mechanics
from mechanics import fe
from mechanics.calibration import CalibrationTest
from mechanics.fe._correction import _LinearResponse
from mechanics.material import EndochronicDamage

H0, D0 = 27.0, 25.7
TRUTH = mechanics.presets.load("85-15")
# Two cycles below the ultimate stress of 85-15 (at 14 %, where the material softens and a
# bonded FE solution may localise), coarse enough for a 4 x 4 mesh in a few seconds.
STRAIN = mechanics.cyclic_path(0.10, 0.05, n_cycles=2, step=5e-3)
OPTIONS = fe.CorrectionOptions(n_radial=4, n_axial=4, strain_step=5e-3, max_iterations=4)


@pytest.fixture(scope="module")
def bonded_test():
    """The 'measured' test: the bonded-platen FE response of the true material."""
    run = fe.simulate_specimen(
        EndochronicDamage(TRUTH, bulk_modulus=0.0),
        STRAIN,
        height_mm=H0,
        diameter_mm=D0,
        platens="bonded",
        mesh=fe.specimen_mesh(H0, D0, n_radial=4, n_axial=4),
        progress=False,
    )
    return CalibrationTest(STRAIN, run.curve["stress_MPa"].values, 1.0, "t1", "cyclic")


@pytest.fixture(scope="module")
def uncorrected(bonded_test):
    """The homogeneous calibration of the bonded data (N = 3 like the preset)."""
    return mechanics.calibrate(
        [bonded_test], n_branches=3, fit_offset=False, seed=0, n_starts=4, max_nfev=400,
        n_refine=1, refine_nfev=400, warn=False,
    )  # fmt: skip


def test_linear_response_recovers_a_known_change_of_the_data(uncorrected, bonded_test):
    """Data moved by the model's own response to a small parameter change: the linear
    response returns that change in the determined directions (the misfit is unchanged to
    first order), and no change at all for unchanged data."""
    response = _LinearResponse(uncorrected, [bonded_test], 1e-4)
    x0 = response.x0
    assert np.allclose(response.optimum([bonded_test]), x0)
    direction = np.zeros_like(x0)
    direction[0] = 1e-3 * max(1.0, abs(x0[0]))
    moved = response.objective.residual(x0 + direction) - response.objective.residual(x0)
    shifted = CalibrationTest(bonded_test.strain, bonded_test.stress + moved, 1.0, "t1", "cyclic")
    step = response.optimum([shifted]) - x0
    predicted = response.objective.residual(x0 + step) - response.objective.residual(x0)
    assert np.linalg.norm(predicted - moved) < 0.05 * np.linalg.norm(moved)


@pytest.mark.slow
def test_frictionless_correction_changes_nothing(uncorrected, bonded_test):
    options = fe.CorrectionOptions(**{**OPTIONS.__dict__, "platens": "frictionless"})
    result = fe.fe_corrected_calibration(
        [bonded_test], {"t1": (H0, D0)}, uncorrected, options=options
    )
    assert result.converged
    table = result.table()
    assert np.all(np.abs(table["change_pct"]) < 1.0)


def test_a_ratio_beyond_the_allowed_deviation_stops_the_correction(uncorrected, bonded_test):
    """A ratio outside 1 +- max_deviation (here below the frictionless round-off) stops the
    iteration unconverged and leaves the uncorrected values."""
    options = fe.CorrectionOptions(
        **{**OPTIONS.__dict__, "platens": "frictionless", "max_deviation": 1e-12}
    )
    result = fe.fe_corrected_calibration(
        [bonded_test], {"t1": (H0, D0)}, uncorrected, options=options
    )
    assert not result.converged and result.reason == "deviation"
    assert result.final is result.initial
    assert result.n_iterations == 0
