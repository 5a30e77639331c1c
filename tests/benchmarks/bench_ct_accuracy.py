"""Micro-CT quantification accuracy: segmentation + tessellation against phantom ground truth.

Run ``python tests/benchmarks/bench_ct_accuracy.py`` (``make bench``). It scores
``ct-segment`` + ``ct-tessellate`` (:func:`pipeline.ct.score_phantom`) on uniform 85-15
phantoms (no true radial trend) at 10 µm and 20 µm voxels, each without and with cupping
(+ beam hardening) and ring artefacts, and prints the figures of issue 22's "Done when":
per phase the largest interior ring error (rings of 0.25 mm, averaged over 20 sectors and
3 discs) against 0.5 pp (aluminium 0.3 pp), the rim ring against 1 pp, the radial trend of
the ring error against 0.3 pp/mm, the specimen volume error against 0.1 %, the element
(disc × sector × ring) mean absolute error, and voxel recall, precision and F1. At 20 µm
the aluminium ring errors are held to 0.5 pp. A missed target prints "NOT met" and the
exit status is 1. Options:

``--diameter-mm 2.9 --height-mm 0.6``  the phantom (default: 5.7 Mvox at 10 µm, under two
                                      minutes on 2 cores; the thesis's specimen is
                                      ``--diameter-mm 25.2 --height-mm 9.54``);
``--voxels-um 10 20``                 voxel sizes;
``--hard-aluminium``                  aluminium as hard-labelled voxels instead of partial
                                      volume (sub-voxel grains, as real scans show them);
``--psf-tail 0.1``                    share of the PSF in a 3-voxel tail (default 0);
``--seed 0 --noise-seed 1``           structure and scan-noise seeds.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GEOMETRY = {"n_discs": 3, "n_sectors": 20, "ring_width_mm": 0.25}
RING_TARGET_PP = {"pore": 0.5, "binder": 0.5, "sucrose": 0.5, "aluminium": 0.3}
RIM_TARGET_PP = 1.0
TREND_TARGET_PP_MM = 0.3
VOLUME_TARGET_PCT = 0.1
AL_RING_TARGET_20UM_PP = 0.5
POROSITY = 0.0934


def fractions_85_15() -> dict[str, float]:
    """Volume fractions of the 85-15 formulation's mass balance at the thesis porosity."""
    from pipeline.config import read_yaml
    from pipeline.formulation import mass_fractions

    data = read_yaml(ROOT / "config" / "formulations.yaml")
    entry, rho = data["formulations"]["85-15"], data["densities_g_cm3"]
    w = mass_fractions(entry["solids_loading"], entry["additive_content"])
    volumes = {k: w[k] / rho[k] for k in ("binder", "sucrose", "aluminium")}
    total = sum(volumes.values())
    return {"pore": POROSITY, **{k: (1 - POROSITY) * v / total for k, v in volumes.items()}}


def phantom_spec(voxel_um: float, artefacts: bool, args):
    from pipeline.synthetic.phantom import PhantomSpec

    r_vox = args.diameter_mm * 1e3 / voxel_um / 2
    # Room for whole 0.25 mm rings over the (slightly too wide) mask, plus air.
    ring_vox = GEOMETRY["ring_width_mm"] * 1e3 / voxel_um
    side = 2 * int(math.ceil(math.ceil(r_vox / ring_vox + 0.1) * ring_vox)) + 8
    n_slices = max(GEOMETRY["n_discs"], int(round(args.height_mm * 1e3 / voxel_um)))
    imaging = (
        {"cupping": 10.0, "ring_amplitude": 6.0, "beam_hardening": 0.1}
        if artefacts
        else {"cupping": 0.0, "ring_amplitude": 0.0}
    )
    return PhantomSpec(
        shape=(n_slices, side, side),
        voxel_size_um=voxel_um,
        diameter_mm=args.diameter_mm,
        fractions=fractions_85_15(),
        aluminium_partial_volume=not args.hard_aluminium,
        psf_tail_fraction=args.psf_tail,
        seed=args.seed,
        **imaging,
    )


def verdict(value: float, target: float) -> str:
    return "met" if abs(value) <= target else "NOT met"


