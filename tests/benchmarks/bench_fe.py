"""Benchmark of the axisymmetric FE specimen model (run by ``make bench``).

A 20-cycle 85-15 test, ``cyclic_path(0.16, 0.08, 20, step)`` (default step 4e-3: 821
increments), on a 24 x 24 mesh graded 2:1 towards the platen corner (576 cells, 2304
quadrature points), with frictionless platens (the homogeneous test: it measures the FE
machinery) and with bonded platens (the barrelled test, where the local damage law
softens in a band past the ultimate strain and Newton needs more iterations). Prints, per
platen condition, the wall time, increments, Newton iterations, the share of the material
update against assembly and solves, and the peak force. Target: <= 120 s on 2 cores. A run
that stops at an increment that does not converge prints where, and the exit status says a
run missed.

Usage: ``.venv/bin/python tests/benchmarks/bench_fe.py [--step 4e-3] [--cells 24]
[--platens frictionless bonded]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

try:
    import mechanics
except ModuleNotFoundError:  # run as a script from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    import mechanics

from mechanics import fe
from mechanics.material import EndochronicDamage

TARGET_S = 120.0


def run(platens: str, strain, mesh) -> bool:
    material = EndochronicDamage(mechanics.presets.load("85-15"), bulk_modulus=0.0)
    print(f"{platens} platens:")
    start = time.perf_counter()
    try:
        result = fe.simulate_specimen(
            material, strain, height_mm=27.0, diameter_mm=25.7, mesh=mesh, platens=platens,
            progress=False,
        )  # fmt: skip
    except fe.IncrementError as error:
        print(f"  FAILED after {time.perf_counter() - start:.1f} s: {error}")
        return False
    stats = result.statistics
    share = stats.material_seconds / stats.wall_seconds
    met = stats.wall_seconds <= TARGET_S
    print(
        f"  wall time             {stats.wall_seconds:8.1f} s (target <= {TARGET_S:.0f} s: "
        f"{'met' if met else 'NOT met'})"
    )
    print(f"  increments            {stats.increments:8d}")
    print(f"  Newton iterations     {stats.newton_iterations:8d}")
    print(f"  material updates      {stats.material_updates:8d}")
    rest = 100.0 * (1.0 - share)
    print(f"  material update share {100 * share:8.1f} % (assembly and solves {rest:.1f} %)")
    print(f"  peak force            {result.curve['force_N'].max().item():8.1f} N")
    return met


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=4e-3, help="strain increment")
    parser.add_argument("--cells", type=int, default=24, help="cells per direction")
    parser.add_argument(
        "--platens", nargs="+", default=["frictionless", "bonded"],
        choices=["frictionless", "bonded"], help="platen conditions to run",
    )  # fmt: skip
    args = parser.parse_args(argv)

    strain = mechanics.cyclic_path(0.16, 0.08, 20, step=args.step)
    mesh = fe.specimen_mesh(27.0, 25.7, n_radial=args.cells, n_axial=args.cells, grading=2.0)
    print(f"mesh: {mesh.n_cells} cells, step {args.step:g}, {strain.size} increments")
    results = [run(platens, strain, mesh) for platens in args.platens]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
