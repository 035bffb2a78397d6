"""The ``omnispin omav`` command group.

``allocate`` and ``fly`` here; ``analyze``, ``params``, ``codegen`` (the allocation's C),
``nmpc-codegen``, ``compensation-codegen``, ``sliding-train`` and ``sliding-codegen`` in their
own modules of :mod:`omnispin.toolbox.cli`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.allocation import ALLOCATORS, make_allocator
from omnispin.solvers.compensation import CompensatorSettings, GPCompensator
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.omav import ACTUATORS
from omnispin.toolbox.cli import (
    flight_compare,
    omav_analyze,
    omav_codegen,
    omav_compare,
    omav_compensation_codegen,
    omav_informative,
    omav_learn,
    omav_monte_carlo,
    omav_nmpc_codegen,
    omav_sliding_codegen,
    omav_sliding_train,
    vehicle_params,
)
from omnispin.toolbox.cli.main import (
    UsageError,
    flight_code_summary,
    json_text,
    output_directory,
    seed_argument,
)
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.omav.control import ControllerGains, Estimate, GeometricController
from omnispin.toolbox.omav.flight_code import OmavFlightCode
from omnispin.toolbox.omav.mpc import BACKENDS as NMPC_BACKENDS
from omnispin.toolbox.omav.mpc import NMPCController
from omnispin.toolbox.omav.observer import (
    NMPC_ACTUATOR_TIME_CONSTANT_S,
    ObserverSettings,
    WrenchObserver,
    estimate_errors,
    wind_gust,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import PLANTS, load_plant
from omnispin.toolbox.omav.simulation import (
    SimulationConfig,
    simulate,
    tracking_errors,
)
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.omav import plot_flight, plot_observer

__all__ = ["FLY_CONTROLLERS", "register", "run_allocate", "run_fly"]

#: Controllers ``omav fly --controller`` flies.
FLY_CONTROLLERS: tuple[str, ...] = ("geometric", "nmpc")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``omav`` command group to the ``omnispin`` parser."""
    parser = subparsers.add_parser(
        "omav", help="Omav: allocation, closed-loop flight, aerial sliding, C for flight computers"
    )
    commands = parser.add_subparsers(dest="omav_command", metavar="SUBCOMMAND", required=True)
    omav_analyze.register(commands)
    vehicle_params.register(commands, OmavParams)

    allocate = commands.add_parser("allocate", help="allocate a wrench command (5.8)")
    allocate.add_argument(
        "--wrench",
        nargs=6,
        type=float,
        required=True,
        metavar=("FX", "FY", "FZ", "MX", "MY", "MZ"),
        help="wrench command in the body frame [N, N m]",
    )
    allocate.add_argument("--method", choices=tuple(ALLOCATORS), default="pinv")
    allocate.add_argument("--params", type=Path, help="Omav parameter file (TOML)")
    allocate.add_argument("--json", action="store_true", help="print JSON")
    allocate.set_defaults(func=run_allocate)

    fly = commands.add_parser("fly", help="fly the geometric controller or the NMPC along a "
                                          "trajectory")  # fmt: skip
    add_trajectory_argument(fly, "the reference flown", "figure8")
    fly.add_argument("--controller", choices=FLY_CONTROLLERS, default="geometric",
                     help="the geometric PID controller (5.4)-(5.7) or the trajectory-tracking "
                          "NMPC (default: %(default)s)")  # fmt: skip
    fly.add_argument("--flight-code", action="store_true",
                     help="geometric: fly the generated C of the flight code (the estimator, "
                          "the controller and the allocation (5.8)) in place of those blocks, "
                          "software in the loop; with --model the GP compensator's C between "
                          "its halves, with --observer the wrench observer's C before "
                          "it")  # fmt: skip
    fly.add_argument("--nmpc-backend", choices=NMPC_BACKENDS,
                     help="NMPC: the generated C real-time iteration (c, the default), the "
                          "same iteration in CasADi (casadi) or ipopt to convergence")
    fly.add_argument("--model", type=Path,
                     help="learned GP model of the mismatch (.npz): the geometric controller "
                          "flies with the GP compensator (5.15), the NMPC predicts with it "
                          "(GP-NMPC)")  # fmt: skip
    fly.add_argument("--observer", action="store_true",
                     help="geometric or NMPC: the Kalman-filter wrench observer estimates the "
                          "external wrench and cancels it (with --model, the GP's mean in its "
                          "process model and its variance as process noise, the GP "
                          "compensator after it)")  # fmt: skip
    fly.add_argument("--observer-lag", type=float, metavar="S",
                     help="with --observer: the actuators' time constant in its prediction [s] "
                          "(default: 0 for geometric, 0.02 for nmpc)")  # fmt: skip
    fly.add_argument("--gust", nargs=3, type=float, metavar=("FX", "FY", "FZ"),
                     help="a wind gust: peak force in the inertial frame [N] (1 - cosine)")
    fly.add_argument("--gust-start", type=float, default=4.0, help="[s] (default %(default)s)")
    fly.add_argument("--gust-duration", type=float, default=2.0,
                     help="[s] (default %(default)s)")
    fly.add_argument("--wind", nargs=3, type=float, metavar=("FX", "FY", "FZ"),
                     help="a steady wind force in the inertial frame [N]")
    fly.add_argument(
        "--plant",
        default="nominal",
        help=f"true plant: {', '.join(PLANTS)} or MODULE:FUNCTION (a callable or CasADi "
        "Function)",
    )
    fly.add_argument("--params", type=Path,
                     help="the vehicle the flight computer's blocks are made for (TOML; "
                          "default: the reference)")  # fmt: skip
    fly.add_argument("--plant-params", type=Path, metavar="FILE",
                     help="the vehicle flown: its rigid body and named plant (TOML; default: "
                          "the one of --params)")  # fmt: skip
    fly.add_argument("--allocation", choices=tuple(ALLOCATORS), default="pinv")
    fly.add_argument("--duration", type=float, help="simulated time [s] (default: trajectory)")
    fly.add_argument("--dt", type=float, default=0.001, help="RK4 step [s]")
    fly.add_argument("--controller-rate", type=float, default=250.0, help="[Hz], 100-500")
    fly.add_argument("--integral-gain", type=float,
                     help="geometric controller: attitude integral gain k_I [1/s] (default "
                          f"{ControllerGains().attitude_integral_gain:g})")  # fmt: skip
    fly.add_argument("--seed", type=seed_argument, default=0, help="seed of the sensor noise")
    fly.add_argument(
        "--plant-seed", type=seed_argument, default=0,
        help="seed of the default mismatched plant's random draw",
    )  # fmt: skip
    fly.add_argument("--out", type=output_directory, help="directory for the PNG plots")
    fly.add_argument("--json", action="store_true", help="print JSON")
    fly.set_defaults(func=run_fly)

    omav_learn.register(commands)
    flight_compare.register(commands, omav_compare.OMAV)
    omav_monte_carlo.register(commands)
    omav_informative.register(commands)
    omav_codegen.register(commands)
    omav_nmpc_codegen.register(commands)
    omav_compensation_codegen.register(commands)
    omav_sliding_train.register(commands)
    omav_sliding_codegen.register(commands)


