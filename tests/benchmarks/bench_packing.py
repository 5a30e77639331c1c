"""Benchmark of the packing solver (issue 6): die compaction of random polydisperse packings.

Run ``python tests/benchmarks/bench_packing.py [--out DIR] [--step-only N ...]
[--lammps-n N] [N ...]`` (default sizes 1000 10000, step-only size 100000, LAMMPS at 10000,
output ``results/bench/packing/``).  For every N it prints the time to jam the initial
packing, the Hertz die compaction to relative density 0.85 in 10 load steps (budget 5 min at
N = 10,000 on 2 cores), the nonlocal compaction with four curvature terms and radius
correction to 0.9 (budget 15 min at N = 10,000), the mean cost of a load sub-step and the
largest residual.  The cost per load step, compared across sizes, is the mean wall time of
the first :data:`COST_STEPS` load steps of that Hertz programme (cut-backs included); the
step-only sizes run just those steps.  Over all sizes it prints the exponent of the growth
of that cost (target <= 1.2).  For every run it prints the median and largest number of
Newton iterations per converged sub-step (target <= 10 for Hertz).  At the LAMMPS size, when
the ``lammps`` package is importable, the same packing is compacted by
``lammps_peer.run_lammps`` (2 MPI processes) and ``lammps_peer.compare`` is printed: punch
pressure at the compax steps where LAMMPS is quasi-static (target within 5 %) and the
wall-time ratio.  It writes the compaction curves (netCDF, PNG) and the initial packing of
the largest full size (``packing_<N>.npz``: x, R in mm, E, nu, die_radius, height) for the
LAMMPS peer script.
Exit status 1 if a target is missed; steps the solver could not reach are nan.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

import contact.packing._march as march_module
from contact.packing import ContactLaw, Packing, die_compaction, random_packing

HERTZ_BUDGET_S = 300.0
NONLOCAL_BUDGET_S = 900.0
EXPONENT_TARGET = 1.2
LOADING_STEPS = 10
NEWTON_TARGET = 10
LAMMPS_TOLERANCE = 0.05
LAMMPS_N = 10000
LAMMPS_PROCESSES = 2
COST_STEPS = 3
RATE_CHECK_DENSITY = 0.72
"""The half-speed LAMMPS run (rate check) goes to this density: the rate sensitivity of the
packing is a transient of jamming (at 10,000 spheres it fell below 1 % by 0.70)."""


STEP_COST_BUDGET_S = 7200.0
"""Wall time after which a step-only run stops (its cost is then nan: not measured).  At
N = 100,000 (2 cores) the first three load steps took 1943, 1262 and 696 s, after 41 min of
jamming on one core; with the former 1800 s the run stopped after the first step.  On the
packing in spatial order (:func:`contact.packing.spatial_order`) the first step took 3073 s
(more FIRE steps, each 6.9 ms instead of 8.7-9.8 ms); the other two were not measured."""


class _StepTimer:
    """Counts and times the load sub-steps solved by :func:`contact.packing.march`.

    Once ``budget`` seconds have passed since the first sub-step, every further sub-step
    fails without being solved, so that the programme stops (steps not reached are nan).
    """

    def __init__(self, budget: float = np.inf):
        self.budget = budget
        self.start: float | None = None
        self.over_budget = False
        self.solve = march_module.solve_step
        self.times: list[float] = []
        self.converged: list[bool] = []
        self.residuals: list[float] = []
        self.iterations: list[int] = []
        self.heights: list[float] = []

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        self.start = start if self.start is None else self.start
        if start - self.start > self.budget and kwargs.get("previous") is not None:
            self.over_budget = True
            return dataclasses.replace(kwargs["previous"], converged=False)
        result = self.solve(*args, **kwargs)
        self.times.append(time.perf_counter() - start)
        self.heights.append(float(args[1][1].point[2]))  # die_walls: (bottom, top, die)
        self.converged.append(result.converged)
        self.iterations.append(result.iterations)
        if result.converged:
            self.residuals.append(result.residual)
        return result


def _run(packing: Packing, law: ContactLaw, target: float, steps: int, budget: float = np.inf):
    timer = _StepTimer(budget)
    march_module.solve_step = timer
    try:
        start = time.perf_counter()
        ds = die_compaction(
            packing, law, target_density=target, loading_steps=steps, unloading_steps=0
        )
        wall = time.perf_counter() - start
    finally:
        march_module.solve_step = timer.solve
    ok = np.array(timer.converged, dtype=bool)
    per_step = float(np.mean(np.array(timer.times)[ok])) if ok.any() else np.nan
    worst = max(timer.residuals, default=np.nan)
    ds.attrs["wall_time_s"] = wall
    its = np.array(timer.iterations)[ok]
    ds.attrs["newton_iterations_max"] = int(its.max()) if its.size else -1
    ds.attrs["newton_iterations_median"] = float(np.median(its)) if its.size else np.nan
    ds.attrs["load_step_cost_s"] = _load_step_cost(timer, ds)
    ds.attrs["stopped_at_budget"] = int(timer.over_budget)
    return wall, per_step, int(ok.sum()), int((~ok).sum()), worst, ds


def _load_step_cost(timer: _StepTimer, ds: xr.Dataset) -> float:
    """Mean wall time of the first :data:`COST_STEPS` load steps (their sub-steps summed)."""
    heights = np.array(timer.heights)
    ok = np.array(timer.converged, dtype=bool)
    top = ds.attrs["initial_height_mm"] - ds.punch_displacement_mm.values[COST_STEPS]
    if ds.sizes["step"] <= COST_STEPS or not np.isfinite(top):
        return np.nan
    done = np.flatnonzero(ok & np.isclose(heights, top, rtol=1e-9, atol=0.0))
    if done.size == 0:
        return np.nan
    # call 0 is the equilibrium of the initial state
    return float(np.sum(np.array(timer.times)[1 : done[0] + 1]) / COST_STEPS)


def hertz_curve(n: int, seed: int = 0) -> tuple[Packing, xr.Dataset]:
    """Initial packing of ``n`` spheres and its Hertz die compaction to relative density 0.85.

    The LAMMPS peer comparison reuses it: same packing, same punch programme.
    """
    packing = random_packing(n, seed=seed)
    ds = die_compaction(
        packing,
        ContactLaw("hertz"),
        target_density=0.85,
        loading_steps=LOADING_STEPS,
        unloading_steps=0,
    )
    return packing, ds


def save_packing(packing: Packing, path: Path) -> None:
    """Write a packing as ``.npz`` (x (N, 3) mm, R (N,) mm, E MPa, nu, die_radius, height)."""
    s = packing.spheres
    np.savez(
        path,
        x=s.position,
        R=s.radius,
        E=s.E,
        nu=s.nu,
        die_radius=packing.die_radius,
        height=packing.height,
    )


def _step_cost(n: int) -> float:
    """Cost per load step of the first :data:`COST_STEPS` steps of the Hertz programme."""
    start = time.perf_counter()
    packing = random_packing(n, seed=0)
    t_pack = time.perf_counter() - start
    # the density after COST_STEPS of LOADING_STEPS equal punch displacements to 0.85
    H0 = packing.height
    H_end = H0 * packing.relative_density / 0.85
    H = H0 - COST_STEPS / LOADING_STEPS * (H0 - H_end)
    target = packing.relative_density * H0 / H
    wall, per_step, good, bad, worst, ds = _run(
        packing, ContactLaw("hertz"), target, COST_STEPS, STEP_COST_BUDGET_S
    )
    cost = ds.attrs["load_step_cost_s"]
    print(
        f"N={n}: jammed at {packing.relative_density:.3f} in {t_pack:.1f} s; first "
        f"{COST_STEPS} of the {LOADING_STEPS} load steps to 0.85 in {wall:.1f} s, {good} "
        f"converged / {bad} failed sub-steps, {cost:.3g} s per load step, max residual "
        f"{worst:.2g}",
        flush=True,
    )
    return cost


def _figure(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for (n, label), ds in curves.items():
        style = {"Hertz": "--", "nonlocal": "-", "nonlocal 4-term + a'": "-"}[label]
        colour = {"Hertz": "black", "nonlocal": "tab:red", "nonlocal 4-term + a'": "tab:blue"}
        ax.plot(
            ds.relative_density,
            ds.punch_pressure_MPa,
            style,
            marker="o",
            color=colour[label],
            label=f"N={n} {label}, punch",
        )
        ax.plot(
            ds.relative_density,
            ds.wall_pressure_MPa,
            style,
            marker="s",
            mfc="none",
            color=colour[label],
            alpha=0.6,
            label=f"N={n} {label}, die wall",
        )
    ax.set_xlabel("relative density")
    ax.set_ylabel("pressure (MPa)")
    ax.set_yscale("log")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _lammps_comparison(packing: Packing, ds: xr.Dataset, out: Path) -> list[str]:
    """Compact the same packing with LAMMPS (if importable) and print the comparison.

    Returns the missed targets: punch pressure within :data:`LAMMPS_TOLERANCE` of LAMMPS
    where LAMMPS is quasi-static.
    """
    try:
        import lammps  # noqa: F401
    except ImportError:
        print("  LAMMPS peer run skipped: the lammps package is not importable")
        return []
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import lammps_peer

    s = packing.spheres
    geometry = (
        s.position,
        s.radius,
        float(s.E[0]),
        float(s.nu[0]),
        packing.die_radius,
        packing.height,
    )
    curve, info = lammps_peer.run_lammps(
        *geometry, float(np.nanmax(ds.relative_density.values)), nprocs=LAMMPS_PROCESSES
    )
    curve.to_csv(out / f"packing_{len(s)}_lammps.csv", index=False)
    print(f"  LAMMPS peer run: {info['wall_time_s']:.1f} s, {info['time_steps']} time steps")
    slow, slow_info = lammps_peer.run_lammps(
        *geometry,
        RATE_CHECK_DENSITY,
        punch_speed=0.5 * info["punch_speed_m_s"],
        nprocs=LAMMPS_PROCESSES,
    )
    slow.to_csv(out / f"packing_{len(s)}_lammps_half_speed.csv", index=False)
    rho = np.array([r for r in lammps_peer.REPORT_DENSITIES if r <= RATE_CHECK_DENSITY])
    change = lammps_peer.pressure_at(curve, rho) / lammps_peer.pressure_at(slow, rho) - 1.0
    print(
        f"  LAMMPS at half the punch speed to {RATE_CHECK_DENSITY}: {slow_info['wall_time_s']:.1f}"
        " s; pressure change of the full-speed run "
        + ", ".join(f"{c:+.2%} at {r:.2f}" for r, c in zip(rho, change, strict=True))
    )
    mask = lammps_peer.quasi_static_mask(curve) & lammps_peer.rate_independent(curve, slow)
    result = lammps_peer.compare(ds, curve, mask)
    for r, pc, pl, d in zip(
        result["relative_density"],
        result["compax_MPa"],
        result["lammps_MPa"],
        result["relative_difference"],
        strict=True,
    ):
        print(f"    rho {r:.3f}: compax {pc:.4g} MPa, LAMMPS {pl:.4g} MPa, {d:+.2%}")
    print(
        f"    max |relative difference| where LAMMPS is quasi-static (balanced, calm and "
        f"within 1 % of the half-speed run): "
        f"{result['max_relative_difference']:.2%} over {result['relative_density'].size} "
        f"densities (target {LAMMPS_TOLERANCE:.0%}); wall time compax / LAMMPS: "
        f"{result['compax_wall_time_s']:.1f} s / {result['lammps_wall_time_to_density_s']:.1f} s"
        f" = {result['wall_time_ratio']:.3g}"
    )
    if not result["max_relative_difference"] <= LAMMPS_TOLERANCE:
        return [f"N={len(s)} Hertz vs LAMMPS"]
    return []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sizes", nargs="*", type=int, default=[1000, 10000])
    parser.add_argument("--step-only", nargs="*", type=int, default=[100000])
    parser.add_argument("--lammps-n", type=int, default=LAMMPS_N, help="size of the LAMMPS run")
    parser.add_argument("--out", default="results/bench/packing")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    missed = []
    cost = {}
    curves = {}
    laws = (
        ("Hertz", ContactLaw("hertz"), 0.85, HERTZ_BUDGET_S),
        ("nonlocal", ContactLaw("nonlocal"), 0.9, NONLOCAL_BUDGET_S),
        ("nonlocal 4-term + a'", ContactLaw("nonlocal", 4, True), 0.9, NONLOCAL_BUDGET_S),
    )
    for n in args.sizes:
        start = time.perf_counter()
        packing = random_packing(n, seed=0)
        t_pack = time.perf_counter() - start
        print(
            f"N={n}: jammed packing at relative density {packing.relative_density:.3f} "
            f"in {t_pack:.1f} s",
            flush=True,
        )
        if n == max(args.sizes):
            save_packing(packing, out / f"packing_{n}.npz")
        for label, law, target, budget in laws:
            # a nonlocal run stops at its budget (at its limit point it may otherwise cut back
            # for hours); Hertz runs to the end, so that its time is printed even if over
            cap = np.inf if label == "Hertz" else budget
            wall, per_step, good, bad, worst, ds = _run(packing, law, target, LOADING_STEPS, cap)
            density = ds.relative_density.values
            reached = float(np.nanmax(density)) if np.isfinite(density).any() else np.nan
            ok = reached >= target - 1e-9 and worst <= 1e-8
            print(
                f"  {label:22s} to {target}: {wall:8.1f} s (budget {budget:.0f} s), reached "
                f"{reached:.3f}, {good} converged / {bad} failed sub-steps, "
                f"{per_step:.2f} s per sub-step, max residual {worst:.2g}"
                + (" (stopped at the budget)" if ds.attrs["stopped_at_budget"] else ""),
                flush=True,
            )
            print(
                f"    Newton iterations per converged sub-step: median "
                f"{ds.attrs['newton_iterations_median']:.0f}, max "
                f"{ds.attrs['newton_iterations_max']} (target <= {NEWTON_TARGET})"
            )
            if label == "Hertz" and ds.attrs["newton_iterations_max"] > NEWTON_TARGET:
                missed.append(f"N={n} Hertz Newton iterations")
            print("    density " + " ".join(f"{v:.3f}" for v in density))
            print("    punch   " + " ".join(f"{v:.3g}" for v in ds.punch_pressure_MPa.values))
            print("    wall    " + " ".join(f"{v:.3g}" for v in ds.wall_pressure_MPa.values))
            curves[(n, label)] = ds
            if n >= 10000 and (not ok or wall > budget):
                missed.append(f"N={n} {label}")
            if label == "Hertz":
                cost[n] = ds.attrs["load_step_cost_s"]
                print(f"    cost per load step (first {COST_STEPS}): {cost[n]:.3g} s")
                if n == args.lammps_n:
                    missed += _lammps_comparison(packing, ds, out)
    for n in args.step_only:
        cost[n] = _step_cost(n)
    if curves:
        combined = xr.concat(
            [ds.expand_dims(run=[f"N={n} {label}"]) for (n, label), ds in curves.items()],
            dim="run",
            join="outer",
            combine_attrs="drop",
        )
        combined.to_netcdf(out / "compaction_curves.nc")
        _figure(curves, out / "compaction_curves.png")
        print(f"wrote {out / 'compaction_curves.nc'} and {out / 'compaction_curves.png'}")
    finite = {k: v for k, v in cost.items() if np.isfinite(v)}
    if len(finite) > 1:
        n = np.array(sorted(finite))
        c = np.array([finite[k] for k in n])
        slope = np.polyfit(np.log(n), np.log(c), 1)[0]
        print(f"cost per Hertz load step grows as N^{slope:.2f} (target <= {EXPONENT_TARGET})")
        for k in n:
            print(f"  N={k}: {finite[k]:.3g} s per load step")
        if slope > EXPONENT_TARGET:
            missed.append("cost exponent")
    else:
        missed.append("cost exponent (fewer than two sizes with a converged step)")
    if missed:
        print("MISSED: " + "; ".join(missed))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
