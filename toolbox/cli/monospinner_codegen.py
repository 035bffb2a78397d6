"""``omnispin monospinner codegen``: the Monospinner's controller as C for a flight computer.

``--controller mpc`` (default): the thrust-constrained MPC and the estimator it plans from;
``--controller lqr``: the thesis's flight code, the estimator, the LQR (4.44) and the thrust
limit (4.45) as one step (:class:`~omnispin.toolbox.monospinner.FlightCode`). JSON keys
(``--json``) are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import math
import subprocess
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers import monospinner_flight_codegen as flight_codegen
from omnispin.solvers.codegen import (
    CORTEX_M7_FLAGS,
    HOST_FLAGS,
    STRICT_CORTEX_M7_FLAGS,
    STRICT_HOST_FLAGS,
    CompileError,
    compile_c,
    flash_bytes,
)
from omnispin.solvers.monospinner_mpc_codegen import (
    CompiledMPC,
    build_example,
    run_example,
    write_sources,
)
from omnispin.toolbox.cli.main import (
    CHECK_TOLERANCE,
    UsageError,
    add_flight_code_arguments,
    codegen_checks_pass,
    cortex_m7_objects,
    example_run,
    example_run_line,
    json_text,
    seed_argument,
)
from omnispin.toolbox.cli.mpc_arguments import add_mpc_arguments, mpc_settings
from omnispin.toolbox.monospinner.blocks import ConstantGainEKF, EstimatorBlock, KalmanFilter
from omnispin.toolbox.monospinner.control import (
    N_STATES,
    ControllerDesign,
    NoHoverSolutionError,
    UncontrollableDesignError,
    design_controller,
)
from omnispin.toolbox.monospinner.flight_code import FlightCode
from omnispin.toolbox.monospinner.mpc import MPCController, MPCSettings, mpc_block_function
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError

__all__ = [
    "CHECK_STEPS",
    "CONTROLLERS",
    "DEFAULT_ESTIMATOR",
    "EKF_RUN_TOLERANCE",
    "ESTIMATORS",
    "EXAMPLE_STEPS",
    "register",
    "run",
]

#: Steps of the host check of the generated C against the CasADi block.
CHECK_STEPS = 2000
#: Measurements the LQR flight code's example program replays.
EXAMPLE_STEPS = 200
#: Controllers ``--controller`` writes.
CONTROLLERS: tuple[str, ...] = ("mpc", "lqr")
#: Estimators ``--estimator`` writes beside the controller (``none``: the MPC only).
ESTIMATORS: tuple[str, ...] = ("ekf", "kalman", "none")
#: The estimator of each controller when ``--estimator`` is not given.
DEFAULT_ESTIMATOR = {"mpc": "ekf", "lqr": "kalman"}
#: Largest difference of the Cortex-M7's and the host's example outputs the LQR flight code
#: with the extended filter may show (its prediction calls ``sin`` and ``cos``, which the
#: board's newlib and the host's glibc may round differently in the last bit); the Kalman
#: filter (4.49) is compared bit for bit.
EKF_RUN_TOLERANCE = 1e-12


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``codegen`` command to the ``monospinner`` group's subparsers."""
    p = subparsers.add_parser(
        "codegen",
        help="generate C for the thrust-constrained MPC or the LQR for a flight computer",
        description="Write the Monospinner's controller as C99 with a status code and "
        "non-finite guards, and build it: on the host (then checked against CasADi and timed) "
        "or as Cortex-M7 objects. mpc: the thrust-constrained MPC (the condensed box QP, solved "
        "by a fixed number of projected fast-gradient iterations) and the estimator it plans "
        "from; lqr: the estimator, the LQR (4.44) and the thrust limit (4.45) as one step, "
        "measurement in, thrust command out.",
    )
    p.add_argument("--params", type=Path, help="vehicle TOML file (default: the reference)")
    p.add_argument("--controller", choices=CONTROLLERS, default="mpc",
                   help="the thrust-constrained MPC, or the LQR (4.44) with its estimator as "
                        "one step (default: %(default)s)")  # fmt: skip
    add_mpc_arguments(p)
    p.add_argument("--integral-weight", type=float,
                   help="LQR: weight of the height integral [m^-2 s^-3] (default: none)")
    p.add_argument("--estimator", choices=ESTIMATORS,
                   help="the estimator: the constant-gain extended Kalman filter, the Kalman "
                        "filter (4.49), or none (the MPC only); default: ekf for mpc, kalman "
                        "for lqr")  # fmt: skip
    p.add_argument("--seed", type=seed_argument, default=0, help="seed of the check's inputs")
    add_flight_code_arguments(p, "omnispin-out/monospinner-codegen")
    p.set_defaults(func=run)


