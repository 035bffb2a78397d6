"""``omnispin omav analyze``: hover, controllability and wrench envelope of one Omav."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from omnispin.solvers.wrench_envelope import sphere_directions
from omnispin.toolbox.cli.main import EXIT_NO_HOVER, json_text, output_directory
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.omav.analysis import (
    LEVEL,
    analysis_summary,
    analyze,
    hover_attitude,
    trajectory_demand,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.omav import plot_analysis

__all__ = ["FIGURE", "register", "report", "run_analyze"]

#: File name of the figure ``--out DIR`` writes.
FIGURE = "omav_analysis.png"


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``analyze`` to the ``omav`` command group."""
    parser = commands.add_parser(
        "analyze",
        help="hover solution, controllability and wrench envelope of one vehicle",
        description="Hover solution at an attitude (level by default; the QP allocation "
        "(5.8)), linearisation of the rigid body (5.1) about it and its controllability "
        "through the wrench and through the 18 actuators (PBH), the largest force with zero "
        "torque along every body direction (at which attitudes the vehicle can hover) and the "
        "torque available in hover.",
    )
    parser.add_argument("--params", type=Path, metavar="FILE",
                        help="Omav parameter file (default: the reference vehicle)")  # fmt: skip
    parser.add_argument(
        "--resolution-deg", type=float, default=10.0, metavar="DEG",
        help="grid spacing of the force envelope in elevation and azimuth; must divide 90 "
        "(default: %(default)s)",
    )  # fmt: skip
    for angle in ("roll", "pitch"):
        parser.add_argument(
            f"--{angle}-deg", type=float, default=0.0, metavar="DEG",
            help=f"{angle} of the hover attitude analysed (default: level)",
        )  # fmt: skip
    add_trajectory_argument(
        parser, "also what flying this reference exactly asks: its wrench's margin to the "
        "envelope, the allocated rotor thrusts and the tilt servos' rates",
    )
    parser.add_argument("--out", type=output_directory, metavar="DIR",
                        help=f"write the figure {FIGURE} into DIR")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_analyze)


def run_analyze(args: argparse.Namespace) -> int:
    """Analyse the vehicle; print the JSON summary or a readable report; write the figure."""
    try:  # a grid finer than a degree would take hours
        if not args.resolution_deg >= 1.0:
            raise ValueError
        sphere_directions(args.resolution_deg)
    except ValueError:
        raise ParameterError("--resolution-deg", "must divide 90, from 1 to 90 degrees "
                             f"(got {args.resolution_deg:g})") from None  # fmt: skip
    for option, value in (("--roll-deg", args.roll_deg), ("--pitch-deg", args.pitch_deg)):
        if not (math.isfinite(value) and abs(value) <= 180.0):
            raise ParameterError(option, f"must be within [-180, 180] degrees (got {value:g})")
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    q_bar = hover_attitude(math.radians(args.roll_deg), math.radians(args.pitch_deg))
    analysis = analyze(params, args.resolution_deg, q_bar)
    demand = None
    if args.trajectory is not None:
        reference = reference_trajectory(args.trajectory, args.trajectory_smoothing)
        demand = trajectory_demand(params, reference)
    summary = analysis_summary(analysis, demand)
    figure = None if args.out is None else plot_analysis(analysis, args.out / FIGURE, demand)
    print(json_text(summary, 2) if args.json else report(summary))
    if figure is not None and not args.json:
        print(f"figure: {figure}")
    return 0 if summary["hover"]["status"] == "exact" else EXIT_NO_HOVER


def _force(value: float | None, direction: list[float]) -> str:
    if value is None:
        return "none found"
    return f"{value:.2f} N along (" + ", ".join(f"{c:+.2f}" for c in direction) + ")"


def _signed(points: dict[str, float | None]) -> str:
    values = [points["negative"], points["positive"]]
    return " / ".join("-" if v is None else f"{v:.2f}" for v in values)


def report(summary: dict[str, Any]) -> str:
    """Readable form of :func:`omnispin.toolbox.omav.analysis.analysis_summary`."""
    hover = summary["hover"]
    envelope = summary["force_envelope"]
    q = hover["attitude_quaternion"]
    where = "level" if q == LEVEL.tolist() else "at q = (" + ", ".join(f"{c:.4f}" for c in q) + ")"
    lines = [
        f"Omav {summary['vehicle']!r} (weight {summary['weight_N']:.2f} N)",
        f"Hover solution, {where} (QP allocation (5.8)): {hover['status']}",
        "  rotor thrusts [N]  " + " ".join(f"{f:.3f}" for f in hover["rotor_thrusts_N"]),
        "  tilt angles [deg]  " + " ".join(f"{round(a, 1) + 0.0:.1f}" for a in hover["tilt_deg"]),
        "Decomposed allocation matrix (5.8): condition number "
        f"{summary['decomposed_condition_number']:.3g}",
    ]
    if summary["actuation_rank"] is not None:
        sigma = summary["actuation_singular_values"]
        lines += [
            "Linearisation about hover (5.1), state (p, v, phi, omega)",
            f"  actuation Jacobian dh/du (5.2)     rank {summary['actuation_rank']}/6, "
            f"singular values {sigma[0]:.3g} ... {sigma[-1]:.3g}",
            "  controllable through the wrench    "
            + ("yes" if summary["wrench_controllable"] else "no"),
            "  controllable through the actuators "
            + ("yes" if summary["actuator_controllable"] else "no"),
        ]
    lines += [
        f"Force envelope (zero torque, every {envelope['resolution_deg']:g} deg of body "
        "direction)",
        f"  largest  {_force(envelope['max_N'], envelope['max_direction'])}",
        f"  smallest {_force(envelope['min_N'], envelope['min_direction'])}"
        + ("" if envelope["min_N"] is None else
           f" = {envelope['min_thrust_to_weight']:.2f} times the weight"),
        "  hovers at any attitude             "
        + ("yes" if envelope["hover_at_any_attitude"] else
           f"no ({100 * envelope['hover_fraction']:.1f} % of the body directions carry the "
           "weight)"),
        f"Torque available in hover, {where} [N m], negative / positive",
    ]  # fmt: skip
    for axis, points in summary["torque_in_hover_N_m"].items():
        lines.append(f"  about body {axis}  {_signed(points)}")
    flown = summary.get("trajectory")
    if flown is not None:
        margin = flown["wrench_margin_min"]
        lines += [
            f"Trajectory {flown['name']!r} flown exactly ({flown['duration_s']:g} s, allocated "
            f"at {flown['rate_hz']:g} Hz): " + ("within the bounds" if flown["within_bounds"]
                                                 else "NOT within the bounds"),
            "  wrench margin to the envelope      "
            + ("none found" if margin is None else
               f"at least {margin:.2f} times (at {flown['wrench_margin_at_s']:.2f} s)"),
            f"  rotor thrusts                      {flown['rotor_thrust_min_N']:.2f} to "
            f"{flown['rotor_thrust_max_N']:.2f} N",
            f"  tilt servo rate                    up to {flown['tilt_rate_max_rad_s']:.2f} "
            f"rad/s (at {flown['tilt_rate_max_at_s']:.2f} s) of "
            f"{flown['tilt_rate_limit_rad_s']:g}",
        ]  # fmt: skip
    return "\n".join(lines)
