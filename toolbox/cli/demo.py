"""``omnispin demo``: analyse the shipped reference vehicles and write figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from omnispin.toolbox.cli.main import output_directory
from omnispin.toolbox.cli.monospinner import FIGURE, report
from omnispin.toolbox.cli.omav_analyze import FIGURE as OMAV_FIGURE
from omnispin.toolbox.cli.omav_analyze import report as omav_report
from omnispin.toolbox.monospinner.analysis import THESIS_SPECTRUM, analysis_summary, analyze
from omnispin.toolbox.monospinner.control import design_controller
from omnispin.toolbox.monospinner.flight import flight_summary, hand_launch
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.omav.analysis import analysis_summary as omav_analysis_summary
from omnispin.toolbox.omav.analysis import analyze as analyze_omav
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from omnispin.toolbox.omav.simulation import simulate, tracking_errors
from omnispin.toolbox.omav.trajectories import trajectory
from omnispin.toolbox.plotting.monospinner import plot_analysis
from omnispin.toolbox.plotting.monospinner import plot_flight as plot_monospinner_flight
from omnispin.toolbox.plotting.omav import plot_analysis as plot_omav_analysis
from omnispin.toolbox.plotting.omav import plot_flight

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    parser = subparsers.add_parser(
        "demo",
        help="analyse the reference vehicles and write figures",
        description="Hover solution, spectrum and controllability verdict of the reference "
        "Monospinner and the hand launch of Fig. 4.9; hover solution, controllability and "
        "wrench envelope of the reference Omav and its 63-degree figure-8 flight against the "
        "nominal and the default mismatched plant.",
    )
    parser.add_argument(
        "--out", type=output_directory, default="omnispin-out", metavar="DIR",
        help="output folder (default: %(default)s)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print both reference vehicles' results and save the figures."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    monospinner = MonospinnerParams.reference()
    analysis = analyze(monospinner)
    print(report(analysis_summary(analysis)))
    figure = out / FIGURE
    plot_analysis(analysis, figure, reference_spectrum=THESIS_SPECTRUM)
    print(f"figure: {figure}")
    design = design_controller(monospinner)
    throw = hand_launch(design, monospinner)  # Fig. 4.9: 30 % too slow, 20 deg off
    summary = flight_summary(throw, design)
    verdict = "recovered" if summary["recovered"] else "NOT recovered"
    print(f"Hand launch (Fig. 4.9), LQR (4.44) with the Kalman filter (4.49): {verdict}, "
          f"{100 * summary['final_position_error_m']:.1f} cm from the release point after "
          f"{summary['duration_s']:g} s")  # fmt: skip
    figure = out / "monospinner_hand_launch.png"
    plot_monospinner_flight(throw, figure, "Hand launch of the reference Monospinner (Fig. 4.9)",
                            ((0.0, " release, control on"),))  # fmt: skip
    print(f"figure: {figure}\n")

    omav = OmavParams.reference()
    omav_analysis = analyze_omav(omav)
    print(omav_report(omav_analysis_summary(omav_analysis)))
    figure = plot_omav_analysis(omav_analysis, out / OMAV_FIGURE)
    print(f"figure: {figure}")
    print("Figure-8 up to 63 degrees, nominal controller (5.4)-(5.7)")
    for name, plant in (("nominal", "nominal"), ("default", DefaultMismatch(omav, seed=0))):
        log = simulate(omav, trajectory("figure8"), plant=plant)
        errors = tracking_errors(log)
        rms = ", ".join(f"{e:.3f}" for e in errors["attitude_rms_deg"])
        pos = ", ".join(f"{1000 * e:.1f}" for e in errors["position_rms_m"])
        paths = plot_flight(log, out / f"omav_figure8_{name}", f"figure8, {name} plant")
        print(f"  {name:8s} plant: attitude RMS ({rms}) deg, position RMS ({pos}) mm")
        print(f"           figures: {', '.join(str(p) for p in paths)}")
    return 0
