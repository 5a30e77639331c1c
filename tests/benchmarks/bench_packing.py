"""Benchmark of the packing solver (issue 6): die compaction of random polydisperse packings.

Run ``python tests/benchmarks/bench_packing.py [N ...]`` (default 1000 10000).  For every N it
prints the time to jam the initial packing, the Hertz die compaction to relative density 0.85
(budget 5 min at N = 10,000 on 2 cores), the nonlocal compaction with four curvature terms and
radius correction to 0.9 (budget 15 min at N = 10,000), the cost per converged load sub-step and,
over the sizes, the exponent of its growth (target <= 1.2).  Steps the solver could not reach
are reported as nan.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import contact.packing._march as march_module
from contact.packing import ContactLaw, die_compaction, random_packing


class _StepTimer:
    """Counts and times the load sub-steps solved by :func:`contact.packing.march`."""

    def __init__(self):
        self.solve = march_module.solve_step
        self.times: list[float] = []
        self.converged: list[bool] = []

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        result = self.solve(*args, **kwargs)
        self.times.append(time.perf_counter() - start)
        self.converged.append(result.converged)
        return result


def _run(packing, law, target, steps):
    timer = _StepTimer()
    march_module.solve_step = timer
    try:
        start = time.perf_counter()
        ds = die_compaction(
            packing, law, target_density=target, loading_steps=steps, unloading_steps=0
        )
        wall = time.perf_counter() - start
    finally:
        march_module.solve_step = timer.solve
    ok = np.array(timer.converged)
    per_step = float(np.mean(np.array(timer.times)[ok])) if ok.any() else np.nan
    density = ds.relative_density.values
    reached = float(density[np.isfinite(density)].max()) if np.isfinite(density).any() else np.nan
    return wall, per_step, int(ok.sum()), int((~ok).sum()), reached, ds


def main(argv: list[str] | None = None) -> None:
    sizes = [int(a) for a in (argv if argv else ["1000", "10000"])]
    cost = {}
    for n in sizes:
        start = time.perf_counter()
        packing = random_packing(n, seed=0)
        t_pack = time.perf_counter() - start
        print(
            f"N={n}: jammed packing at relative density {packing.relative_density:.3f} "
            f"in {t_pack:.1f} s"
        )
        for label, law, target in (
            ("Hertz", ContactLaw("hertz"), 0.85),
            ("nonlocal 4-term + a'", ContactLaw("nonlocal", 4, True), 0.9),
        ):
            wall, per_step, good, bad, reached, ds = _run(packing, law, target, 10)
            print(
                f"  {label:22s} to {target}: {wall:8.1f} s, reached {reached:.3f}, "
                f"{good} converged / {bad} failed sub-steps, {per_step:.2f} s per sub-step"
            )
            print("    density " + " ".join(f"{v:.3f}" for v in ds.relative_density.values))
            print("    punch   " + " ".join(f"{v:.3g}" for v in ds.punch_pressure_MPa.values))
            if label == "Hertz":
                cost[n] = per_step
    if len(cost) > 1:
        n = np.array(sorted(cost))
        c = np.array([cost[k] for k in n])
        slope = np.polyfit(np.log(n), np.log(c), 1)[0]
        print(f"cost per Hertz sub-step grows as N^{slope:.2f} (target <= 1.2)")


if __name__ == "__main__":
    main(sys.argv[1:])