def _check(mpc: MPCController, compiled: CompiledMPC, seed: int) -> dict[str, Any]:
    """The C against the CasADi block on random estimates; the C's own timing of each call."""
    s, spec = mpc.settings, mpc.fast_gradient()
    block = mpc_block_function(s.horizon, s.iterations, spec.shift)
    params = spec.parameters()
    estimates = np.random.default_rng(seed).normal(0.0, 0.2, (CHECK_STEPS, N_STATES))
    zero = np.zeros(N_STATES)
    U = np.zeros(s.horizon)
    compiled.reset()
    difference, statuses = 0.0, {}
    for x in estimates:
        status, u = compiled.step(x)
        statuses[status] = statuses.get(status, 0) + 1
        u_ref, U = block(zero, x, mpc.prediction_dt, U, params)
        difference = max(difference, abs(u - float(u_ref)),
                         float(np.max(np.abs(compiled.U - np.asarray(U).ravel()))))  # fmt: skip
    compiled.reset()
    seconds, _, _ = compiled.time_sequence(estimates)
    return _check_summary(difference, statuses, seconds)


def _check_summary(difference: float, statuses: dict[str, int],
                   seconds: np.ndarray) -> dict[str, Any]:  # fmt: skip
    """``check`` and ``timing`` of the summary: the C against CasADi, and the C's own times."""
    return {
        "check": {"steps": CHECK_STEPS, "max_difference": difference, "statuses": statuses,
                  "match": difference <= CHECK_TOLERANCE},
        "timing": {"calls": CHECK_STEPS, "median_us": float(np.median(seconds) * 1e6),
                   "max_us": float(np.max(seconds) * 1e6)},
    }  # fmt: skip


def _cortex_m7(out: Path) -> dict[str, Any]:
    """The Cortex-M7 object of the MPC and its size."""
    obj = compile_c([out / "omnispin_mpc.c"], kind="executable",
                    flags=(*STRICT_CORTEX_M7_FLAGS, "-c"), libraries=(),
                    compiler="arm-none-eabi-gcc", name="omnispin_mpc.o")  # fmt: skip
    return {"compiler": "arm-none-eabi-gcc", "flags": list(STRICT_CORTEX_M7_FLAGS),
            "object": str(obj), "flash_bytes": flash_bytes(obj)}  # fmt: skip