def _load_params(path: Path | None) -> OmavParams:
    return OmavParams.reference() if path is None else OmavParams.from_toml(path)


def run_allocate(args: argparse.Namespace) -> int:
    """Allocate one wrench command and print the result."""
    wrench = np.asarray(args.wrench, dtype=float)
    for i, value in enumerate(wrench):
        if not math.isfinite(value):
            raise ParameterError(f"--wrench[{i}]", "must be finite")
    params = _load_params(args.params)
    result = make_allocator(args.method, params)(wrench)
    out = {
        "u": result.u.tolist(),
        "wrench_achieved": result.wrench_achieved.tolist(),
        "wrench_error": result.wrench_error,
        "status": result.status,
        "method": result.method,
        "message": result.message,
    }
    if args.json:
        print(json_text(out))
    else:
        print(f"status: {result.status} ({result.method}) {result.message}".rstrip())
        u = ACTUATORS.split(result.u)
        print("rotor thrusts [N]: " + " ".join(f"{f:.4f}" for f in u["f"]))
        print("tilt angles [deg]: " + " ".join(f"{np.rad2deg(a):.3f}" for a in u["alpha"]))
        print("achieved wrench:   " + " ".join(f"{w:.6g}" for w in result.wrench_achieved))
        print(f"wrench error: {result.wrench_error:.3g}")
    return 0


def _plant_from_spec(spec: str, params: OmavParams, seed: int) -> Any:
    try:
        return load_plant(spec, params, seed=seed)
    except ValueError as exc:
        raise UsageError(f"--plant: {exc}") from None


