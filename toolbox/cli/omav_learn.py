"""``omnispin omav learn``: learn the Omav's actuation mismatch from flights, as a model file.

The pipeline of thesis Part B1 sections 5.2 and 6.1 (:mod:`omnispin.toolbox.omav.
mismatch_learning`): fly the excited training trajectory with the nominal controller on the
true plant, measure the wrench with the IMU, subsample the ``(W_cmd, W_meas - W_cmd)`` pairs
with k-medoids and fit the GPs (5.11)-(5.14) by maximum likelihood; then fly the trajectory
once more without excitation, a flight the model has not seen, and report how far the command
and the command plus the learned mismatch are from the measured wrench (Table 5.1). With
``--log`` the training flights are files instead (a real vehicle's flight logs,
:func:`~omnispin.toolbox.omav.mismatch_learning.training_data_from_logs`), and
``--validation-log`` the flight it is checked on. The model
file is what ``omav fly --model``, ``omav codegen --flight --model`` and ``omav
compensation-codegen --model`` read. JSON keys (``--json``) are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import SEED_MAX, UsageError, json_text, seed_argument
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.omav.measured_wrench import measured_wrench, read_measured_wrench
from omnispin.toolbox.omav.mismatch_learning import (
    TrainingData,
    learn_mismatch,
    prediction_errors,
    training_data,
    training_data_from_logs,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import PLANTS, load_plant
from omnispin.toolbox.omav.simulation import SimulationConfig, simulate
from omnispin.toolbox.omav.trajectories import excited
from omnispin.toolbox.params import ParameterError

__all__ = ["OUTPUTS", "VALIDATION_SEED_OFFSET", "register", "run_learn"]

#: The wrench components ``--outputs`` can model.
OUTPUTS: tuple[str, ...] = ("torques", "forces", "wrench")
#: The validation flight's noise seed is ``--seed`` plus this, as in the compensation study.
VALIDATION_SEED_OFFSET = 50
#: The flights' defaults: the training trajectory, the true plant, the number of training
#: flights and the excitation's amplitude [rad].
DEFAULT_TRAJECTORY, DEFAULT_PLANT, DEFAULT_FLIGHTS, DEFAULT_EXCITATION_RAD = (
    "tilt-sweep", "default", 2, 0.06)
#: The options that say how to fly, which ``--log`` replaces.
FLIGHT_OPTIONS = {"trajectory": "--trajectory", "plant": "--plant", "plant_seed": "--plant-seed",
                  "flights": "--flights", "excitation": "--excitation",
                  "plant_params": "--plant-params"}  # fmt: skip


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``learn`` to the ``omav`` command group."""
    parser = commands.add_parser(
        "learn",
        help="learn the actuation mismatch from training flights or flight logs: a GP model "
        "file",
        description="Fly the training trajectory with sinusoidal attitude excitation and the "
        "nominal geometric controller on the true plant, measure the wrench with the IMU, "
        "fit GPs of the mismatch W_meas - W_cmd on k-medoid points by maximum likelihood "
        "(5.11)-(5.14) and write them as a model file; then check the model on one more "
        "flight without excitation (Table 5.1). With --log: learn from flight log files "
        "instead (a real vehicle's), checked on --validation-log if given.",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="FILE",
                        help="the model file to write (.npz)")  # fmt: skip
    parser.add_argument("--log", type=Path, action="append", dest="logs", metavar="FILE",
                        help="learn from this flight log (CSV with t_s, wrench_cmd_*, "
                             "omega_meas_*, accel_meas_*; repeatable) instead of "
                             "flying")  # fmt: skip
    parser.add_argument("--validation-log", type=Path, metavar="FILE",
                        help="with --log: the flight log the model is checked on")
    parser.add_argument("--resample", action="store_true",
                        help="with --log: put logs whose clock jitters on a uniform grid (IMU "
                             "interpolated, commands held) instead of refusing them")  # fmt: skip
    add_trajectory_argument(parser, "training trajectory, excited (default: "
                            f"{DEFAULT_TRAJECTORY}, the tilts of the figure-8)")  # fmt: skip
    parser.add_argument("--plant",
                        help=f"true plant: {', '.join(PLANTS)} or MODULE:FUNCTION (default: "
                             f"{DEFAULT_PLANT})")  # fmt: skip
    parser.add_argument("--plant-seed", type=seed_argument,
                        help="seed of the default mismatched plant's random draw (default: 0)")
    parser.add_argument("--params", type=Path, help="Omav parameter file (TOML)")
    parser.add_argument("--plant-params", type=Path, metavar="FILE",
                        help="the vehicle flown, if not --params (TOML): its rigid body and "
                             "named plant; its mass and inertia error is learned as "
                             "mismatch")  # fmt: skip
    parser.add_argument("--outputs", choices=OUTPUTS, default="torques",
                        help="modelled wrench components (default: %(default)s, as the "
                             "thesis)")  # fmt: skip
    parser.add_argument("--points", type=int, default=200,
                        help="k-medoid training points per GP (default: %(default)s)")
    parser.add_argument("--flights", type=int,
                        help=f"training flights, one per noise seed (default: {DEFAULT_FLIGHTS})")
    parser.add_argument("--restarts", type=int, default=3,
                        help="maximum-likelihood optimisations per GP (default: %(default)s)")
    parser.add_argument("--excitation", type=float, metavar="RAD",
                        help="amplitude of the attitude excitation about each axis [rad] "
                             f"(default: {DEFAULT_EXCITATION_RAD}; 0: none)")  # fmt: skip
    parser.add_argument("--seed", type=seed_argument, default=0,
                        help="noise seed of the first training flight, and of the fit")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_learn)


