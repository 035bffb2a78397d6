"""``omnispin demo``: analyse the shipped reference vehicles and write a figure."""

from __future__ import annotations

import argparse
from pathlib import Path

from studies.monospinner_fit import THESIS_SPECTRUM
from toolbox.cli.monospinner import report
from toolbox.monospinner.analysis import analysis_summary, analyze
from toolbox.monospinner.params import MonospinnerParams
from toolbox.plotting.monospinner import plot_analysis


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    parser = subparsers.add_parser(
        "demo",
        help="analyse the reference vehicles and write a figure",
        description="Hover solution, spectrum and controllability verdict of the reference "
        "Monospinner, with a figure.",
    )
    parser.add_argument(
        "--out", default="omnispin-out", metavar="DIR", help="output folder (default: %(default)s)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the reference Monospinner's analysis and save its figure."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    analysis = analyze(MonospinnerParams.reference())
    print(report(analysis_summary(analysis)))
    figure = out / "monospinner_analysis.png"
    plot_analysis(analysis, figure, reference_spectrum=THESIS_SPECTRUM)
    print(f"figure: {figure}")
    return 0