def report(voxel_um: float, artefacts: bool, acc, wall_s: float, n_vox: int) -> bool:
    """Print one case's figures; True when every target of the case is met."""
    label = "cupping + beam hardening + rings" if artefacts else "no cupping, no rings"
    print(f"\n== {voxel_um:g} um voxels, {label}: {n_vox / 1e6:.1f} Mvox, {wall_s:.1f} s")
    phases = acc.phases.set_index("phase")
    rings = acc.rings
    ok = True
    interior = rings[~rings["rim"]]
    print("   ring errors (pp, compax - truth), interior rings of 0.25 mm:")
    for phase in phases.index:
        errors = interior.loc[interior["phase"] == phase, "error_pp"].to_numpy()
        print(f"     {phase:9s} " + " ".join(f"{e:+6.2f}" for e in errors))
    print(
        f"   {'phase':9s} {'max|ring|':>9s} {'target':>6s}       {'rim':>6s}        "
        f"{'trend pp/mm':>11s}        {'elem MAE':>8s} {'recall':>6s} {'prec.':>6s} {'F1':>6s}"
    )
    for phase, row in phases.iterrows():
        if voxel_um <= 10:
            ring_t = RING_TARGET_PP[phase]
            checks = [
                (row["max_ring_error_pp"], ring_t),
                (row["rim_error_pp"], RIM_TARGET_PP),
                (row["trend_pp_per_mm"], TREND_TARGET_PP_MM),
            ]
        elif phase == "aluminium":
            ring_t = AL_RING_TARGET_20UM_PP
            checks = [(row["max_ring_error_pp"], ring_t)]
        else:
            ring_t, checks = math.nan, []
        marks = [verdict(v, t) for v, t in checks] + [""] * (3 - len(checks))
        ok &= all(m == "met" for m in marks if m)
        print(
            f"   {phase:9s} {row['max_ring_error_pp']:9.2f} {ring_t:6.2f} {marks[0]:7s}"
            f"{row['rim_error_pp']:+6.2f} {marks[1]:7s} {row['trend_pp_per_mm']:+11.3f} "
            f"{marks[2]:7s} {row['element_mae_pp']:8.2f} {row['recall']:6.3f} "
            f"{row['precision']:6.3f} {row['f1']:6.3f}"
        )
    volume = acc.volume_error_pct
    if voxel_um <= 10:
        mark = verdict(volume, VOLUME_TARGET_PCT)
        ok &= mark == "met"
        print(
            f"   specimen volume error {volume:+.3f} % (target <= {VOLUME_TARGET_PCT} %): {mark}"
        )
    else:
        print(f"   specimen volume error {volume:+.3f} %")
    chance = phases.loc["aluminium", "true_fraction"]
    print(f"   aluminium recall {phases.loc['aluminium', 'recall']:.3f} (chance {chance:.3f})")
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--diameter-mm", type=float, default=2.9)
    parser.add_argument("--height-mm", type=float, default=0.6)
    parser.add_argument("--voxels-um", type=float, nargs="+", default=[10.0, 20.0])
    parser.add_argument("--hard-aluminium", action="store_true")
    parser.add_argument("--psf-tail", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise-seed", type=int, default=1)
    args = parser.parse_args(argv)

    from pipeline.ct import score_phantom

    fractions = fractions_85_15()
    print(
        "85-15 uniform phantom, volume fractions "
        + ", ".join(f"{k} {v:.4f}" for k, v in fractions.items())
        + f"; {args.diameter_mm} mm across, {args.height_mm} mm high; aluminium "
        + ("hard voxels" if args.hard_aluminium else "partial volume")
        + f", PSF tail {args.psf_tail}; geometry {GEOMETRY}, r_max from the fitted radius"
    )
    all_met = True
    for voxel_um in args.voxels_um:
        for artefacts in (False, True):
            spec = phantom_spec(voxel_um, artefacts, args)
            began = time.perf_counter()
            acc = score_phantom(spec, noise_seed=args.noise_seed, **GEOMETRY)
            wall = time.perf_counter() - began
            n_vox = spec.shape[0] * spec.shape[1] * spec.shape[2]
            all_met &= report(voxel_um, artefacts, acc, wall, n_vox)
    print("\nall accuracy targets met" if all_met else "\naccuracy targets NOT met")
    return 0 if all_met else 1


if __name__ == "__main__":
    sys.exit(main())
