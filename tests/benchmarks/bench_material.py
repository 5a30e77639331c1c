"""Benchmark of the 3D endochronic-damage material update (run by ``make bench``).

Material points of preset 85-15 (M = 1, N = 3, P = 1), thesis-consistent form, at states
along a random loading path with a reversal (damage active at part of the points): times
one call of ``EndochronicDamage.update`` with the tangent on ``--points`` points (into
reused output arrays, ``out=``, as a finite-element code calls it; fresh arrays too), numba on
one thread (best of several repeats), against the plain NumPy implementation of the same
update (``mechanics.material._numpy.update_numpy``) in the same run, and prints the rate in
point-updates per second, the ratio, and the agreement of the two. Target: >= 1e6
point-updates per second on one core, tangent included. Also times the stress-only update
and the literal form (whose tangent is by central differences, 19 stress evaluations),
reports CPU time beside wall time (the machine may be shared), and prints what the Table
6.1 presets predict under the literal form against the thesis-consistent one (the table of
``docs/material-3d.md``).

Usage: ``.venv/bin/python tests/benchmarks/bench_material.py [--points N] [--repeats K]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

try:
    import mechanics
except ModuleNotFoundError:  # run as a script from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    import mechanics

from mechanics.material import EndochronicDamage, literal_uniaxial
from mechanics.material._numpy import update_numpy
from pipeline.cyclic import reduce_cycles

TARGET_RATE = 1e6
# The Table 6.1 test programme: 20 cycles between these levels (Ch. 4.3), monotonic to 30 %.
LEVELS = {"85-00": (0.09, 0.05), "85-15": (0.16, 0.08), "85-30": (0.09, 0.06)}
LEVELS["85-15-ch5"] = LEVELS["85-15"]


def best_time(function, repeats: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeats):
        start = clock()
        function()
        times.append(clock() - start)
    return min(times)


def literal_table() -> None:
    """Per-cycle metrics of the presets under both forms (uniaxial reductions)."""
    print("  Table 6.1 presets, thesis-consistent (= simulate_uniaxial) vs literal form:")
    print(
        "  | preset | form | peak 1 (MPa) | valley 1 (MPa) | E_1 (MPa) | E_20 (MPa) "
        "| peak 20 / peak 1 | W_1 (MJ/m3) | monotonic max (MPa) at strain |"
    )
    print("  |---|---|---|---|---|---|---|---|---|")
    for name, (high, low) in LEVELS.items():
        params = mechanics.presets.load(name)
        strain = mechanics.cyclic_path(high, low, 20)
        monotonic = mechanics.strain_path([0.30])
        for form, model in (
            ("thesis-consistent", mechanics.simulate_uniaxial),
            ("literal", literal_uniaxial),
        ):
            cycles = reduce_cycles(strain, model(params, strain), high, low)
            first, last = cycles.iloc[0], cycles.iloc[-1]
            stress = model(params, monotonic)
            k = int(np.argmax(stress))
            print(
                f"  | {name} | {form} | {first.peak_stress_MPa:.3f} "
                f"| {first.valley_stress_MPa:.3f} | {first.apparent_stiffness_MPa:.2f} "
                f"| {last.apparent_stiffness_MPa:.2f} "
                f"| {last.peak_stress_MPa / first.peak_stress_MPa:.3f} "
                f"| {first.dissipated_energy_MJ_m3:.4f} | {stress[k]:.3f} at {monotonic[k]:.3f} |"
            )


def states_along_a_path(material: EndochronicDamage, n: int, seed: int = 0):
    """F and state of n points after loading along random directions and a reversal."""
    rng = np.random.default_rng(seed)
    H = 0.1 * rng.standard_normal((n, 3, 3))
    state = material.initial_state(n)
    for t in (0.25, 0.5, 0.75, 1.0, 0.8):
        _, _, state = material.update(np.eye(3) + t * H, state, tangent=False)
    return np.eye(3) + 0.7 * H, state


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=200_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    numba.set_num_threads(1)

    material = EndochronicDamage(mechanics.presets.load("85-15"))
    F, state = states_along_a_path(material, args.points)
    material.update(F[:10], state[:10])  # compile (or load from the cache)

    # As a finite-element code calls it: into arrays reused from one call to the next.
    out = (
        np.empty((args.points, 3, 3)),
        np.empty((args.points, 3, 3, 3, 3)),
        np.empty_like(state),
    )
    numba_s = best_time(lambda: material.update(F, state, out=out), args.repeats)
    numba_cpu = best_time(
        lambda: material.update(F, state, out=out), args.repeats, time.process_time
    )
    fresh_s = best_time(lambda: material.update(F, state), args.repeats)
    stress_s = best_time(
        lambda: material.update(F, state, tangent=False, out=(out[0], None, out[2])),
        args.repeats,
    )
    n_numpy = min(args.points, 20_000)
    start = time.perf_counter()
    P_np, A_np, s_np = update_numpy(material, F[:n_numpy], state[:n_numpy])
    numpy_s = (time.perf_counter() - start) * args.points / n_numpy
    P, A, s_new = material.update(F[:n_numpy], state[:n_numpy])
    literal = EndochronicDamage(mechanics.presets.load("85-15"), form="literal")
    n_literal = min(args.points, 20_000)
    literal.update(F[:10], state[:10])
    literal_s = (
        best_time(lambda: literal.update(F[:n_literal], state[:n_literal]), 2)
        * args.points
        / n_literal
    )

    rate = args.points / numba_s
    damaged = np.count_nonzero(material.state_variables(s_new)["damage"] > 0)
    print("3D endochronic-damage update, preset 85-15 (M = 1, N = 3, P = 1), one thread")
    print(f"  points                        {args.points}  ({damaged} of {n_numpy} damaged)")
    print(f"  numba, stress + tangent       {numba_s * 1e3:9.1f} ms  {rate / 1e6:6.2f} M/s")
    print("    (into reused output arrays, update(..., out=...), as an FE code calls it)")
    print(
        f"  ... in CPU time               {numba_cpu * 1e3:9.1f} ms  "
        f"{args.points / numba_cpu / 1e6:6.2f} M/s"
    )
    print(
        f"  ... into fresh arrays         {fresh_s * 1e3:9.1f} ms  "
        f"{args.points / fresh_s / 1e6:6.2f} M/s  (page faults on first write included)"
    )
    print(
        f"  numba, stress only            {stress_s * 1e3:9.1f} ms  "
        f"{args.points / stress_s / 1e6:6.2f} M/s"
    )
    print(
        f"  NumPy, stress + tangent       {numpy_s * 1e3:9.1f} ms  "
        f"{args.points / numpy_s / 1e6:6.2f} M/s  (timed on {n_numpy} points, scaled)"
    )
    print(f"  ratio numba / NumPy           {numpy_s / numba_s:9.1f} x")
    print(
        f"  literal form (FD tangent)     {literal_s * 1e3:9.1f} ms  "
        f"{args.points / literal_s / 1e6:6.2f} M/s"
    )
    print(f"  max |P numba - NumPy|         {np.abs(P - P_np).max():9.2e} MPa")
    print(f"  max |dPdF numba - NumPy|      {np.abs(A - A_np).max():9.2e} MPa")
    print(f"  max |state numba - NumPy|     {np.abs(s_new - s_np).max():9.2e}")
    met = rate >= TARGET_RATE
    print(f"  target >= {TARGET_RATE:.0e} point-updates/s: {'met' if met else 'NOT met'}")
    literal_table()
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
