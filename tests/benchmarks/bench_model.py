"""Benchmark of the uniaxial endochronic-damage model (run by ``make bench``).

One 20-cycle 85-15 test at a strain increment of 1e-4 between 8 % and 16 %:
0 -> 16 % then 20 x (16 -> 8 -> 16 %), 33,600 steps. Times the numba kernel after
compilation (best of several repeats, single thread) and the plain-Python reference loop
in the same process, and prints steps, time per run and the speed-up. Target: <= 5 ms
for the numba run.

Usage: ``.venv/bin/python tests/benchmarks/bench_model.py [--repeats N]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    import mechanics
except ModuleNotFoundError:  # run as a script from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    import mechanics

from mechanics._kernel import uniaxial_stress
from mechanics._reference import reference_stress

TARGET_MS = 5.0


def best_time(function, repeats: int) -> float:
    """Best wall time of ``repeats`` calls, seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50, help="numba repeats (best of)")
    args = parser.parse_args(argv)

    params = mechanics.presets.load("85-15")
    strain = mechanics.strain_path([0.16] + [0.08, 0.16] * 20, step=1e-4)
    lam3 = 1.0 - strain
    kernel_args = params.kernel_arguments()
    out = np.empty_like(lam3)

    def numba_run() -> None:
        uniaxial_stress(lam3, *kernel_args, params.damage, False, out)

    numba_run()  # compile (or load from the cache)
    numba_s = best_time(numba_run, args.repeats)
    start = time.perf_counter()
    reference = np.asarray(reference_stress(params, lam3))
    reference_s = time.perf_counter() - start
    difference = np.max(np.abs(out - reference))

    steps = strain.size - 1
    print("endochronic-damage model, preset 85-15, 20 cycles 8-16 %, step 1e-4")
    print(f"  steps                 {steps}")
    print(f"  numba kernel          {numba_s * 1e3:9.3f} ms  (best of {args.repeats})")
    print(f"  plain-Python loop     {reference_s * 1e3:9.1f} ms")
    print(f"  speed-up              {reference_s / numba_s:9.0f} x")
    print(f"  per step (numba)      {numba_s / steps * 1e9:9.1f} ns")
    print(f"  max |numba - python|  {difference:9.2e} MPa")
    print(f"  target <= {TARGET_MS} ms: {'met' if numba_s * 1e3 <= TARGET_MS else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