def run_learn(args: argparse.Namespace) -> int:
    """Fly, learn, write the model file, check it on a fresh flight; print the summary."""
    if args.out.exists() and args.out.is_dir():
        raise ParameterError("--out", f"is a directory, not a model file ({args.out})")
    if args.logs:
        return _learn_from_logs(args)
    for option, given in (("--validation-log", args.validation_log is not None),
                          ("--resample", args.resample)):
        if given:
            raise ParameterError(option, "applies to --log only")
    args.trajectory = args.trajectory or DEFAULT_TRAJECTORY
    args.plant = args.plant or DEFAULT_PLANT
    args.plant_seed = 0 if args.plant_seed is None else args.plant_seed
    args.flights = DEFAULT_FLIGHTS if args.flights is None else args.flights
    args.excitation = DEFAULT_EXCITATION_RAD if args.excitation is None else args.excitation
    for option, value in (("--points", args.points), ("--flights", args.flights),
                          ("--restarts", args.restarts)):
        if value < 1:
            raise ParameterError(option, f"must be a positive integer (got {value})")
    if not (math.isfinite(args.excitation) and 0.0 <= args.excitation <= 0.5):
        raise ParameterError("--excitation", f"must be within [0, 0.5] rad (got "
                             f"{args.excitation:g})")  # fmt: skip
    if args.seed + max(args.flights - 1, VALIDATION_SEED_OFFSET) > SEED_MAX:
        raise ParameterError("--seed", f"must leave room for the flights' seeds: at most "
                             f"{SEED_MAX - max(args.flights - 1, VALIDATION_SEED_OFFSET)}")
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    true_params = None if args.plant_params is None else OmavParams.from_toml(args.plant_params)
    try:
        plant = load_plant(args.plant, true_params or params, seed=args.plant_seed)
    except ValueError as exc:
        raise UsageError(f"--plant: {exc}") from None
    config = SimulationConfig()
    base = reference_trajectory(args.trajectory, args.trajectory_smoothing)
    training = (excited(base, amplitudes_rad=(args.excitation,) * 3) if args.excitation > 0
                else base)  # fmt: skip
    seeds = tuple(range(args.seed, args.seed + args.flights))
    start = time.perf_counter()
    try:
        data = training_data(params, training, plant=plant, seeds=seeds, config=config,
                             true_params=true_params)  # fmt: skip
    except ValueError as exc:  # raised by a user's plant, or a flight too short to measure
        raise UsageError(f"--plant: {exc}") from None
    flown = time.perf_counter()
    model, path = _fit(args, data, "flights")
    fitted = time.perf_counter()
    try:
        validation = simulate(params, base, plant=plant, true_params=true_params,
                              config=config.replace(seed=args.seed + VALIDATION_SEED_OFFSET))
        errors = prediction_errors(model, measured_wrench(validation, params),
                                   model.output_names)  # fmt: skip
    except ValueError as exc:
        raise UsageError(f"--plant: the validation flight: {exc}") from None
    summary: dict[str, Any] = {
        "model": str(path),
        "trajectory": args.trajectory,
        "plant": args.plant,
        "plant_params": None if args.plant_params is None else str(args.plant_params),
        "outputs": list(model.output_names),
        "points": model.n_points,
        "flights": args.flights,
        "samples": int(data.wrench_cmd.shape[0]),
        "excitation_rad": args.excitation,
        "seed": args.seed,
        "diverged_flights": int(sum(log.diverged for log in data.logs)),
        "hyperparameters": _hyperparameters(model),
        "logs": None,
        "validation": {"trajectory": args.trajectory,
                       "seed": args.seed + VALIDATION_SEED_OFFSET,
                       "diverged": validation.diverged, **errors},  # fmt: skip
        "seconds": {"flights": flown - start, "fit": fitted - flown},
    }
    if args.json:
        print(json_text(summary))
    else:
        print(f"wrote {path}: GPs of {', '.join(model.output_names)} on {model.n_points} of "
              f"{summary['samples']} samples of {args.flights} {args.trajectory} flights")
        diverged = summary["diverged_flights"] + validation.diverged
        if diverged:
            print(f"  {diverged} of the {args.flights + 1} flights diverged: their records end "
                  "there")  # fmt: skip
        _print_errors(model, errors, "on a new flight")
    return 0


