"""``omnispin omav monte-carlo``: many draws of the true plant and the noise, one batch.

How well does the controller fly the trajectory over the vehicles a mismatch model allows?
Each flight draws the true plant (a named plant's random draw, ``--plant-seed`` + i) and the
sensor noise (``--seed`` + i); all fly in one compiled batch when every block has a CasADi
form (:func:`omnispin.toolbox.omav.simulate_batch`), else one after the other in the Python
loop. Prints the spread of the tracking errors (:func:`omnispin.toolbox.omav.tracking_errors`
per flight); ``--out`` writes each flight's RMS errors as a figure. JSON keys in
``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.compensation import CompensatorSettings, GPCompensator
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import (
    SEED_MAX,
    UsageError,
    json_text,
    output_directory,
    seed_argument,
)
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.omav.batch import simulate_batch
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import PLANTS, load_plant
from omnispin.toolbox.omav.simulation import SimulationConfig, simulate, tracking_errors
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.omav import plot_monte_carlo

__all__ = ["FIGURE", "error_spread", "register", "run_monte_carlo"]

#: The figure ``--out`` gets.
FIGURE = "omav_monte_carlo.png"


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``monte-carlo`` to the ``omav`` command group."""
    parser = commands.add_parser(
        "monte-carlo", help="fly many draws of the true plant and the noise in one batch",
        description="Fly the geometric controller (with --model, the GP compensation) along "
        "the trajectory over DRAWS draws of the true plant and the sensor noise, in one "
        "compiled batch, and print the spread of the tracking errors.",
    )  # fmt: skip
    parser.add_argument("--draws", type=int, default=64,
                        help="flights, one plant draw and noise seed each (default: "
                             "%(default)s)")  # fmt: skip
    add_trajectory_argument(parser, "the reference flown", "figure8")
    parser.add_argument("--plant", default="default",
                        help=f"true plant: {', '.join(PLANTS)} or MODULE:FUNCTION (default: "
                             "%(default)s; a named plant is drawn anew per flight)")  # fmt: skip
    parser.add_argument("--plant-seed", type=seed_argument, default=0,
                        help="the first flight's plant draw (default: %(default)s)")
    parser.add_argument("--seed", type=seed_argument, default=0,
                        help="the first flight's noise seed (default: %(default)s)")
    parser.add_argument("--model", type=Path,
                        help="learned GP model (.npz): fly with the GP compensator (5.15)")
    parser.add_argument("--params", type=Path, help="the vehicle of the blocks (TOML)")
    parser.add_argument("--plant-params", type=Path, metavar="FILE",
                        help="the vehicle flown, if not --params (TOML)")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default: trajectory)")
    parser.add_argument("--out", type=output_directory, metavar="DIR", help=f"write {FIGURE}")
    parser.add_argument("--logs", action="store_true",
                        help="with --out: also every flight's log, DIR/flight_I.csv (about 5 MB "
                             "each for the figure-8), for omav compare")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_monte_carlo)


