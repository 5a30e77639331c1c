"""The LAMMPS peer script's quasi-static criteria (no LAMMPS needed)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import lammps_peer  # noqa: E402


def _curve(rho, excess):
    p0 = 50.0 * (rho - 0.62) ** 1.5
    return pd.DataFrame({"relative_density": rho, "punch_pressure_MPa": p0 * (1.0 + excess)})


def test_rate_independent_rows_are_those_the_half_speed_run_confirms():
    # a lag of the damped run that decays with density: 10 % excess at the fast speed,
    # 5 % at half of it, times exp(-(rho - 0.63) / 0.02)
    rho = np.linspace(0.63, 0.85, 221)
    decay = np.exp(-(rho - 0.63) / 0.02)
    fast = _curve(rho, 0.10 * decay)
    short = rho <= 0.72
    slow = _curve(rho[short], 0.05 * decay[short])
    ok = lammps_peer.rate_independent(fast, slow, tolerance=0.01)
    # change (1 + 0.1 e) / (1 + 0.05 e) - 1 <= 1 %  <=>  e <= 0.01 / (0.05 - 0.01 * 0.05)
    e_max = 0.01 / (0.05 - 0.0005)
    expected = decay <= e_max
    np.testing.assert_array_equal(ok, expected)
    assert ok[~short].all()  # beyond the half-speed run: the last checked row holds


def test_a_rate_dependent_end_stays_rate_dependent_beyond_the_check():
    rho = np.linspace(0.63, 0.85, 221)
    fast = _curve(rho, np.full(rho.size, 0.10))
    slow = _curve(rho[rho <= 0.72], np.full(int((rho <= 0.72).sum()), 0.05))
    assert not lammps_peer.rate_independent(fast, slow).any()
