"""Sub-commands ``compax contact-figures`` and ``compax packing-figures`` (report curves)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``contact-figures`` and ``packing-figures`` to the ``compax`` parser."""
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