def error_spread(flights: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, standard deviation and largest per axis of the flights' RMS errors.

    Over the flights that did not diverge; ``diverged`` counts the others.

    Examples
    --------
    >>> flights = [{"attitude_rms_deg": [1.0, 2.0, 3.0], "position_rms_m": [0.1, 0.1, 0.1],
    ...             "diverged": False},
    ...            {"attitude_rms_deg": [3.0, 2.0, 1.0], "position_rms_m": [0.3, 0.1, 0.1],
    ...             "diverged": False},
    ...            {"attitude_rms_deg": None, "position_rms_m": None, "diverged": True}]
    >>> spread = error_spread(flights)
    >>> spread["attitude_rms_deg"]["mean"], spread["attitude_rms_deg"]["max"], spread["diverged"]
    ([2.0, 2.0, 2.0], [3.0, 2.0, 3.0], 1)
    """
    kept = [f for f in flights if not f["diverged"]]
    out: dict[str, Any] = {"diverged": len(flights) - len(kept)}
    for key in ("attitude_rms_deg", "position_rms_m"):
        values = np.array([f[key] for f in kept], dtype=float).reshape(-1, 3)
        out[key] = ({"mean": values.mean(axis=0).tolist(), "std": values.std(axis=0).tolist(),
                     "max": values.max(axis=0).tolist()} if kept else None)  # fmt: skip
    return out


def run_monte_carlo(args: argparse.Namespace) -> int:
    """Fly the draws, print the spread, write the figure."""
    if args.draws < 1:
        raise ParameterError("--draws", f"must be a positive integer (got {args.draws})")
    for option, first in (("--seed", args.seed), ("--plant-seed", args.plant_seed)):
        if first + args.draws - 1 > SEED_MAX:
            raise ParameterError(option, f"must leave room for {args.draws} seeds: at most "
                                 f"{SEED_MAX - args.draws + 1}")  # fmt: skip
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ParameterError("--duration", "must be > 0 [s]")
    if args.logs and args.out is None:
        raise ParameterError("--logs", "needs --out DIR")
    load = OmavParams.from_toml
    params = OmavParams.reference() if args.params is None else load(args.params)
    true_params = None if args.plant_params is None else load(args.plant_params)
    reference = reference_trajectory(args.trajectory, args.trajectory_smoothing)
    plant_seeds = list(range(args.plant_seed, args.plant_seed + args.draws))
    seeds = list(range(args.seed, args.seed + args.draws))
    try:
        plants = [load_plant(args.plant, true_params or params, seed=s) for s in plant_seeds]
    except ValueError as exc:
        raise UsageError(f"--plant: {exc}") from None
    compensator = None
    if args.model is not None:
        model = GPModel.load(args.model)
        # the block computes the exact variance (the C of omav fly --model takes the local one)
        compensator = GPCompensator(model, CompensatorSettings(variance="exact")).casadi_block()
    config = SimulationConfig()
    print(f"omnispin omav monte-carlo: {args.draws} flights (composing and compiling the "
          "batch, cached)", file=sys.stderr, flush=True)  # fmt: skip
    start = time.perf_counter()
    try:
        batch = simulate_batch(params, reference, seeds=seeds, plant=plants,
                               compensator=compensator, config=config,
                               duration_s=args.duration, true_params=true_params)  # fmt: skip
        logs, compiled = [batch.flight(i) for i in range(args.draws)], True
    except ValueError:  # a block without a CasADi form (a Python plant): the Python loop
        logs = [simulate(params, reference, plant=plant, compensator=compensator,
                         config=config.replace(seed=s), duration_s=args.duration,
                         true_params=true_params) for plant, s in zip(plants, seeds,
                                                                      strict=True)]  # fmt: skip
        compiled = False
    seconds = time.perf_counter() - start
    flights = [{"plant_seed": ps, "seed": s, **tracking_errors(log)}
               for ps, s, log in zip(plant_seeds, seeds, logs, strict=True)]  # fmt: skip
    spread = error_spread(flights)
    figure = None if args.out is None else str(plot_monte_carlo(flights, args.out / FIGURE))
    if args.logs:
        width = len(str(args.draws - 1))
        for i, (flight, log) in enumerate(zip(flights, logs, strict=True)):
            flight["log"] = str(log.write_csv(args.out / f"flight_{i:0{width}d}.csv"))
    summary = {"trajectory": args.trajectory, "plant": args.plant,
               "model": None if args.model is None else str(args.model), "draws": args.draws,
               "compiled_batch": compiled, "flights": flights, "spread": spread,
               "seconds": seconds, "figure": figure}  # fmt: skip
    if args.json:
        print(json_text(summary))
        return 0
    print(f"{args.draws} flights of {args.trajectory} on the {args.plant} plant"
          f"{'' if args.model is None else f' with {args.model}'} in {seconds:.1f} s "
          f"({'one compiled batch' if compiled else 'the Python loop'}); {spread['diverged']} "
          "diverged")  # fmt: skip
    for key, unit, scale in (("attitude_rms_deg", "deg", 1.0), ("position_rms_m", "mm", 1e3)):
        if spread[key] is None:
            continue
        parts = [" ".join(f"{scale * v:.3g}" for v in spread[key][stat])
                 for stat in ("mean", "std", "max")]  # fmt: skip
        print(f"  {key.split('_')[0]} RMS [{unit}] (x y z): mean {parts[0]}, std {parts[1]}, "
              f"largest {parts[2]}")  # fmt: skip
    if figure is not None:
        print(f"figure {figure}")
    return 0
