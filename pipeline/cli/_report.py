"""Sub-command ``compax report``: the HTML comparison report."""

from __future__ import annotations

import argparse

from pipeline.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``report`` to the ``compax`` parser."""
    parser = subparsers.add_parser(
        "report",
        help="build the HTML comparison report from workflow results",
        description="Write a self-contained report folder (index.html + figures/) comparing "
        "specimens, formulations, loading states and test reductions.",
    )
    parser.add_argument("--config", default="config/config.yaml", help="workflow config")
    parser.add_argument("--results", default="results", help="workflow results folder")
    parser.add_argument("--out", default="results/report", help="report folder to write")
    parser.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from pipeline.report.build import build_report

    index = build_report(load_config(args.config), args.results, args.out)
    print(f"report: {index}")
    return 0
