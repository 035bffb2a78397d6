"""``omnispin demo``: analyse the shipped reference vehicles and write figures."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from omnispin.solvers.compensation import GPCompensator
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
from omnispin.toolbox.omav.mismatch_learning import learn_mismatch, training_data
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import DefaultMismatch
from omnispin.toolbox.omav.simulation import simulate, tracking_errors
from omnispin.toolbox.omav.trajectories import excited, trajectory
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
        "nominal and the default mismatched plant, then with the GP compensation of the "
        "default plant's mismatch learned from two excited tilt sweeps.",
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
    default = DefaultMismatch(omav, seed=0)
    for name, plant in (("nominal", "nominal"), ("default", default)):
        _fly_figure8(omav, plant, None, out, name, f"{name} plant")
    # Part B1: learn the default plant's mismatch as `omnispin omav learn` does, compensate it
    data = training_data(omav, excited(trajectory("tilt-sweep")), plant=default, seeds=(0, 1))
    model = learn_mismatch(data, n_points=200, restarts=1, seed=0)
    path = model.save(out / "omav_mismatch_model.npz")
    print(f"Learned mismatch (5.10): GPs of the torques on 200 of {data.wrench_cmd.shape[0]} "
          f"samples of two excited tilt sweeps on the default plant, {path}")  # fmt: skip
    _fly_figure8(omav, default, GPCompensator(model), out, "default_compensated",
                 "default plant, GP compensation (5.15)")  # fmt: skip
    return 0


def _fly_figure8(omav: OmavParams, plant: Any, compensator: Any, out: Path, name: str,
                 label: str) -> None:  # fmt: skip
    """Fly the figure-8, print its tracking errors and write its figures."""
    log = simulate(omav, trajectory("figure8"), plant=plant, compensator=compensator)
    errors = tracking_errors(log)
    rms = ", ".join(f"{e:.3f}" for e in errors["attitude_rms_deg"])
    pos = ", ".join(f"{1000 * e:.1f}" for e in errors["position_rms_m"])
    paths = plot_flight(log, out / f"omav_figure8_{name}", f"figure8, {label}")
    flight_log = log.write_csv(out / f"omav_figure8_{name}" / "omav_fly_log.csv")
    print(f"  {label}: attitude RMS ({rms}) deg, position RMS ({pos}) mm")
    print(f"    figures: {', '.join(str(p) for p in paths)}; flight log: {flight_log}")
