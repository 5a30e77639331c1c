"""Sub-command ``compax contact-figures``: the contact-law curves of the report."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.io import atomic_directory, provenance, write_json_atomic


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``contact-figures`` to the ``compax`` parser."""
    parser = subparsers.add_parser(
        "contact-figures",
        help="curves of the contact laws (Figs 2.9, 3.19-3.21) for the report",
        description="Write F/(pi R^2), a/R and the normalized hardness against gamma/2R for "
        "the rubber sphere of Ch. 2 (Hertz, nonlocal, 2/3/4-term corrections) and the "
        "semi-mechanistic law at the smallest and largest lambda of Table 3.2, with an "
        "index figures.json.",
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.set_defaults(func=_contact_figures)


def _contact_figures(args: argparse.Namespace) -> int:
    from pipeline.report._contact_figures import contact_figures

    out = Path(args.out)
    with atomic_directory(out) as tmp:
        figures = contact_figures(tmp)
        for figure in figures:
            figure["path"] = Path(figure["path"]).name
        write_json_atomic(tmp / "figures.json", {"figures": figures, "provenance": provenance()})
    print(f"{len(figures)} contact-law figures -> {out}")
    return 0
