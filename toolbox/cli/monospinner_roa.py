"""``omnispin monospinner roa``: recovery probability of thrown Monospinners.

JSON keys (``--json``) are documented in ``docs/monospinner-simulation.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from omnispin.toolbox.cli.main import json_text, output_directory, seed_argument, strict_json
from omnispin.toolbox.cli.mpc_arguments import add_mpc_arguments, mpc_settings
from omnispin.toolbox.monospinner.blocks import ConstantGainEKF
from omnispin.toolbox.monospinner.control import (
    NoHoverSolutionError,
    UncontrollableDesignError,
    design_controller,
)
from omnispin.toolbox.monospinner.mpc import MPCController
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.monospinner.roa import ROA_ESTIMATORS, region_of_attraction
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.monospinner import plot_roa

__all__ = ["ROA_CONTROLLERS", "register", "run"]

#: Controllers ``--controller`` flies.
ROA_CONTROLLERS: tuple[str, ...] = ("lqr", "mpc")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``roa`` command to the ``monospinner`` group's subparsers."""
    p = subparsers.add_parser(
        "roa", help="map the recovery probability of thrown vehicles (region of attraction)"
    )
    p.add_argument("--params", type=Path, help="vehicle TOML file (default: the reference)")
    p.add_argument("--samples", type=int, default=2000, help="number of throws (default 2000)")
    p.add_argument("--seed", type=seed_argument, default=0, help="sampling and noise seed")
    p.add_argument("--controller", choices=ROA_CONTROLLERS, default="lqr",
                   help="the clipped LQR (4.44) or the thrust-constrained MPC "
                        "(default: %(default)s)")  # fmt: skip
    add_mpc_arguments(p)  # used with --controller mpc
    p.add_argument("--estimator", choices=ROA_ESTIMATORS, default="kalman",
                   help="the Kalman filter (4.49) or the constant-gain extended Kalman filter "
                        "(default: %(default)s)")  # fmt: skip
    p.add_argument(
        "--out", type=output_directory, default=Path("omnispin-out/roa"),
        help="output directory (default: %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the sampling, write ``roa.png`` and ``roa.json``; print JSON with ``--json``."""
    params = MonospinnerParams.from_toml(args.params) if args.params else (
        MonospinnerParams.reference()
    )
    if args.samples < 1:
        raise ParameterError("--samples", "must be >= 1")
    checked = mpc_settings(args, solver="osqp")  # with either controller: none silently unused
    settings = checked if args.controller == "mpc" else None
    try:
        design = design_controller(params)
    except (NoHoverSolutionError, UncontrollableDesignError) as exc:
        raise ParameterError("--params", f"must be a vehicle with an LQR design ({exc})") from None
    roa = region_of_attraction(
        design, params, n_samples=args.samples, seed=args.seed,
        controller=None if settings is None else MPCController(design, settings),
        estimator=ConstantGainEKF(design, params) if args.estimator == "ekf" else None,
        progress=not args.no_progress,
    )  # fmt: skip
    saturated = roa.saturated_at_release
    args.out.mkdir(parents=True, exist_ok=True)
    plot_roa(roa, args.out / "roa.png")
    summary = {
        "vehicle": params.name,
        "samples": int(roa.recovered.size),
        "seed": args.seed,
        "controller": args.controller,
        "estimator": args.estimator,
        "mpc": None if settings is None else {"horizon": settings.horizon, "block": settings.block,
                                               "iterations": settings.iterations},
        "recovered_fraction": float(np.mean(roa.recovered)),
        "saturated_at_release": int(saturated.sum()),
        "saturated_recovered_fraction": (float(np.mean(roa.recovered[saturated]))
                                         if saturated.any() else None),  # fmt: skip
        "recovery_time_median_s": (float(np.median(roa.recovery_time[roa.recovered]))
                                   if roa.recovered.any() else None),  # fmt: skip
        "missed_returning": int(np.sum(roa.returning)),
        "rate_edges": roa.rate_edges.tolist(),
        "tilt_edges_deg": roa.tilt_edges.tolist(),
        "probability": roa.probability.tolist(),  # NaN (an empty bin): null below
        "counts": roa.counts.tolist(),
        "thesis_hand_launch_probability": roa.predict(0.3, float(np.degrees(
            np.arccos(np.cos(np.radians(20.0)) ** 2)))),
        "figure": str(args.out / "roa.png"),
    }
    summary = strict_json(summary)
    (args.out / "roa.json").write_text(json_text(summary, 2))
    if args.json:
        print(json_text(summary, 2))
    else:
        print(f"recovered {summary['recovered_fraction']:.1%} of {summary['samples']} throws; "
              f"figure {summary['figure']}")
    return 0