def run_fly(args: argparse.Namespace) -> int:
    """Fly the chosen controller (and model) and print the tracking errors."""
    params = _load_params(args.params)
    true_params = None if args.plant_params is None else _load_params(args.plant_params)
    plant = _plant_from_spec(args.plant, true_params or params, args.plant_seed)
    if args.integral_gain is not None:
        if args.controller != "geometric":
            raise ParameterError("--integral-gain", "applies to --controller geometric only")
        if not (math.isfinite(args.integral_gain) and args.integral_gain >= 0.0):
            raise ParameterError("--integral-gain", "must be >= 0")
    if not (math.isfinite(args.dt) and args.dt > 0):
        raise ParameterError("--dt", "must be > 0")
    if not 100.0 <= args.controller_rate <= 500.0:
        raise ParameterError("--controller-rate", "must be within 100-500 Hz")
    period = 1.0 / args.controller_rate
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration >= period):
        raise ParameterError("--duration", f"must be at least one controller period ({period:g} s)")
    try:
        config = SimulationConfig(
            dt_s=args.dt,
            controller_rate_hz=args.controller_rate,
            allocation=args.allocation,
            seed=args.seed,
        )
    except ValueError:
        raise ParameterError(
            "--dt",
            "must fit a whole number of times into the controller period 1 / --controller-rate "
            f"and the {SimulationConfig.mocap_rate_hz:g} Hz motion-capture period "
            f"(got {args.dt:g} s)",
        ) from None
    if args.controller != "nmpc" and args.nmpc_backend is not None:
        raise ParameterError("--nmpc-backend", "applies to --controller nmpc only")
    if args.flight_code:
        if args.controller != "geometric":
            raise ParameterError("--flight-code", "applies to --controller geometric only")
        if args.allocation != "pinv":
            raise ParameterError("--allocation", "must be pinv with --flight-code (the "
                                 "allocation (5.8) it generates as C)")  # fmt: skip
    if args.observer_lag is not None and not args.observer:
        raise ParameterError("--observer-lag", "applies to --observer only")
    model = None if args.model is None else GPModel.load(args.model)
    reference = reference_trajectory(args.trajectory, args.trajectory_smoothing)
    blocks: dict[str, Any] = {}
    gust = _gust(args)
    if gust is not None:
        blocks["disturbance"] = gust
    # the GP compensator's C flies alone, and after the observer's C in the flight code; the
    # observer of the blocks runs the exact-variance compensator inside its CasADi block
    compiles_gp = model is not None and args.controller == "geometric" and (
        args.flight_code or not args.observer)
    if (args.nmpc_backend or "c") == "c" and (args.controller == "nmpc" or compiles_gp):
        print("omnispin omav fly: generating and compiling the C of the "
              f"{'NMPC' if args.controller == 'nmpc' else 'GP compensator'} (cached; the first "
              "build of a model may take minutes)", file=sys.stderr, flush=True)  # fmt: skip
    if args.controller == "nmpc":
        blocks["controller"] = NMPCController(params, reference, gp_model=model,
                                              backend=args.nmpc_backend or "c")  # fmt: skip
    else:
        gains = ControllerGains() if args.integral_gain is None else (
            ControllerGains(attitude_integral_gain=args.integral_gain))
        if args.flight_code:
            start = reference.sample(0.0)
            code = OmavFlightCode.geometric(params, config=config, gains=gains,
                                            initial=Estimate(start.position, start.velocity,
                                                             start.rotation, start.omega))
            blocks["flight_code"] = code.compiled()
        else:
            blocks["controller"] = GeometricController(params, gains)
        if compiles_gp:
            blocks["compensator"] = GPCompensator(model, backend="c")
    if args.observer:
        inner = blocks.get("compensator")
        if inner is None and model is not None and args.controller == "geometric":
            inner = GPCompensator(model, CompensatorSettings(variance="exact"))
        # the flight code's GP parts take the local variance, as its generated package does
        lag = args.observer_lag
        if lag is None:
            lag = NMPC_ACTUATOR_TIME_CONSTANT_S if args.controller == "nmpc" else 0.0
        try:
            settings = ObserverSettings(variance="local" if args.flight_code else "exact",
                                        actuator_time_constant_s=lag)  # fmt: skip
        except ParameterError:
            raise ParameterError("--observer-lag", "must be a finite number >= 0 [s]") from None
        blocks["compensator"] = WrenchObserver(
            params, config.dt_control, model=model, compensator=inner, settings=settings,
            backend="c" if args.flight_code else "casadi")
    try:
        log = simulate(params, reference, plant=plant, config=config, duration_s=args.duration,
                       true_params=true_params, **blocks)  # fmt: skip
    except ParameterError as exc:
        if exc.field != "duration_s":
            raise
        raise ParameterError("--duration", exc.constraint) from None
    except ValueError as exc:  # raised by a user's plant
        raise UsageError(f"--plant: {exc}") from None
    errors = tracking_errors(log)
    out = {"trajectory": args.trajectory, "plant": args.plant,
           "plant_params": None if args.plant_params is None else str(args.plant_params),
           "controller": args.controller,
           "model": None if args.model is None else str(args.model), **errors,
           "nmpc": _nmpc_summary(blocks.get("controller")),
           "flight_code": flight_code_summary(blocks.get("flight_code"),
                                              log.compute_time["controller"]
                                              + log.compute_time["allocator"]),
           "disturbance": None if gust is None else {
               "gust_N": list(args.gust or (0.0, 0.0, 0.0)), "start_s": args.gust_start,
               "duration_s": args.gust_duration, "steady_N": list(args.wind or (0.0, 0.0, 0.0))},
           "observer": _observer_summary(blocks.get("compensator"), gust)}  # fmt: skip
    if args.out is not None:  # no plots of a flight that diverged before its first sample
        out["plots"] = ([str(p) for p in plot_flight(log, args.out, args.trajectory)]
                        if log.t.size else [])  # fmt: skip
        if out["observer"] is not None and log.t.size:
            out["plots"].append(str(plot_observer(blocks["compensator"], gust, args.out)))
        out["log"] = str(log.write_csv(args.out / "omav_fly_log.csv"))
    print(json_text(out) if args.json else "\n".join(flight_report(out)))
    return 0


