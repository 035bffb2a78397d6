"""``omnispin omav informative``: the trajectory to fly next, as a trajectory file.

The question of thesis Part B2 for a user with a learned model: which trajectory should the
next flight take so that its data improve the controller on the task the most? The
sampling-based search (6.17) (:func:`omnispin.toolbox.learning.informative.search_informative`)
draws candidate deviations (6.15)-(6.16) of the task, flies each in simulation on residuals
sampled from the model's posterior with the model-based controller (6.19), and scores each by
the informative cost (6.10)-(6.14), the posterior variance its data would leave on the task's
neighbourhood; the minimum is written as a trajectory file (CSV of samples,
:func:`omnispin.toolbox.omav.trajectories.write_trajectory_file`) to fly on the vehicle. Its
flight log goes back into ``omav learn --log``. JSON keys (``--json``) in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.symbolic.deviation import deviation_layout
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import json_text, seed_argument
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.learning.informative import (
    InformativeLoop,
    InformativeSettings,
    search_informative,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.trajectories import write_trajectory_file
from omnispin.toolbox.params import ParameterError

__all__ = ["DEFAULT_TASK", "register", "run_informative"]

#: The task of Part B2 section 5.2: the attitude figure-8 up to 26 degrees.
DEFAULT_TASK = "attitude8"
#: Random features of the residual samples (as the study's).
N_FEATURES = 128
#: Levenberg-Marquardt iterations of the compensation per control step in the search's
#: simulations (as the study's: the compiled kernel stays small).
MAX_ITERATIONS = 1


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``informative`` to the ``omav`` command group."""
    parser = commands.add_parser(
        "informative",
        help="the informative trajectory to fly next for a learned model (6.17), as a file",
        description="Search the deviations of the task for the one whose data leave the least "
        "posterior variance on the task's neighbourhood (the informative cost (6.10)-(6.14)), "
        "each candidate flown in simulation on residuals sampled from the model; write it as "
        "a trajectory file (CSV) to fly next.",
    )
    parser.add_argument("--model", type=Path, required=True, metavar="FILE",
                        help="the learned torque model (.npz of omav learn)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, metavar="FILE",
                        help="the trajectory file to write (.csv)")  # fmt: skip
    add_trajectory_argument(parser, f"the task (default: {DEFAULT_TASK}, the 26-degree "
                            "attitude figure-8 of section 5.2)")  # fmt: skip
    parser.add_argument("--candidates", type=int, default=InformativeSettings().n_candidates,
                        help="candidate deviations searched (default: %(default)s, as the "
                             "thesis)")  # fmt: skip
    parser.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                        help="sample rate of the trajectory file (default: %(default)s)")
    parser.add_argument("--params", type=Path, help="Omav parameter file (TOML)")
    parser.add_argument("--seed", type=seed_argument, default=0,
                        help="seed of the candidates, residual samples and noise")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_informative)


def run_informative(args: argparse.Namespace) -> int:
    """Search, write the chosen trajectory, print the summary."""
    if args.candidates < 1:
        raise ParameterError("--candidates", f"must be a positive integer (got {args.candidates})")
    if not (np.isfinite(args.rate) and args.rate > 0):
        raise ParameterError("--rate", "must be > 0 [Hz]")
    if args.out.suffix.lower() != ".csv":
        raise ParameterError("--out", f"must be a .csv trajectory file (got {args.out})")
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    model = GPModel.load(args.model)
    if tuple(model.output_names) != ("M_x", "M_y", "M_z"):
        raise ParameterError("--model", "must model the three torques M_x, M_y, M_z (omav "
                             f"learn --outputs torques; got {', '.join(model.output_names)})")
    task_name = args.trajectory or DEFAULT_TASK
    task = reference_trajectory(task_name, args.trajectory_smoothing)
    if task.function.n_in() != 1:
        raise ParameterError("--trajectory", "must be a trajectory of time alone")
    settings = InformativeSettings(n_candidates=args.candidates)
    start = time.perf_counter()
    loop = InformativeLoop(params, task, capacity=model.n_points, n_features=N_FEATURES,
                           settings=CompensatorSettings(max_iterations=MAX_ITERATIONS))  # fmt: skip
    print("omnispin omav informative: composing and compiling the loop of the search (cached; "
          "minutes the first time for a large model)", file=sys.stderr, flush=True)
    loop.compile()
    compiled = time.perf_counter()
    result = search_informative(loop, model, settings=settings, seed=args.seed)
    searched = time.perf_counter()
    chosen = loop.family.with_theta(result.theta)
    path = write_trajectory_file(args.out, chosen, rate_hz=args.rate)
    deviation = deviation_layout(loop.family.n_frequencies).split(result.theta)
    best = float(result.costs[result.best])
    summary: dict[str, Any] = {
        "trajectory_file": str(path), "model": str(args.model), "task": task_name,
        "candidates": args.candidates, "seed": args.seed,
        "costs": result.costs.tolist(), "best": result.best, "informative_cost": best,
        "prior_cost": result.prior_cost, "cost_reduction": 1.0 - best / result.prior_cost,
        "epsilon": result.epsilon, "duration_s": chosen.duration_s,
        "deviation": {"frequency_hz": deviation["frequency"].tolist(),
                      "magnitude_rad_s2": deviation["magnitude"].tolist()},
        "seconds": {"compile": compiled - start, "search": searched - compiled,
                    **result.timing_s},
    }  # fmt: skip
    if args.json:
        print(json_text(summary))
        return 0
    diverged = int(np.sum(~np.isfinite(result.costs)))
    print(f"wrote {path}: the informative trajectory of {args.candidates} candidates around "
          f"{task_name} ({chosen.duration_s:g} s, {args.rate:g} Hz)")
    print(f"  informative cost {best:.4g}, the prior model's {result.prior_cost:.4g} "
          f"({100 * summary['cost_reduction']:.1f} % of the variance near the task removed)")
    if diverged:
        print(f"  {diverged} candidates diverged in simulation (cost inf)")
    print(f"  fly it (omnispin omav fly --trajectory {path}, or on the vehicle) and learn with "
          "its log: omnispin omav learn --log ...")
    return 0
