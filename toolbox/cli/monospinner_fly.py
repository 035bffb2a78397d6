"""``omnispin monospinner fly``: fly one Monospinner through a scenario of the thesis.

The scenarios are those of Part A, section 7 (:mod:`omnispin.toolbox.monospinner.flight`): the
hand launch of Fig. 4.9 and the take-off from the rotating platform of Fig. 4.8, flown in the
compiled closed loop with the noise of (4.47), (4.50). The controller is the LQR (4.44)
(optionally with the height integral) or the thrust-constrained MPC, the estimator the Kalman
filter (4.49) or the constant-gain extended Kalman filter, and the flown vehicle may differ
from the one the controller was designed for. JSON keys (``--json``) are documented in
``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from omnispin.toolbox.cli.main import (
    flight_code_summary,
    json_text,
    output_directory,
    seed_argument,
    strict_json,
)
from omnispin.toolbox.cli.mpc_arguments import add_mpc_arguments, mpc_settings
from omnispin.toolbox.monospinner.blocks import ConstantGainEKF, LQRController
from omnispin.toolbox.monospinner.control import (
    ControllerDesign,
    NoHoverSolutionError,
    UncontrollableDesignError,
    design_controller,
)
from omnispin.toolbox.monospinner.flight import (
    STEP_TIME,
    FlightResult,
    flight_summary,
    hand_launch,
    read_waypoints,
    takeoff,
)
from omnispin.toolbox.monospinner.flight_code import FlightCode
from omnispin.toolbox.monospinner.mpc import MPCController
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.monospinner.roa import ROA_ESTIMATORS
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.monospinner import plot_flight

__all__ = ["FLY_CONTROLLERS", "SCENARIOS", "register", "run"]

#: The scenarios ``--scenario`` flies and the options that apply to each, with their defaults.
SCENARIOS: dict[str, dict[str, float]] = {
    "hand-launch": {"rate_fraction": 0.3, "tilt_deg": 20.0, "height": 1.5, "duration": 10.0},
    "takeoff": {"height": 1.0, "step": 1.0, "duration": 25.0},
}
#: Controllers ``--controller`` flies.
FLY_CONTROLLERS: tuple[str, ...] = ("lqr", "mpc")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``fly`` command to the ``monospinner`` group's subparsers."""
    p = subparsers.add_parser(
        "fly", help="fly one vehicle through the hand launch (Fig. 4.9) or the take-off "
                    "(Fig. 4.8)",
        description="Fly one Monospinner in the closed loop through a scenario of Part A, "
                    "section 7, write a plot and print its verdict.",
    )  # fmt: skip
    p.add_argument("--scenario", choices=tuple(SCENARIOS), default="hand-launch",
                   help="(default: %(default)s)")  # fmt: skip
    p.add_argument("--params", type=Path, metavar="FILE",
                   help="vehicle the controller is designed for (TOML; default: the reference)")
    p.add_argument("--plant-params", type=Path, metavar="FILE",
                   help="vehicle flown (TOML; default: the one of --params)")
    p.add_argument("--controller", choices=FLY_CONTROLLERS, default="lqr",
                   help="the clipped LQR (4.44) or the thrust-constrained MPC "
                        "(default: %(default)s)")  # fmt: skip
    add_mpc_arguments(p)  # used with --controller mpc
    p.add_argument("--integral-weight", type=float,
                   help="LQR: weight of the height integral [m^-2 s^-3] (default: none)")
    p.add_argument("--estimator", choices=ROA_ESTIMATORS, default="kalman",
                   help="the Kalman filter (4.49) or the constant-gain extended Kalman filter "
                        "(default: %(default)s)")  # fmt: skip
    p.add_argument("--flight-code", action="store_true",
                   help="lqr: fly the generated C of the flight code (the estimator, the LQR "
                        "and the thrust limit as one step) in place of those blocks, software "
                        "in the loop")  # fmt: skip
    hand, take = SCENARIOS["hand-launch"], SCENARIOS["takeoff"]
    p.add_argument("--rate-fraction", type=float,
                   help="hand launch: the throw spins this fraction of the hover rate too slow "
                        f"(default {hand['rate_fraction']:g})")  # fmt: skip
    p.add_argument("--tilt-deg", type=float,
                   help=f"hand launch: roll and pitch at release (default {hand['tilt_deg']:g})")
    p.add_argument("--height", type=float,
                   help=f"reference height [m] (default {hand['height']:g} for the hand "
                        f"launch, {take['height']:g} above the platform for the take-off)")
    p.add_argument("--step", type=float,
                   help=f"take-off: reference step in y at {STEP_TIME:g} s [m] "
                        f"(default {take['step']:g})")
    p.add_argument("--duration", type=float,
                   help=f"hand launch: flight time after release (default {hand['duration']:g} "
                        f"s); take-off: end of the simulation on the platform's clock "
                        f"(default {take['duration']:g} s)")  # fmt: skip
    p.add_argument("--waypoints", type=Path, metavar="FILE",
                   help="hand launch: reference positions after release, a CSV with t_s, x_m, "
                        "y_m, z_m (the reference steps to each at its time)")  # fmt: skip
    p.add_argument("--seed", type=seed_argument, default=0, help="noise seed")
    p.add_argument("--no-noise", action="store_true", help="fly without noise")
    p.add_argument(
        "--out", type=output_directory, default=Path("omnispin-out/monospinner-fly"), metavar="DIR",
        help="output directory of fly.png and fly.json (default: %(default)s)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    p.set_defaults(func=run)


def _scenario_options(args: argparse.Namespace) -> dict[str, float]:
    """The scenario's options, defaults filled in; an option of the other scenario is refused."""
    options = dict(SCENARIOS[args.scenario])
    for name in {key for values in SCENARIOS.values() for key in values}:
        value = getattr(args, name)
        if value is None:
            continue
        flag = f"--{name.replace('_', '-')}"
        if name not in options:
            raise ParameterError(flag, f"does not apply to --scenario {args.scenario}")
        if not math.isfinite(value):
            raise ParameterError(flag, "must be finite")
        options[name] = value
    return options


def _fly(scenario: str, design: ControllerDesign, plant: MonospinnerParams,
         options: dict[str, float], blocks: dict[str, Any],
         waypoints: list[tuple[float, Any]]) -> FlightResult:
    """Fly the scenario with its options and the blocks, seed and noise of ``blocks``."""
    if scenario == "hand-launch":
        return hand_launch(design, plant, rate_fraction=options["rate_fraction"],
                           tilt_deg=options["tilt_deg"], duration=options["duration"],
                           height=options["height"], waypoints=waypoints, **blocks)
    return takeoff(design, plant, height=options["height"], step=options["step"],
                   end_time=options["duration"], **blocks)


def run(args: argparse.Namespace) -> int:
    """Fly the scenario, write ``fly.png`` and ``fly.json``; print JSON with ``--json``."""
    vehicle = MonospinnerParams.from_toml(args.params) if args.params else (
        MonospinnerParams.reference()
    )
    plant = MonospinnerParams.from_toml(args.plant_params) if args.plant_params else vehicle
    options = _scenario_options(args)
    checked = mpc_settings(args, solver="osqp")  # with either controller: none silently unused
    settings = checked if args.controller == "mpc" else None
    if args.integral_weight is not None:
        if args.controller != "lqr":
            raise ParameterError("--integral-weight", "applies to --controller lqr only")
        if not (math.isfinite(args.integral_weight) and args.integral_weight > 0):
            raise ParameterError("--integral-weight", "must be > 0")
    try:
        design = design_controller(vehicle)
    except (NoHoverSolutionError, UncontrollableDesignError) as exc:
        raise ParameterError("--params", f"must be a vehicle with an LQR design ({exc})") from None
    if settings is not None:
        controller = MPCController(design, settings)
    elif args.integral_weight is not None:
        try:
            controller = LQRController.with_integral(design, args.integral_weight)
        except ParameterError as exc:
            raise ParameterError("--integral-weight", exc.constraint) from None
    else:
        controller = None  # the scenario's default, the LQR (4.44)
    blocks: dict[str, Any] = {"seed": args.seed, "noise": not args.no_noise}
    if args.flight_code:
        if args.controller != "lqr":
            raise ParameterError("--flight-code", "applies to --controller lqr only")
        code = FlightCode.lqr(design, vehicle, estimator=args.estimator,
                              integral_weight=args.integral_weight)  # fmt: skip
        blocks["flight_code"] = code.compiled()
    else:
        blocks["controller"] = controller
        blocks["estimator"] = ConstantGainEKF(design, vehicle) if args.estimator == "ekf" else None
    waypoints = []
    if args.waypoints is not None:
        if args.scenario != "hand-launch":
            raise ParameterError("--waypoints", f"does not apply to --scenario {args.scenario}")
        waypoints = read_waypoints(args.waypoints)
    try:
        result = _fly(args.scenario, design, plant, options, blocks, waypoints)
    except ParameterError as exc:  # the scenario's argument named as its option
        if exc.field.startswith("waypoints["):  # a row of the file (the header is row 0)
            row = int(exc.field[len("waypoints["):-1]) + 1
            raise ParameterError(f"--waypoints: {args.waypoints}: row {row}",
                                 exc.constraint) from None
        flag = {"end_time": "duration", "config.duration_s": "duration"}.get(
            exc.field, exc.field).replace("_", "-")
        raise ParameterError(f"--{flag}", exc.constraint) from None
    if args.scenario == "hand-launch":
        events = ((0.0, " release, control on"),)
        title = (f"Hand launch: body rates {100 * options['rate_fraction']:g} % and roll/pitch "
                 f"{options['tilt_deg']:g} deg off hover")  # fmt: skip
        if waypoints:
            title += f", {len(waypoints)} waypoints"
    else:
        events = ((result.platform.release_time, " control on, take-off"),
                  (STEP_TIME, f" {options['step']:g} m step in y"))  # fmt: skip
        title = "Take-off from the rotating platform"
    args.out.mkdir(parents=True, exist_ok=True)
    figure = args.out / "fly.png"
    plot_flight(result, figure, f"{title} ({plant.name}, {args.controller}, {args.estimator})",
                events)  # fmt: skip
    summary: dict[str, Any] = {
        "vehicle": vehicle.name,
        "plant": plant.name,
        "scenario": args.scenario,
        "options": options,
        "waypoints": None if args.waypoints is None else str(args.waypoints),
        "controller": args.controller,
        "mpc": None if settings is None else {"horizon": settings.horizon, "block": settings.block,
                                               "iterations": settings.iterations},
        "integral_weight": args.integral_weight,
        "estimator": args.estimator,
        "flight_code": flight_code_summary(blocks.get("flight_code"),
                                           (result.flight.block_times or {}).get("controller")),
        "seed": args.seed,
        "noise": not args.no_noise,
        **flight_summary(result, design),
        "release_time_s": None if result.platform is None else result.platform.release_time,
        "figure": str(figure),
        "log": str(result.flight.write_csv(args.out / "fly.csv")),
    }
    summary = strict_json(summary)
    (args.out / "fly.json").write_text(json_text(summary, 2))
    if args.json:
        print(json_text(summary, 2))
    else:
        verdict = "recovered" if summary["recovered"] else "NOT recovered"
        print(f"{args.scenario}: {verdict}, {summary['final_position_error_m']:.3f} m from the "
              f"reference over the last second; figure {summary['figure']}, log "
              f"{summary['log']}")  # fmt: skip
    return 0
