"""``omnispin monospinner ...``: analysis of one Monospinner from a parameter file.

``analyze`` (here); ``params``, ``fly``, ``roa`` and ``codegen`` (their own modules).
"""

from __future__ import annotations

import argparse
from typing import Any

from omnispin.toolbox.cli import (
    flight_compare,
    monospinner_codegen,
    monospinner_compare,
    monospinner_fly,
    monospinner_monte_carlo,
    monospinner_roa,
    vehicle_params,
)
from omnispin.toolbox.cli.main import EXIT_NO_HOVER, json_text, output_directory
from omnispin.toolbox.monospinner.analysis import THESIS_SPECTRUM, analysis_summary, analyze
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.plotting.monospinner import plot_analysis

__all__ = ["FIGURE", "load_params", "register", "report", "run_analyze"]

#: File name of the figure ``analyze --out DIR`` writes.
FIGURE = "monospinner_analysis.png"


def load_params(path: str | None) -> MonospinnerParams:
    """The vehicle of ``--params FILE``, or the shipped reference vehicle."""
    return MonospinnerParams.reference() if path is None else MonospinnerParams.from_toml(path)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``monospinner`` command group."""
    parser = subparsers.add_parser("monospinner", help="Monospinner analysis and control")
    sub = parser.add_subparsers(dest="monospinner_command", metavar="SUBCOMMAND", required=True)
    analyze_parser = sub.add_parser(
        "analyze",
        help="hover solution, spectrum and controllability of one vehicle",
        description="Hover solution (4.11)-(4.12), linearization (4.33)-(4.43) and "
        "controllability (PBH, U0/Ui/Us) of one Monospinner.",
    )
    analyze_parser.add_argument(
        "--params", metavar="FILE", help="vehicle parameter file (default: reference vehicle)"
    )
    analyze_parser.add_argument(
        "--out", type=output_directory, metavar="DIR",
        help=f"write the figure {FIGURE} into DIR (the spectrum of A_c with the thesis's, "
        "the PBH distance to rank loss of every mode)",
    )  # fmt: skip
    analyze_parser.add_argument("--json", action="store_true", help="print one JSON object")
    analyze_parser.set_defaults(func=run_analyze)
    vehicle_params.register(sub, MonospinnerParams)
    monospinner_fly.register(sub)
    monospinner_roa.register(sub)
    monospinner_monte_carlo.register(sub)
    monospinner_codegen.register(sub)
    flight_compare.register(sub, monospinner_compare.MONOSPINNER)


def run_analyze(args: argparse.Namespace) -> int:
    """Analyse the vehicle; print the JSON summary or a readable report; write the figure."""
    analysis = analyze(load_params(args.params))
    summary = analysis_summary(analysis)
    figure = None
    if args.out is not None and summary["hover"]["exists"]:  # no spectrum without hover
        figure = args.out / FIGURE
        figure.parent.mkdir(parents=True, exist_ok=True)
        plot_analysis(analysis, figure, reference_spectrum=THESIS_SPECTRUM)
    print(json_text(summary, 2) if args.json else report(summary))
    if figure is not None and not args.json:
        print(f"figure: {figure}")
    return 0 if summary["hover"]["exists"] else EXIT_NO_HOVER


def _fmt_eig(z: list[float]) -> str:
    re, im = z
    if abs(im) < 1e-9:
        return f"{re:+.3f}"
    return f"{re:+.3f} {'+' if im >= 0 else '-'} {abs(im):.3f}i"


def report(summary: dict[str, Any]) -> str:
    """Readable form of :func:`omnispin.toolbox.monospinner.analysis.analysis_summary`."""
    hover = summary["hover"]
    lines = [f"Monospinner '{summary['vehicle']}'"]
    if not hover["exists"]:
        lines.append(f"  NO HOVER SOLUTION: {hover['reason']}")
        for c in hover["candidates"]:
            rates = ", ".join(f"{w:.2f}" for w in c["omega_body"])
            lines.append(f"    root: omega_B = ({rates}) rad/s, thrust {c['thrust']:.3f} N")
        return "\n".join(lines)
    rates = ", ".join(f"{w:.2f}" for w in hover["omega_body"])
    yes = {True: "yes", False: "no"}
    lines += [
        "Hover solution (4.11)-(4.12)",
        f"  body rates omega_BE^B   ({rates}) rad/s   |omega| = {hover['omega_bar']:.2f} rad/s",
        f"  thrust f_P              {hover['thrust']:.3f} N",
        f"  propeller speed Omega   {hover['prop_speed']:.1f} rad/s (relative to the body)",
        f"  circle radius |s_x^C|   {hover['radius'] * 1000:.2f} mm",
        f"  speed |v_y^C|           {hover['speed']:.3f} m/s",
        f"  distinct roots found    {len(hover['candidates'])}",
        "Spectrum of A_c (4.43)",
        "  " + ", ".join(_fmt_eig(z) for z in summary["eigenvalues"]),
        "Controllability (PBH)",
        f"  full twelve-state (A, B) stabilizable     {yes[summary['full_state_stabilizable']]}",
        f"  reduced (A11, B1) controllable            {yes[summary['reduced_controllable']]}",
        f"  reduced (A11, B1) stabilizable            {yes[summary['reduced_stabilizable']]}",
        f"  with motor state (A_c, B_c) controllable  {yes[summary['augmented_controllable']]}",
        f"  U0 rank {summary['u_tests']['U0_rank']}/4, Ui rank {summary['u_tests']['Ui_rank']}/4, "
        "Us ranks " + ", ".join(f"{u['rank']}/3" for u in summary["u_tests"]["Us"]),
    ]
    return "\n".join(lines)
