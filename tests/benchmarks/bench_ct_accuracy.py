"""Micro-CT quantification accuracy: segmentation + tessellation against phantom ground truth.

Run ``python tests/benchmarks/bench_ct_accuracy.py`` (``make bench``). It scores
``ct-segment`` + ``ct-tessellate`` (:func:`pipeline.ct.score_phantom_estimates`) on uniform
85-15 phantoms (no true radial trend) at 10 µm and 20 µm voxels, each without and with
cupping (+ beam hardening) and ring artefacts, and prints the figures of issue 22's "Done
when" for the two estimates side by side: the hard labels' fractions (CT-Analyser's) and
the soft, partial-volume-aware fractions that the tessellation reports by default
(:mod:`pipeline.ct._soft`). Per phase: the largest interior ring error (rings of 0.25 mm,
averaged over 20 sectors and 3 discs) against 0.5 pp (aluminium 0.3 pp), the rim ring
against 1 pp, the radial trend of the ring error against 0.3 pp/mm, the element
(disc × sector × ring) mean absolute error, and voxel recall, precision and F1 of the
labels; the specimen volume error against 0.1 %. At 20 µm the aluminium ring errors are
held to 0.5 pp. A uniform phantom cannot tell an estimate from a constant, so every case
also prints the ring error and element MAE a constant (the global fraction in every
element) would have,
and a "tracking" case with a true radial trend (``--enrichment``: sucrose +e at the axis,
−e at the rim, binder, pores and aluminium the other way) is scored at each voxel size
without targets. A missed target of the soft estimate prints "NOT met" and the exit status
is 1 (the hard estimate's verdicts are printed beside it).

Every case is scored on several independent phantoms (``--seeds``: structure seeds, each
with its own noise seed), because one 0.6 mm phantom's five-ring slope scatters by about
±0.3 pp/mm, the size of the trend target. Each phantom's figures are printed, then the
pooled ones (:func:`pipeline.ct.pool_accuracies`): the ring errors averaged over the
phantoms and their largest interior value and rim ring, the trend fitted to all phantoms'
ring errors with its standard error from the phantom-to-phantom scatter of the slopes
(s/√n), and the mean element MAE, F1 and volume error. The issue's ring figures are means
over sectors and discs; a mean over independent phantoms as well is the same estimator
with more samples, so the ring and rim verdicts use the mean ring errors. The trend verdict
uses the pooled slope and says whether it is distinguishable from zero (|slope| > 2 SE; with
n − 1 degrees of freedom, about a 90 % interval at six phantoms).
By default the clean cases, which hold the "Done when" targets, are scored on six phantoms
and the artefacts and tracking cases on the first three (their trends miss the target by
several times, or have none); the reasons and figures are in ``docs/ct-accuracy.md``
("Trend over independent phantoms"). The default takes 2–8 min on 2 cores, by their load.
Options:

``--diameter-mm 2.9 --height-mm 0.6``  the phantom (default: 5.7 Mvox at 10 µm; the
                                      thesis's specimen is
                                      ``--diameter-mm 25.2 --height-mm 9.54``);
``--voxels-um 10 20``                 voxel sizes;
``--cases clean artefacts tracking``  which phantoms to score;
``--enrichment 0.05``                 sucrose excess at the axis of the tracking case;
``--noise-scale 1``                   width of the soft thresholds in noise σ
                                      (:class:`pipeline.ct.SoftFractionOptions`);
``--max-air-fraction 0.3``            cap of the air share of the edge correction;
``--no-edge-correction``              soft fractions without the air at the surface removed;
``--hard-aluminium``                  aluminium as hard-labelled voxels instead of partial
                                      volume (sub-voxel grains, as real scans show them);
``--psf-tail 0.1``                    share of the PSF in a 3-voxel tail (default 0);
``--seeds 0 1 2 3 4 5 --noise-seed 1`` structure seeds of the clean cases' phantoms; the
                                      i-th gets scan-noise seed ``noise_seed + i``
                                      (``--seeds 5 --noise-seed 2``: one phantom, seeds
                                      5 and 2);
``--other-phantoms 3``                how many of them (the first) the artefacts and
                                      tracking cases use.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GEOMETRY = {"n_discs": 3, "n_sectors": 20, "ring_width_mm": 0.25}
RING_TARGET_PP = {"pore": 0.5, "binder": 0.5, "sucrose": 0.5, "aluminium": 0.3}
RIM_TARGET_PP = 1.0
TREND_TARGET_PP_MM = 0.3
VOLUME_TARGET_PCT = 0.1
AL_RING_TARGET_20UM_PP = 0.5
POROSITY = 0.0934
CASES = ("clean", "artefacts", "tracking")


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


def phantom_spec(voxel_um: float, artefacts: bool, args, seed: int, enrichment: float = 0.0):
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
        core_enrichment=enrichment,
        seed=seed,
        **imaging,
    )


def verdict(value: float, target: float) -> str:
    return "met" if abs(value) <= target else "NOT met"


def _checks(voxel_um: float, phase: str, row) -> tuple[float, list]:
    """The ring target of a phase and its (value, target) checks at this voxel size."""
    if voxel_um <= 10:
        ring_t = RING_TARGET_PP[phase]
        return ring_t, [
            (row["max_ring_error_pp"], ring_t),
            (row["rim_error_pp"], RIM_TARGET_PP),
            (row["trend_pp_per_mm"], TREND_TARGET_PP_MM),
        ]
    if phase == "aluminium":
        return AL_RING_TARGET_20UM_PP, [(row["max_ring_error_pp"], AL_RING_TARGET_20UM_PP)]
    return math.nan, []


def _constant_errors(acc) -> dict[str, tuple[float, float]]:
    """Largest interior ring error and element MAE (pp) of a constant estimate: the global
    true fraction in every element (of the phantoms' mean ring profile when pooled)."""
    rings = acc.rings[~acc.rings["rim"]]
    truth = acc.phases.set_index("phase")["true_fraction"]
    elements = acc.elements.groupby("phase", sort=False)["true_fraction"]
    return {
        phase: (
            100 * float((group["true_fraction"] - truth[phase]).abs().max()),
            100 * float((elements.get_group(phase) - truth[phase]).abs().mean()),
        )
        for phase, group in rings.groupby("phase", sort=False)
    }


def _interior_rings(acc, phase: str, column: str = "error_pp"):
    """One column of a phase's interior rings (the rim ring left out), ring 1 first."""
    rings = acc.rings[~acc.rings["rim"] & (acc.rings["phase"] == phase)]
    return rings[column].to_numpy()


def _figures(row) -> str:
    """max|ring|, rim, trend (± SE when pooled) and element MAE of one phases row."""
    se = row.get("trend_se_pp_per_mm", math.nan)
    trend = f"{row['trend_pp_per_mm']:+7.3f}" + (f"±{se:5.3f}" if math.isfinite(se) else "")
    return (
        f"{row['max_ring_error_pp']:9.2f} {row['rim_error_pp']:+6.2f} {trend:>13s} "
        f"{row['element_mae_pp']:5.2f}"
    )


def report(voxel_um: float, case: str, runs: list, wall_s: float, n_vox: int) -> bool:
    """Print one case's figures per phantom and pooled, hard | soft; True when the pooled
    soft estimate meets its targets.

    ``runs`` holds ``(seed, noise_seed, scores)`` per phantom, ``scores`` as
    :func:`pipeline.ct.score_phantom_estimates` returns them.
    """
    from pipeline.ct import pool_accuracies

    label = {
        "clean": "no cupping, no rings",
        "artefacts": "cupping + beam hardening + rings",
        "tracking": "tracking: a true radial trend, no targets",
    }[case]
    names = [f"{seed}/{noise}" for seed, noise, _ in runs]
    print(
        f"\n== {voxel_um:g} um voxels, {label}: {n_vox / 1e6:.1f} Mvox, {len(runs)} phantom(s)"
        f" (structure/noise seeds {', '.join(names)}), {wall_s:.1f} s"
    )
    pooled = {
        name: pool_accuracies([scores[name] for _, _, scores in runs]) for name in ("hard", "soft")
    }
    hard, soft = pooled["hard"], pooled["soft"]
    print("   ring errors (pp, compax - truth), interior rings of 0.25 mm, hard | soft:")
    for phase in hard.phases["phase"]:
        rows = [
            (name, [_interior_rings(scores[e], phase) for e in ("hard", "soft")])
            for name, (_, _, scores) in zip(names, runs, strict=True)
        ]
        if len(runs) > 1:
            rows.append(("mean", [_interior_rings(pooled[e], phase) for e in ("hard", "soft")]))
            rows.append(
                (
                    "± SE",
                    [_interior_rings(pooled[e], phase, "error_se_pp") for e in ("hard", "soft")],
                )
            )
        for name, errors in rows:
            fmt = "6.2f" if name == "± SE" else "+6.2f"
            text = " | ".join(" ".join(f"{e:{fmt}}" for e in values) for values in errors)
            print(f"     {phase:9s} {name:>5s} {text}")
    if case == "tracking":
        print("   true ring fractions (%, mean of the phantoms):")
        for phase in hard.phases["phase"]:
            true = _interior_rings(hard, phase, "true_fraction")
            print(f"     {phase:9s} " + " ".join(f"{100 * f:6.2f}" for f in true))
    header = f"{'max|ring|':>9s} {'rim':>6s} {'trend':>13s} {'MAE':>5s}"
    print(f"   per phantom: {'phase':9s} hard: {header}   soft: {header}     F1  volume")
    for name, (_, _, scores) in zip(names, runs, strict=True):
        phases = {e: scores[e].phases.set_index("phase") for e in ("hard", "soft")}
        for phase, row in phases["hard"].iterrows():
            print(
                f"   {name:>11s}  {phase:9s}       {_figures(row)}"
                f"         {_figures(phases['soft'].loc[phase])} {row['f1']:6.3f}"
                f" {scores['hard'].volume_error_pct:+.3f} %"
            )
    print(
        f"   pooled over {len(runs)} phantom(s): ring figures of the mean ring errors, trend"
        " fitted to all phantoms' rings ± its SE (scatter of the phantoms' slopes / sqrt n):"
    )
    print(
        f"   {'phase':9s} {'target':>6s}   hard: {header}   soft: {header} {'verdict':7s}"
        f" {'const.':>6s} {'MAE':>5s}  recall  prec.    F1"
    )
    constant = _constant_errors(hard)
    ok = True
    soft_phases = soft.phases.set_index("phase")
    for _, row in hard.phases.iterrows():
        phase = row["phase"]
        srow = soft_phases.loc[phase]
        ring_t, checks = _checks(voxel_um, phase, srow)
        if case == "tracking":
            mark = ""
        else:
            marks = [verdict(v, t) for v, t in checks]
            ok &= all(m == "met" for m in marks)
            mark = ("met" if all(m == "met" for m in marks) else "NOT met") if marks else ""
        print(
            f"   {phase:9s} {ring_t:6.2f}         {_figures(row)}         {_figures(srow)}"
            f" {mark:7s} {constant[phase][0]:6.2f} {constant[phase][1]:5.2f}"
            f"  {row['recall']:6.3f} {row['precision']:6.3f} {row['f1']:6.3f}"
        )
    if len(runs) > 1:
        words = []
        for phase, srow in soft_phases.iterrows():
            slope, two_se = srow["trend_pp_per_mm"], 2 * srow["trend_se_pp_per_mm"]
            nonzero = "distinguishable" if abs(slope) > two_se else "not distinguishable"
            words.append(f"{phase} {slope:+.3f} ± {two_se:.3f} ({nonzero} from 0)")
        print("   soft trend, pooled ± 2 SE (pp/mm): " + ", ".join(words))
    if case != "tracking":
        hard_marks = []
        for _, row in hard.phases.iterrows():
            _, checks = _checks(voxel_um, row["phase"], row)
            hard_marks += [verdict(v, t) for v, t in checks]
        met = sum(m == "met" for m in hard_marks)
        print(f"   (hard labels meet {met} of the {len(hard_marks)} targets of this case)")
    volume = hard.volume_error_pct
    se = float(hard.specimen["volume_error_se_pct"].iloc[0])
    text = f"{volume:+.3f} %" + (f" ± {se:.3f}" if math.isfinite(se) else "")
    if voxel_um <= 10 and case != "tracking":
        mark = verdict(volume, VOLUME_TARGET_PCT)
        ok &= mark == "met"
        print(f"   specimen volume error {text} (target <= {VOLUME_TARGET_PCT} %): {mark}")
    else:
        print(f"   specimen volume error {text}")
    phases = hard.phases.set_index("phase")
    chance = phases.loc["aluminium", "true_fraction"]
    print(f"   aluminium recall {phases.loc['aluminium', 'recall']:.3f} (chance {chance:.3f})")
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--diameter-mm", type=float, default=2.9)
    parser.add_argument("--height-mm", type=float, default=0.6)
    parser.add_argument("--voxels-um", type=float, nargs="+", default=[10.0, 20.0])
    parser.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    parser.add_argument("--enrichment", type=float, default=0.05)
    parser.add_argument("--noise-scale", type=float, default=1.0)
    parser.add_argument("--max-air-fraction", type=float, default=0.3)
    parser.add_argument("--no-edge-correction", dest="edge_correction", action="store_false")
    parser.add_argument("--hard-aluminium", action="store_true")
    parser.add_argument("--psf-tail", type=float, default=0.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--other-phantoms", type=int, default=3)
    parser.add_argument("--noise-seed", type=int, default=1)
    args = parser.parse_args(argv)
    if args.other_phantoms < 1:
        parser.error(f"--other-phantoms: expected at least 1, got {args.other_phantoms}")

    from pipeline.ct import SoftFractionOptions, score_phantom_estimates

    soft = replace(
        SoftFractionOptions(),
        noise_scale=args.noise_scale,
        edge_correction=args.edge_correction,
        max_air_fraction=args.max_air_fraction,
    )
    fractions = fractions_85_15()
    print(
        "85-15 phantom, volume fractions "
        + ", ".join(f"{k} {v:.4f}" for k, v in fractions.items())
        + f"; {args.diameter_mm} mm across, {args.height_mm} mm high; aluminium "
        + ("hard voxels" if args.hard_aluminium else "partial volume")
        + f", PSF tail {args.psf_tail}; geometry {GEOMETRY}, r_max from the fitted radius; "
        + f"soft fractions {soft.as_dict()}"
    )
    all_met = True
    for voxel_um in args.voxels_um:
        for case in args.cases:
            enrichment = args.enrichment if case == "tracking" else 0.0
            began = time.perf_counter()
            runs = []
            seeds = args.seeds if case == "clean" else args.seeds[: args.other_phantoms]
            for i, seed in enumerate(seeds):
                spec = phantom_spec(voxel_um, case == "artefacts", args, seed, enrichment)
                noise_seed = args.noise_seed + i
                scores = score_phantom_estimates(
                    spec, noise_seed=noise_seed, soft=soft, **GEOMETRY
                )
                runs.append((seed, noise_seed, scores))
            wall = time.perf_counter() - began
            n_vox = spec.shape[0] * spec.shape[1] * spec.shape[2]
            all_met &= report(voxel_um, case, runs, wall, n_vox)
    print(
        "\nall accuracy targets of the soft estimate met"
        if all_met
        else "\naccuracy targets of the soft estimate NOT met"
    )
    return 0 if all_met else 1


if __name__ == "__main__":
    sys.exit(main())
