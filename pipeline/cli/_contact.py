"""Sub-commands ``compax contact-figures``, ``compax packing-figures`` and
``compax plastic-compaction`` (report curves)."""

from __future__ import annotations

import argparse
import math

from pipeline.cli import add_progress_option
from pipeline.config import schema_default

#: CLI flag -> (key of the ``packing.plastic`` config block, type, help)
_PLASTIC = {
    "particles": (int, "spheres of the packing"),
    "seed": (int, "seed of the random packing"),
    "target_density": (float, "relative density at the end of loading"),
    "loading_steps": (int, "recorded loading steps"),
    "unloading_steps": (int, "recorded unloading steps (per chunk, plastic laws)"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``contact-figures``, ``packing-figures`` and ``plastic-compaction`` to the
    ``compax`` parser."""
    contact = subparsers.add_parser(
        "contact-figures",
        help="curves of the contact laws (Figs 2.9, 3.19-3.21) for the report",
        description="Write F/(pi R^2), a/R and the normalized hardness against gamma/2R for "
        "the rubber sphere of Ch. 2 (Hertz, nonlocal, 2/3/4-term corrections) and the "
        "semi-mechanistic law at the smallest and largest lambda of Table 3.2, with an "
        "index figures.json.",
    )
    contact.add_argument("--out", required=True, help="output folder")
    contact.set_defaults(func=_contact_figures)
    packing = subparsers.add_parser(
        "packing-figures",
        help="particle-mechanics solver curves (single particle, die compaction) for the report",
        description="Run the quasi-static packing solver on the single-particle configurations "
        "of Fig. 2.6 and a small die compaction, and write their figures with an index "
        "figures.json.",
    )
    packing.add_argument("--out", required=True, help="output folder")
    packing.set_defaults(func=_packing_figures)
    plastic = subparsers.add_parser(
        "plastic-compaction",
        help="elasto-plastic die compaction of a small packing for the report (issue 25)",
        description="Compact one random packing of MCC-like spheres (E = 10 GPa, nu = 0.3, "
        "sigma_y = 50 MPa) in a die with the similarity solution, the semi-mechanistic DC "
        "law and Hertz, loading then unloading; write the pressure-density, Heckel and "
        "contact-state figures with an index figures.json, each run's dataset "
        "compaction_<law>.nc and summary.csv (max density, springback, residual die-wall "
        "pressure, Heckel P_y and r^2, energy balance error, wall time). The defaults are "
        "those of packing.plastic in config/schema/config.schema.json.",
    )
    plastic.add_argument("--out", required=True, help="output folder")
    for key, (kind, text) in _PLASTIC.items():
        default = schema_default("packing", "plastic", key)
        plastic.add_argument(
            f"--{key.replace('_', '-')}",
            type=kind,
            default=default,
            help=f"{text} (packing.plastic.{key}, default {default})",
        )
    add_progress_option(plastic, "the runs")
    plastic.set_defaults(func=_plastic_compaction)


def _contact_figures(args: argparse.Namespace) -> int:
    from pipeline.report.figures import write_contact_figures

    figures = write_contact_figures(args.out)
    print(f"{len(figures)} figures -> {args.out}")
    return 0


def _packing_figures(args: argparse.Namespace) -> int:
    from pipeline.report.figures import write_packing_figures

    figures = write_packing_figures(args.out)
    print(f"{len(figures)} figures -> {args.out}")
    return 0


def _plastic_compaction(args: argparse.Namespace) -> int:
    from pipeline.report.figures import write_plastic_figures

    settings = {key: getattr(args, key) for key in _PLASTIC}
    done = write_plastic_figures(args.out, settings, progress=args.progress)
    semi = done["summary"].set_index("law").loc["semimechanistic"]
    P_y = semi["heckel_yield_pressure_MPa"]
    heckel = "no Heckel fit" if math.isnan(P_y) else f"Heckel P_y {P_y:.3g} MPa"
    print(
        f"{len(done['figures'])} figures, {len(done['summary'])} die compactions of "
        f"{args.particles} spheres; semi-mechanistic: springback {semi['springback']:.3g}, "
        f"{heckel} -> {args.out}"
    )
    return 0
