"""Benchmark of the packing solver (issues 6, 25): die compaction of random polydisperse packings.

Run ``python tests/benchmarks/bench_packing.py [--out DIR] [--step-only N ...] [--step-cap-s S]
[--hertz-only] [--lammps-n N] [N ...]`` (default sizes 1000 10000, step-only size 100000 capped
at :data:`STEP_CAP_S`, LAMMPS at 10000, output ``results/bench/packing/``).  For every N it
prints the time to jam the initial packing, the Hertz die compaction to relative density 0.85
in :data:`LOADING_STEPS` load steps (budget 5 min at N = 10,000 on 2 cores), the nonlocal
compaction with four curvature terms and radius correction to 0.9 (budget 15 min at
N = 10,000; ``--hertz-only`` leaves both nonlocal runs out), the mean cost of a load sub-step
and the largest residual.  For every run it prints the median and largest number of Newton
iterations per converged sub-step (target <= 10 for Hertz).

Scaling (issue 25, item 5).  The cost of a load step is the wall time of its sub-steps,
cut-backs included.  A full size gives the mean over the whole Hertz programme; a step-only
size runs the same programme until its cap and gives the steps it completed.  Over the load
steps 1..k that every size completed, and over the whole programme of the full sizes, it
prints the mean cost per step and the exponent of its growth in N (log-log fit), beside the
lower bound 4/3 below.  The exponent is information, not a target.

Lower bound: a step near the onset of rigidity costs at least N^(4/3) for an unpreconditioned
method (FIRE, Krylov).  Each iteration evaluates the forces or a Hessian product of all N
particles, so a step costs >= N x iterations.  Such a method needs iterations growing as the
square root of the condition number of the stiffness.  Its largest eigenvalue is that of a
single contact, its smallest that of the longest mode of the packing, of wavelength L ~ N^(1/3)
particle diameters, whose stiffness falls as 1/L^2 (and lower still in the soft modes of a
marginally rigid packing): iterations >= N^(1/3).

At the LAMMPS size, when the ``lammps`` package is importable, the same packing is compacted
by ``lammps_peer.run_lammps`` (2 MPI processes) and ``lammps_peer.compare`` is printed: punch
pressure at the compax steps where LAMMPS is quasi-static (target within 5 %) and the
wall-time ratio.  It writes the compaction curves with the cost of every load step (netCDF,
PNG) and the initial packing of the largest full size (``packing_<N>.npz``: x, R in mm, E, nu,
die_radius, height) for the LAMMPS peer script.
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
LOADING_STEPS = 10
NEWTON_TARGET = 10
LAMMPS_TOLERANCE = 0.05
LAMMPS_N = 10000
LAMMPS_PROCESSES = 2
RIGIDITY_EXPONENT = 4.0 / 3.0
"""Lower bound of the exponent of the cost of a load step in N (module docstring)."""
RATE_CHECK_DENSITY = 0.72
"""The half-speed LAMMPS run (rate check) goes to this density: the rate sensitivity of the
packing is a transient of jamming (at 10,000 spheres it fell below 1 % by 0.70)."""


STEP_CAP_S = 7200.0
"""Default cap (s) of a step-only run: it covers the solve (initial equilibrium and load
steps), not the jamming of the initial packing.  A sub-step under way at the cap is finished;
later ones are not solved (those steps are nan), so the run ends."""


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
    cost = load_step_costs(
        np.array(timer.times),
        np.array(timer.heights),
        np.array(timer.converged, dtype=bool),
        ds.attrs["initial_height_mm"] - ds.punch_displacement_mm.values,
    )
    ds["load_step_cost_s"] = (
        "step",
        cost,
        {"units": "s", "long_name": "wall time of the step's sub-steps, cut-backs included"},
    )
    ds.attrs["stopped_at_budget"] = int(timer.over_budget)
    return wall, per_step, int(ok.sum()), int((~ok).sum()), worst, ds


def load_step_costs(
    times: np.ndarray, heights: np.ndarray, converged: np.ndarray, step_heights: np.ndarray
) -> np.ndarray:
    """Wall time of every recorded step of a programme: the sum over its sub-steps.

    Parameters
    ----------
    times, heights : (M,) float ndarray
        Wall time (s) and punch height (mm) of every sub-step solved, in order; the first is
        the equilibrium of the initial state.
    converged : (M,) bool ndarray
    step_heights : (S,) float ndarray
        Punch height (mm) of every recorded step; step 0 is the initial state.

    Returns
    -------
    (S,) float ndarray
        Step 0: the initial equilibrium.  Step j: the sub-steps after the one that ended step
        j - 1, up to the first converged one at step j's height; nan from the first step not
        reached.
    """
    cost = np.full(step_heights.shape, np.nan)
    end = -1
    for j, height in enumerate(step_heights):
        done = np.flatnonzero(converged & np.isclose(heights, height, rtol=1e-9, atol=0.0))
        done = done[done > end]
        if done.size == 0:
            break
        cost[j] = np.sum(times[end + 1 : done[0] + 1])
        end = done[0]
    return cost


def same_steps(costs: dict[int, np.ndarray]) -> tuple[int, dict[int, float]]:
    """Load steps 1..k that every size completed, and each size's mean cost over them.

    ``costs[n]`` is :func:`load_step_costs` of size ``n`` (step 0, the initial equilibrium,
    is left out).  A size that completed no load step takes no part.  Returns ``(k, means)``.
    """
    completed = {}
    for n, c in costs.items():
        missing = np.flatnonzero(~np.isfinite(c[1:]))
        completed[n] = int(missing[0]) if missing.size else c.size - 1
    taking_part = {n: k for n, k in completed.items() if k > 0}
    if not taking_part:
        return 0, {}
    k = min(taking_part.values())
    return k, {n: float(np.mean(costs[n][1 : k + 1])) for n in sorted(taking_part)}


def scaling_exponent(means: dict[int, float]) -> float:
    """Exponent b of the least-squares fit log cost = a + b log N over the finite means."""
    sizes = [n for n, c in sorted(means.items()) if np.isfinite(c) and c > 0]
    if len(sizes) < 2:
        return np.nan
    return float(np.polyfit(np.log(sizes), np.log([means[n] for n in sizes]), 1)[0])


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


def _step_only(n: int, cap_s: float) -> np.ndarray:
    """The Hertz programme of size ``n`` until ``cap_s``; the cost of each step (nan if not
    reached)."""
    start = time.perf_counter()
    packing = random_packing(n, seed=0)
    t_pack = time.perf_counter() - start
    wall, per_step, good, bad, worst, ds = _run(
        packing, ContactLaw("hertz"), 0.85, LOADING_STEPS, cap_s
    )
    cost = ds.load_step_cost_s.values
    done = np.isfinite(cost[1:]).sum()
    print(
        f"N={n}: jammed at {packing.relative_density:.3f} in {t_pack:.1f} s; {done} of the "
        f"{LOADING_STEPS} load steps to 0.85 in {wall:.1f} s (cap {cap_s:.0f} s), {good} "
        f"converged / {bad} failed sub-steps, max residual {worst:.2g}",
        flush=True,
    )
    print("    cost per load step (s) " + " ".join(f"{v:.3g}" for v in cost[1:]), flush=True)
    return cost


def _print_scaling(costs: dict[int, np.ndarray]) -> None:
    """Whole-programme and same-steps means per size, their exponents and the lower bound."""
    print(
        f"cost per Hertz load step (to 0.85 in {LOADING_STEPS} steps); lower bound N^4/3: "
        "a step costs >= N x iterations, and unpreconditioned FIRE/Krylov need iterations "
        ">= N^(1/3) at the onset of rigidity"
    )
    whole = {n: float(np.mean(c[1:])) for n, c in costs.items()}
    finite = {n: c for n, c in whole.items() if np.isfinite(c)}
    for n, c in finite.items():
        print(f"  whole programme, N={n}: {c:.3g} s per load step")
    k, means = same_steps(costs)
    for n, c in means.items():
        print(f"  steps 1..{k}, N={n}: {c:.3g} s per load step")
    for label, m in ((f"same steps 1..{k}", means), ("whole programme", finite)):
        b = scaling_exponent(m)
        sizes = ", ".join(str(n) for n in sorted(m))
        if np.isfinite(b):
            print(
                f"  {label} over N = {sizes}: cost grows as N^{b:.2f} (lower bound "
                f"{RIGIDITY_EXPONENT:.2f}, information only)"
            )
        else:
            print(f"  {label}: exponent not measured (fewer than two sizes)")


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
    parser.add_argument(
        "--step-cap-s", type=float, default=STEP_CAP_S, help="cap of a step-only run's solve"
    )
    parser.add_argument(
        "--hertz-only", action="store_true", help="no nonlocal runs (a scaling study)"
    )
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
    )[: 1 if args.hertz_only else None]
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
                cost[n] = ds.load_step_cost_s.values
                print("    cost per load step (s) " + " ".join(f"{v:.3g}" for v in cost[n][1:]))
                if n == args.lammps_n:
                    missed += _lammps_comparison(packing, ds, out)
    for n in args.step_only:
        if n not in cost:
            cost[n] = _step_only(n, args.step_cap_s)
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
    _print_scaling(cost)
    if missed:
        print("MISSED: " + "; ".join(missed))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