def _estimator(block: EstimatorBlock, out: Path, target: str, seed: int) -> dict[str, Any]:
    """Write the estimator's C; on the host check it against CasADi, else build the object."""
    files = block.export_c(out)
    function = block.block.function
    name = function.name()
    result: dict[str, Any] = {"function": name, "files": [str(f) for f in files]}
    if target == "host":
        library = compile_c([files[0]], kind="shared", flags=HOST_FLAGS, name=f"lib{name}.so")
        compiled = ca.external(name, str(library))
        rng = np.random.default_rng(seed)
        params = block.block.params
        state_c = state_ref = block.block.state0
        difference = 0.0
        for _ in range(CHECK_STEPS // 10):
            measurement = rng.normal(0.0, 0.05, function.numel_in(0))
            estimate_c, state_c = compiled(measurement, state_c, params)
            estimate_ref, state_ref = function(measurement, state_ref, params)
            difference = max(difference, float(np.max(np.abs(
                np.asarray(estimate_c) - np.asarray(estimate_ref)))))  # fmt: skip
        result["check"] = {"steps": CHECK_STEPS // 10, "max_difference": difference,
                           "match": difference <= CHECK_TOLERANCE}
    else:
        obj = compile_c([files[0]], kind="executable", flags=(*CORTEX_M7_FLAGS, "-c"),
                        libraries=(), compiler="arm-none-eabi-gcc", name=f"{name}.o")
        result["object"] = str(obj)
        result["flash_bytes"] = flash_bytes(obj)
    return result


def _check_options(args: argparse.Namespace) -> str:
    """The estimator the options ask for; an option of the other controller is an error."""
    estimator = args.estimator or DEFAULT_ESTIMATOR[args.controller]
    if args.controller == "lqr":
        defaults = MPCSettings()
        for name in ("horizon", "block", "iterations"):
            if getattr(args, name) != getattr(defaults, name):
                raise ParameterError(f"--{name}", "applies to --controller mpc only")
        if estimator == "none":
            raise ParameterError("--estimator", "must be ekf or kalman for --controller lqr "
                                 "(its flight code starts from the measurement)")  # fmt: skip
        weight = args.integral_weight
        if weight is not None and not (math.isfinite(weight) and weight > 0.0):
            raise ParameterError("--integral-weight", f"must be > 0 (got {weight!r})")
    elif args.integral_weight is not None:
        raise ParameterError("--integral-weight", "applies to --controller lqr only")
    return estimator


def run(args: argparse.Namespace) -> int:
    """Generate and build the controller's C; check it against CasADi on the host."""
    estimator = _check_options(args)
    settings = mpc_settings(args, solver="fgm")
    params = MonospinnerParams.reference() if args.params is None else (
        MonospinnerParams.from_toml(args.params))  # fmt: skip
    try:
        design = design_controller(params)
    except (NoHoverSolutionError, UncontrollableDesignError) as exc:
        raise ParameterError("--params", f"must be a vehicle with an LQR design ({exc})") from None
    if args.controller == "lqr":
        return _run_lqr(args, params, design, estimator)
    mpc = MPCController(design, settings)
    spec = mpc.fast_gradient()
    files = write_sources(spec, args.out, target=args.target)
    summary: dict[str, Any] = {
        "vehicle": params.name,
        "target": args.target,
        "controller": "mpc",
        "horizon": spec.qp.horizon,
        "block": args.block,
        "iterations": spec.iterations,
        "prediction_step_s": mpc.prediction_dt,
        "shift": spec.shift,
        "bounds_n": [spec.lower, spec.upper],
        "condition_number": spec.qp.condition,
        "files": [str(f) for f in files],
    }
    try:
        if args.target == "host":
            compiled = CompiledMPC(spec)
            summary["build"] = {"compiler": "gcc", "flags": list(STRICT_HOST_FLAGS),
                                "library": str(compiled.library_path)}  # fmt: skip
            summary.update(_check(mpc, compiled, args.seed))
        else:
            summary["build"] = _cortex_m7(args.out)
        if args.run:
            summary["run"] = example_run(build_example, run_example, args.out, args.target,
                                         ('u', 'last_input'))
        summary["estimator"] = None
        if estimator != "none":
            block = (ConstantGainEKF(design, params) if estimator == "ekf"
                     else KalmanFilter(design))  # fmt: skip
            summary["estimator"] = {"kind": estimator,
                                    **_estimator(block, args.out, args.target, args.seed)}
    except (CompileError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"monospinner codegen: {exc}") from None
    if args.json:
        print(json_text(summary, 2))
    else:
        estimator = summary["estimator"]
        extra = "" if estimator is None else f" and {estimator['function']}.c/.h/_params.h"
        print(f"wrote {len(files)} MPC files{extra} to {args.out}; built for {args.target}")
        if "check" in summary:
            print(f"C against CasADi over {CHECK_STEPS} steps: max difference "
                  f"{summary['check']['max_difference']:.3g}; median "
                  f"{summary['timing']['median_us']:.1f} us per step")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"], "steps"))
    return 0 if codegen_checks_pass(summary) else 1




def _check_flight_code(code: FlightCode, compiled: flight_codegen.CompiledFlightStep,
                       seed: int) -> dict[str, Any]:  # fmt: skip
    """The C flight step against the CasADi step; the C's own timing of each call.

    Along random measurements, the state fed through.
    """
    measurements = np.random.default_rng(seed).normal(0.0, 0.2, (CHECK_STEPS, 9))
    compiled.reset()
    state = code.initial_state
    difference, statuses = 0.0, {}
    for z in measurements:
        status, f_com = compiled.step(z)
        statuses[status] = statuses.get(status, 0) + 1
        f_ref, state, _, _ = code(z, state)
        difference = max(difference, abs(f_com - f_ref),
                         float(np.max(np.abs(compiled.state - state))))  # fmt: skip
    compiled.reset()
    seconds, _, _ = compiled.time_sequence(measurements)
    return _check_summary(difference, statuses, seconds)


def _run_lqr(args: argparse.Namespace, params: MonospinnerParams, design: ControllerDesign,
             estimator: str) -> int:  # fmt: skip
    """``--controller lqr``: the flight code of the estimator, the LQR and the thrust limit."""
    code = FlightCode.lqr(design, params, estimator=estimator,
                          integral_weight=args.integral_weight)  # fmt: skip
    example = np.random.default_rng(args.seed + 1).normal(0.0, 0.2, (EXAMPLE_STEPS, 9))
    files = code.write_c(args.out, target=args.target, example=example)
    summary: dict[str, Any] = {
        "vehicle": params.name,
        "target": args.target,
        "controller": "lqr",
        "estimator": {"kind": estimator},
        "integral_weight": args.integral_weight,
        "f_bar_n": design.f_bar,
        "f_max_n": design.max_thrust,
        "dt_s": design.dt,
        "state": {name: code.step.state.width(name) for name in code.step.state.names},
        "files": [str(f) for f in files],
    }
    try:
        if args.target == "host":
            compiled = code.compiled()
            summary["build"] = {"compiler": "gcc", "flags": list(HOST_FLAGS),
                                "library": str(compiled.library_path)}  # fmt: skip
            summary.update(_check_flight_code(code, compiled, args.seed))
        else:
            summary["build"] = cortex_m7_objects(args.out, flight_codegen.FLIGHT_FUNCTION,
                                                 "omnispin_monospinner")  # fmt: skip
        if args.run:
            n_state = code.step.state.size
            summary["run"] = example_run(
                flight_codegen.build_example,
                lambda program, target: flight_codegen.run_example(program, target,
                                                                   n_state=n_state),
                args.out, args.target, ("f_com", "state"),
                tolerance=EKF_RUN_TOLERANCE if estimator == "ekf" else 0.0,
            )  # fmt: skip
    except (CompileError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"monospinner codegen: {exc}") from None
    if args.json:
        print(json_text(summary, 2))
    else:
        print(f"wrote {len(files)} files of the LQR flight code ({estimator} estimator) to "
              f"{args.out}; built for {args.target}")  # fmt: skip
        if "check" in summary:
            print(f"C against CasADi over {CHECK_STEPS} steps: max difference "
                  f"{summary['check']['max_difference']:.3g}; median "
                  f"{summary['timing']['median_us']:.2f} us per step")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"], "steps"))
    return 0 if codegen_checks_pass(summary) else 1