def _triple(values: list[float] | None, scale: float, digits: int) -> str:
    """Three per-axis values scaled and rounded; ``-`` for a value (or all) not measured."""
    if values is None:
        return "-"
    return " ".join("-" if v is None else f"{scale * v:.{digits}f}" for v in values)


def flight_report(out: dict[str, Any]) -> list[str]:
    r"""The text lines ``omnispin omav fly`` prints for its JSON object ``out``.

    Examples
    --------
    >>> out = {"trajectory": "figure8", "plant": "nominal", "controller": "geometric",
    ...        "model": None, "attitude_rms_deg": [0.1, 0.2, 0.3],
    ...        "attitude_max_deg": [0.4, 0.5, 0.6], "position_rms_m": [0.001, 0.002, 0.003],
    ...        "position_max_m": [0.004, 0.005, 0.006], "samples": 10, "saturated_samples": 0,
    ...        "rate_limited_samples": 2, "tilt_rate_max_rad_s": 4.8, "diverged": False,
    ...        "nmpc": None, "flight_code": None, "disturbance": None, "observer": None}
    >>> print("\n".join(flight_report(out)))
    figure8 on the nominal plant, geometric controller
      attitude error [deg]  RMS 0.100 0.200 0.300  max 0.400 0.500 0.600  (roll pitch yaw)
      position error [mm]   RMS 1.0 2.0 3.0  max 4.0 5.0 6.0  (x y z)
      10 samples: 0 with a saturated actuator, 2 at the tilt-rate limit (largest 4.80 rad/s)
    """
    head = f"{out['trajectory']} on the {out['plant']} plant, {out['controller']} controller"
    if out["model"] is not None:
        head += f" with the learned model {out['model']}"
    if out.get("plant_params") is not None:
        head += f"; the vehicle flown is {out['plant_params']}"
    lines = [head]
    if out["diverged"]:
        lines.append("  DIVERGED: the flight left the envelope and stopped early")
    lines += [
        f"  attitude error [deg]  RMS {_triple(out['attitude_rms_deg'], 1.0, 3)}  "
        f"max {_triple(out['attitude_max_deg'], 1.0, 3)}  (roll pitch yaw)",
        f"  position error [mm]   RMS {_triple(out['position_rms_m'], 1e3, 1)}  "
        f"max {_triple(out['position_max_m'], 1e3, 1)}  (x y z)",
    ]
    if out["samples"]:
        lines.append(f"  {out['samples']} samples: {out['saturated_samples']} with a saturated "
                     f"actuator, {out['rate_limited_samples']} at the tilt-rate limit (largest "
                     f"{out['tilt_rate_max_rad_s']:.2f} rad/s)")  # fmt: skip
    else:
        lines.append("  no samples: the flight ended before the first")
    nmpc = out["nmpc"]
    if nmpc is not None and nmpc["calls"]:
        statuses = ", ".join(f"{n} {name}" for name, n in nmpc["statuses"].items())
        lines.append(f"  NMPC ({nmpc['backend']}): {nmpc['calls']} solves, median "
                     f"{nmpc['solve_median_ms']:.3f} ms, max {nmpc['solve_max_ms']:.3f} ms; "
                     f"{statuses}")  # fmt: skip
    code = out["flight_code"]
    if code is not None and code["calls"]:
        lines.append(f"  flight code {code['library']}: {code['calls']} calls, median "
                     f"{code['call_median_us']:.1f} us, max "
                     f"{code['call_max_us']:.1f} us")  # fmt: skip
    gust = out["disturbance"]
    if gust is not None:
        gust_n, steady_n = (" ".join(f"{v:g}" for v in gust[k]) for k in ("gust_N", "steady_N"))
        lines.append(f"  gust {gust_n} N from {gust['start_s']:g} s for {gust['duration_s']:g} s, "
                     f"steady wind {steady_n} N")  # fmt: skip
    observer = out["observer"]
    if observer is not None:
        errors = observer["external_wrench_error_rms"]
        final = observer["final_estimate"]
        model = "with the model" if observer["with_model"] else "without a model"
        lines += [
            f"  wrench observer ({observer['backend']}, {model}): external-wrench error RMS "
            f"force {_triple(errors['force_N'], 1.0, 3)} N, "
            f"torque {_triple(errors['torque_N_m'], 1.0, 3)} N m",
            f"    final estimate force {_triple(final['force_N'], 1.0, 3)} N, "
            f"torque {_triple(final['torque_N_m'], 1.0, 3)} N m",
        ]
        if observer["statuses"]:
            statuses = ", ".join(f"{n} {name}" for name, n in observer["statuses"].items())
            lines.append(f"    statuses: {statuses}")
    for path in out.get("plots", []):
        lines.append(f"  figure {path}")
    if "log" in out:
        lines.append(f"  flight log {out['log']}")
    return lines


