"""``omnispin monospinner monte-carlo``: the robustness test of Part A section 5.2.

Perturbed vehicles (mass, inertia and drag factors uniform within ``--perturbation``) fly the
nominal controller from hover with the noise of (4.47), (4.50) in one compiled batch
(:func:`omnispin.toolbox.monospinner.monte_carlo`); a vehicle farther than the failure
distance at the end, or diverged, fails. The Omav's counterpart is ``omav monte-carlo``.
JSON keys in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.toolbox.cli.main import json_text, output_directory, seed_argument
from omnispin.toolbox.monospinner.control import design_controller
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.monospinner.robustness import monte_carlo
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.monospinner import plot_monte_carlo

__all__ = ["FIGURE", "register", "run_monte_carlo"]

#: The figure ``--out`` gets.
FIGURE = "monospinner_monte_carlo.png"
#: The perturbation of ``omnispin study monospinner-design`` (the thesis gives no percentage).
DEFAULT_PERTURBATION = 0.05


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``monte-carlo`` to the ``monospinner`` command group."""
    parser = commands.add_parser(
        "monte-carlo", help="the robustness test of section 5.2: perturbed vehicles from hover",
        description="Fly perturbed vehicles (mass, inertia, drag factors) with the nominal "
        "LQR and Kalman filter from hover, with noise, in one compiled batch; count those "
        "farther than the failure distance at the end.",
    )  # fmt: skip
    parser.add_argument("--vehicles", type=int, default=200,
                        help="perturbed vehicles (default: %(default)s, the thesis's)")
    parser.add_argument("--perturbation", type=float, default=DEFAULT_PERTURBATION,
                        help="largest relative perturbation of each parameter (default: "
                             "%(default)s, the design study's; the thesis gives none)")  # fmt: skip
    parser.add_argument("--duration", type=float, default=10.0,
                        help="flight time [s] (default: %(default)s)")
    parser.add_argument("--failure-distance", type=float, default=5.0, metavar="M",
                        help="distance from the reference at the end that fails [m] (default: "
                             "%(default)s)")  # fmt: skip
    parser.add_argument("--seed", type=seed_argument, default=0,
                        help="seed of the perturbations and the noise")
    parser.add_argument("--params", type=Path, help="the nominal vehicle (TOML)")
    parser.add_argument("--out", type=output_directory, metavar="DIR", help=f"write {FIGURE}")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_monte_carlo)


def run_monte_carlo(args: argparse.Namespace) -> int:
    """Fly the perturbed vehicles, print the failures, write the figure."""
    if args.vehicles < 1:
        raise ParameterError("--vehicles", f"must be a positive integer (got {args.vehicles})")
    if not (math.isfinite(args.perturbation) and 0.0 <= args.perturbation < 1.0):
        raise ParameterError("--perturbation", "must be in [0, 1)")
    for option, value in (("--duration", args.duration),
                          ("--failure-distance", args.failure_distance)):  # fmt: skip
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(option, "must be > 0")
    vehicle = (MonospinnerParams.reference() if args.params is None
               else MonospinnerParams.from_toml(args.params))  # fmt: skip
    design = design_controller(vehicle)
    start = time.perf_counter()
    result = monte_carlo(design, vehicle, n_vehicles=args.vehicles,
                         perturbation=args.perturbation, duration=args.duration,
                         seed=args.seed, failure_distance=args.failure_distance)  # fmt: skip
    seconds = time.perf_counter() - start
    finite = result.final_distance[np.isfinite(result.final_distance)]
    figure = (None if args.out is None
              else str(plot_monte_carlo(result, args.out / FIGURE)))  # fmt: skip
    summary: dict[str, Any] = {
        "vehicle": vehicle.name, "vehicles": result.n_vehicles,
        "perturbation": args.perturbation, "duration_s": args.duration,
        "failure_distance_m": args.failure_distance, "seed": args.seed,
        "failures": result.failures, "failure_rate": result.failure_rate,
        "diverged": int(np.sum(~result.finite)),
        "final_distance_m": {"median": float(np.median(finite)) if finite.size else None,
                             "max": float(np.max(finite)) if finite.size else None},
        "seconds": seconds, "figure": figure,
    }  # fmt: skip
    if args.json:
        print(json_text(summary))
        return 0
    print(f"{result.n_vehicles} vehicles perturbed by up to {100 * args.perturbation:g} %, "
          f"{args.duration:g} s from hover: {result.failures} failed "
          f"({100 * result.failure_rate:.1f} %; {summary['diverged']} diverged) in "
          f"{seconds:.1f} s")  # fmt: skip
    if finite.size:
        print(f"  distance from the reference at the end: median "
              f"{summary['final_distance_m']['median']:.3g} m, largest "
              f"{summary['final_distance_m']['max']:.3g} m")  # fmt: skip
    if figure is not None:
        print(f"figure {figure}")
    return 0
