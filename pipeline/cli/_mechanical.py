"""Sub-commands of the mechanical-test stage: ``demo-data``, ``reduce-test``,
``summarize-tests`` (:mod:`pipeline.mechanical`, :mod:`pipeline.synthetic.demo`)."""

from __future__ import annotations

import argparse
import sys

from pipeline.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the test-stage sub-commands to the ``compax`` parser."""
    demo = subparsers.add_parser(
        "demo-data",
        help="generate the bundled synthetic dataset named by the sheets",
        description="Write one synthetic MTS export per row of the test sheet (model "
        "presets, thesis test programme, mating toe, noise); deterministic by seed.",
    )
    demo.add_argument("--config", default="config/config.yaml", help="workflow config")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_demo_data)

    reduce = subparsers.add_parser(
        "reduce-test",
        help="reduce one mechanical test to nominal curve and metrics",
        description="Read the raw export of one test of the sheet, convert it to nominal "
        "strain and stress, detect the mating toe and write curve.nc, summary.json and, "
        "for cyclic tests, cycles.csv (per-cycle metrics).",
    )
    reduce.add_argument("--config", default="config/config.yaml", help="workflow config")
    reduce.add_argument("--test", required=True, help="test_id of the test sheet")
    reduce.add_argument("--out-dir", required=True, help="output folder of this test")
    reduce.set_defaults(func=_reduce_test)

    summary = subparsers.add_parser(
        "summarize-tests",
        help="cross-test tables: summary, strain-level rule, virgin vs aged",
    )
    summary.add_argument("--config", default="config/config.yaml", help="workflow config")
    summary.add_argument("--results", required=True, help="folder with one folder per test")
    summary.set_defaults(func=_summarize_tests)


def _demo_data(args: argparse.Namespace) -> int:
    from pipeline.synthetic.demo import write_demo_tests

    cfg = load_config(args.config)
    written = write_demo_tests(cfg, progress=not args.quiet)
    print(f"synthetic dataset: {len(cfg.tests)} tests, {len(written)} file(s) (re)written")
    return 0


def _reduce_test(args: argparse.Namespace) -> int:
    from pipeline.mechanical import reduce_test

    summary = reduce_test(load_config(args.config), args.test, args.out_dir)
    for notice in summary.get("notices", []):
        print(f"compax reduce-test: notice: {notice}", file=sys.stderr)
    print(f"{args.test}: {summary['kind']}, {summary['n_samples']} samples -> {args.out_dir}")
    return 0


def _summarize_tests(args: argparse.Namespace) -> int:
    from pipeline.mechanical import summarize_tests

    tables = summarize_tests(load_config(args.config), args.results)
    print(f"summarized {len(tables['summary'])} tests -> {args.results}")
    return 0