def _gust(args: argparse.Namespace) -> Any:
    """The ``--gust``/``--wind`` disturbance block, or ``None`` without either."""
    if args.gust is None and args.wind is None:
        return None
    for name, value in (("--gust-start", args.gust_start), ("--gust-duration", args.gust_duration)):
        if not math.isfinite(value):
            raise ParameterError(name, "must be finite [s]")
    if not args.gust_duration > 0:
        raise ParameterError("--gust-duration", "must be > 0 [s]")
    for name, value in (("--gust", args.gust), ("--wind", args.wind)):
        if value is not None and not all(math.isfinite(v) for v in value):
            raise ParameterError(name, "must be three finite numbers [N]")
    return wind_gust(args.gust or (0.0, 0.0, 0.0), start_s=args.gust_start,
                     duration_s=args.gust_duration, steady_N=args.wind or (0.0, 0.0, 0.0))


def _observer_summary(compensator: Any, gust: Any) -> dict[str, Any] | None:
    """The wrench observer's errors against the true external wrench; ``None`` without it."""
    if not isinstance(compensator, WrenchObserver):
        return None
    final = compensator.estimates[-1] if compensator.estimates else np.zeros(6)
    return {"with_model": compensator.model is not None, "backend": compensator.backend,
            "statuses": (dict(compensator.statuses) if compensator.backend == "c" else None),
            "external_wrench_error_rms": estimate_errors(compensator, gust),
            "final_estimate": {"force_N": final[:3].tolist(), "torque_N_m": final[3:].tolist()}}


def _nmpc_summary(controller: Any) -> dict[str, Any] | None:
    """The NMPC's backend, solve times and statuses over the flight; ``None`` for the PID."""
    if not isinstance(controller, NMPCController):
        return None
    seconds = np.asarray(controller.solve_times)
    return {
        "backend": controller.backend,
        "calls": int(seconds.size),
        "solve_median_ms": float(np.median(seconds) * 1e3) if seconds.size else None,
        "solve_max_ms": float(np.max(seconds) * 1e3) if seconds.size else None,
        "statuses": dict(Counter(controller.statuses)),
    }