def _fit(args: argparse.Namespace, data: TrainingData, source: str) -> tuple[GPModel, Path]:
    """The GPs of ``data`` as the options ask, and the model file written."""
    if data.wrench_cmd.shape[0] < args.points:
        raise ParameterError("--points", f"must be at most the {data.wrench_cmd.shape[0]} "
                             f"training samples the {source} gave")  # fmt: skip
    model = learn_mismatch(data, n_points=args.points, outputs=args.outputs,
                           restarts=args.restarts, seed=args.seed)  # fmt: skip
    return model, model.save(args.out)


def _hyperparameters(model: GPModel) -> dict[str, dict[str, Any]]:
    """The JSON's ``hyperparameters``: each GP's, by output name."""
    return {name: {"lengthscale": model.lengthscale[k].tolist(),
                   "signal_variance": float(model.signal_variance[k]),
                   "noise_variance": float(model.noise_variance[k]),
                   "mean": float(model.mean[k])}
            for k, name in enumerate(model.output_names)}  # fmt: skip


def _print_errors(model: GPModel, errors: dict[str, list[float]], where: str) -> None:
    """A line per output of Table 5.1's errors (:func:`prediction_errors`)."""
    for k, name in enumerate(model.output_names):
        print(f"  {name}: mean |command - measured| {errors['nominal_mean'][k]:.4f}, "
              f"|command + learned - measured| {errors['learned_mean'][k]:.4f} {where} "
              f"({100 * errors['reduction'][k]:.1f} % less)")  # fmt: skip


def _learn_from_logs(args: argparse.Namespace) -> int:
    """``--log``: learn from flight log files, check on ``--validation-log``; print it."""
    given = [flag for name, flag in FLIGHT_OPTIONS.items() if getattr(args, name) is not None]
    if given:
        raise ParameterError(given[0], "applies to flown training, not to --log")
    for option, value in (("--points", args.points), ("--restarts", args.restarts)):
        if value < 1:
            raise ParameterError(option, f"must be a positive integer (got {value})")
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    start = time.perf_counter()
    data = training_data_from_logs(args.logs, params, resample=args.resample)
    read = time.perf_counter()
    model, path = _fit(args, data, "logs")
    fitted = time.perf_counter()
    validation = None
    if args.validation_log is not None:
        measured = read_measured_wrench(args.validation_log, params, resample=args.resample)
        errors = prediction_errors(model, measured, model.output_names)
        validation = {"log": str(args.validation_log), **errors}
    summary: dict[str, Any] = {
        "model": str(path), "trajectory": None, "plant": None, "plant_params": None,
        "outputs": list(model.output_names), "points": model.n_points,
        "flights": len(args.logs), "samples": int(data.wrench_cmd.shape[0]),
        "excitation_rad": None, "seed": args.seed, "diverged_flights": None,
        "hyperparameters": _hyperparameters(model), "logs": [str(p) for p in args.logs],
        "validation": validation, "seconds": {"logs": read - start, "fit": fitted - read},
    }  # fmt: skip
    if args.json:
        print(json_text(summary))
        return 0
    print(f"wrote {path}: GPs of {', '.join(model.output_names)} on {model.n_points} of "
          f"{summary['samples']} samples of {len(args.logs)} flight log"
          f"{'' if len(args.logs) == 1 else 's'}")
    if validation is not None:
        _print_errors(model, validation, f"on {args.validation_log}")
    return 0
