"""``omnispin demo``: analyse the shipped reference vehicles and write figures."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from omnispin.solvers.allocation import PinvAllocator
from omnispin.symbolic.omav import ACTUATORS, WRENCH
from omnispin.toolbox.cli.main import output_directory
from omnispin.toolbox.cli.monospinner import report
from omnispin.toolbox.monospinner.analysis import THESIS_SPECTRUM, analysis_summary, analyze
from omnispin.toolbox.monospinner.control import design_controller
from omnispin.toolbox.monospinner.flight import flight_summary, hand_launch
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from omnispin.toolbox.omav.simulation import simulate, tracking_errors
from omnispin.toolbox.omav.trajectories import trajectory
from omnispin.toolbox.plotting.monospinner import plot_analysis
from omnispin.toolbox.plotting.monospinner import plot_flight as plot_monospinner_flight
from omnispin.toolbox.plotting.omav import plot_flight

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    parser = subparsers.add_parser(
        "demo",
        help="analyse the reference vehicles and write figures",
        description="Hover solution, spectrum and controllability verdict of the reference "
        "Monospinner and the hand launch of Fig. 4.9; hover allocation and a 63-degree "
        "figure-8 flight of the reference Omav against the nominal and the default mismatched "
        "plant.",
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
    figure = out / "monospinner_analysis.png"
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
    hover = PinvAllocator(omav)(WRENCH.pack(F=[0.0, 0.0, omav.mass * omav.gravity], M=np.zeros(3)))
    print(f"Omav (reference): hover allocation ({hover.method}) {hover.status}")
    u = ACTUATORS.split(hover.u)
    print("  rotor thrusts [N]  " + " ".join(f"{f:.3f}" for f in u["f"]))
    print("  tilt angles [deg]  " + " ".join(f"{np.rad2deg(a):.1f}" for a in u["alpha"]))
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
