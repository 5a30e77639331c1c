"""Throughput of the contact laws on one core (`make bench`).

Prints contacts per second for the four-term curvature-corrected nonlocal law (radius and
force, target >= 20 M/s) and the semi-mechanistic law (radius, hardness and force, target
>= 5 M/s).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

try:
    import contact  # noqa: F401
except ModuleNotFoundError:  # run from a checkout without installing the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from contact.curvature import curvature_coefficients, four_term_contact  # noqa: E402
from contact.hertz import effective_modulus  # noqa: E402
from contact.semimechanistic import SemiMechanisticLaw  # noqa: E402

N_CONTACTS = 4_000_000
REPEATS = 5


def _rate(function, n: int) -> float:
    function()  # compile and warm the caches
    best = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return n / best


def main() -> int:
    rng = np.random.default_rng(0)
    R1, R2 = rng.uniform(0.5, 1.5, N_CONTACTS), rng.uniform(0.5, 1.5, N_CONTACTS)
    A, B, C, D = curvature_coefficients(R1, R2, 4).T.copy()
    E_star = effective_modulus(1.85, 0.48, 1.85, 0.48) * np.ones(N_CONTACTS)
    gamma_eff = rng.uniform(0.0, 1.0, N_CONTACTS) * np.minimum(R1, R2)
    elastic = _rate(lambda: four_term_contact(gamma_eff, A, B, C, D, E_star), N_CONTACTS)

    law = SemiMechanisticLaw(70000.0, 0.33, 50.0, 1.0, "DC")
    gamma = rng.uniform(0.0, 2.0, N_CONTACTS)
    plastic = _rate(lambda: law.evaluate(gamma), N_CONTACTS)

    ok = elastic >= 20e6 and plastic >= 5e6
    print(f"four-term corrected nonlocal law : {elastic / 1e6:8.1f} M contacts/s (target 20)")
    print(f"semi-mechanistic law (DC)        : {plastic / 1e6:8.1f} M contacts/s (target 5)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
