"""``omnispin omav codegen``: the allocation (5.8), or the whole flight code, as C.

By default the pseudo-inverse allocation (5.8): the wrench commands the C is checked on (and
its example program replays) are the hover wrench plus uniform deviations wide enough that
some commands saturate rotors, and, for the check, commands with a NaN or infinite entry.

``--flight``: the flight code, the estimator, the geometric controller (5.4)-(5.7) and the
allocation (5.8) as one step (:class:`~omnispin.toolbox.omav.OmavFlightCode`). It is checked
on what the toolbox's closed loop gave and sent in a noisy flight along ``--trajectory``
(:func:`~omnispin.toolbox.omav.flight_code.record_flight`): fed the loop's measurements and
references, the C must send the loop's commands with the same allocation bits; the example
program replays a stretch of that flight. ``--model FILE`` adds the GP compensation's package
and puts its compensation between the two halves of each period, in the example program and
in the check (the C flown in the loop against the blocks with the same compensator).
``--observer`` adds the wrench observer's package (with ``--model``, the model in its process
model) before the compensation, in the example and the check, and checks the observer's C
against its CasADi filter replayed along that flight.

JSON keys (``--json``) are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import subprocess
from collections import Counter
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers import omav_flight_codegen
from omnispin.solvers.allocation import STATUSES, pinv_allocation, status_name
from omnispin.solvers.codegen import (
    CORTEX_M7_FLAGS,
    HOST_FLAGS,
    CompileError,
    compile_c,
    flash_bytes,
)
from omnispin.solvers.compensation import CompensatorSettings, GPCompensator
from omnispin.solvers.omav_allocation_codegen import (
    ALLOCATION_FUNCTION,
    build,
    build_example,
    run_example,
    write_sources,
)
from omnispin.solvers.omav_observer_codegen import OBSERVER_FUNCTION
from omnispin.symbolic.gp import GPModel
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
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.omav.analysis import hover_wrench
from omnispin.toolbox.omav.control import Estimate
from omnispin.toolbox.omav.flight_code import FlightRecording, OmavFlightCode, record_flight
from omnispin.toolbox.omav.observer import ObserverSettings, WrenchObserver
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import SimulationConfig, simulate
from omnispin.toolbox.omav.trajectories import Trajectory
from omnispin.toolbox.params import ParameterError

__all__ = [
    "CHECK_STEPS",
    "EXAMPLE_STEPS",
    "FLIGHT_CHECK_STEPS",
    "FLIGHT_EXAMPLE_STEPS",
    "FLIGHT_VARIANCE",
    "RUN_TOLERANCE",
    "register",
    "run",
    "wrench_commands",
]

#: Wrench commands of the host check of the generated C against the CasADi Function.
CHECK_STEPS = 2000
#: Wrench commands the example program replays.
EXAMPLE_STEPS = 200
#: Largest difference of the Cortex-M7's and the host's example outputs: the allocation calls
#: ``atan2``, which the board's newlib and the host's glibc may round differently in the last
#: bit.
RUN_TOLERANCE = 1e-12
#: Control periods of the flight the ``--flight`` check replays (12 s at 250 Hz: once round
#: the figure-8, to its largest tilt and back).
FLIGHT_CHECK_STEPS = 3000
#: Control periods the ``--flight`` example program replays: the middle of that flight.
FLIGHT_EXAMPLE_STEPS = 200
#: How the GP parts of ``--flight --model`` compute the predictive variance (5.13) by default:
#: conditioned on the nearest training points, as the GP compensation's C does by default (the
#: exact variance puts each GP's ``N x N`` factor into the flight computer's flash).
FLIGHT_VARIANCE = "local"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``codegen`` command to the ``omav`` group's subparsers."""
    p = subparsers.add_parser(
        "codegen",
        help="generate C for the pseudo-inverse allocation (5.8), or with --flight the whole "
        "flight code, for a flight computer",
        description="Write omav_pinv_allocation.c/.h (CasADi code generation, no runtime "
        "dependency) and omav_pinv_allocation_params.h with the vehicle's parameter vector, "
        "and build it: on the host (then checked against the CasADi Function) or as a "
        "Cortex-M7 object. With --flight: the estimator, the geometric controller (5.4)-(5.7) "
        "and the allocation as one step with a status code (omnispin_omav.h), checked on the "
        "host against a recorded flight of the closed loop.",
    )
    p.add_argument("--params", type=Path, help="Omav parameter file (default: reference)")
    p.add_argument("--flight", action="store_true",
                   help="the flight code instead: the estimator, the geometric controller "
                   "(5.4)-(5.7) and the allocation (5.8) as one step, checked on a flight of "
                   "the closed loop")  # fmt: skip
    add_trajectory_argument(p, "with --flight: the flight the C is checked on (default: figure8)")
    p.add_argument("--model", type=Path,
                   help="with --flight: a learned GP model of the mismatch (.npz); its "
                        "compensation's C (5.15) goes beside the flight code and between its "
                        "halves in the example and the check")  # fmt: skip
    p.add_argument("--observer", action="store_true",
                   help="with --flight: the Kalman-filter wrench observer's C (with --model, "
                        "the GP in its process model) goes beside, between the halves before "
                        "the compensation, and is checked against its CasADi filter")  # fmt: skip
    p.add_argument("--variance", choices=("local", "exact"),
                   help="with --flight --model: the GP's predictive variance in the compensation "
                        "and the observer, conditioned on the 8 nearest training points "
                        "(local, the default) or on all of them (exact)")  # fmt: skip
    p.add_argument("--seed", type=seed_argument, default=0,
                   help="seed of the check's wrench commands or flight noise "
                   "(default: %(default)s)")  # fmt: skip
    add_flight_code_arguments(p, "omnispin-out/omav-codegen")
    p.set_defaults(func=run)


def wrench_commands(params: OmavParams, n: int, seed: int) -> np.ndarray:
    """``(n, 6)`` wrench commands: the hover wrench plus uniform deviations.

    Forces within 25 N and torques within 4 N m of hover: most commands are allocated inside
    the bounds, some saturate rotors at their idle or largest thrust.

    Examples
    --------
    >>> from omnispin.solvers.allocation import allocate_pinv
    >>> omav = OmavParams.reference()
    >>> wrenches = wrench_commands(omav, 200, seed=1)
    >>> statuses = {allocate_pinv(w, omav).status for w in wrenches}
    >>> wrenches.shape, sorted(statuses)
    ((200, 6), ['exact', 'saturated'])
    """
    rng = np.random.default_rng(seed)
    deviation = rng.uniform(-1.0, 1.0, (int(n), 6)) * np.array([25.0] * 3 + [4.0] * 3)
    return hover_wrench(params) + deviation


def _check(allocation: ca.Function, params: OmavParams, seed: int) -> dict[str, Any]:
    """The compiled C ``allocation`` against the CasADi Function, also on non-finite commands."""
    wrenches = wrench_commands(params, CHECK_STEPS, seed)
    rows = np.random.default_rng(seed + 2).choice(CHECK_STEPS, 20, replace=False)
    wrenches[rows[:10], rows[:10] % 6] = np.nan  # a NaN entry, then infinite ones
    wrenches[rows[10:], rows[10:] % 6] = np.inf
    p = params.vector()
    ours = allocation.map(CHECK_STEPS)(wrenches.T, p)
    reference = pinv_allocation().map(CHECK_STEPS)(wrenches.T, p)
    u_c, status_c = (np.asarray(v) for v in ours)
    u_ref, status_ref = (np.asarray(v) for v in reference)
    difference = float(np.max(np.abs(u_c - u_ref)))
    same_status = bool(np.array_equal(status_c, status_ref))
    statuses = {"ok": int(np.sum(status_c == 0)), "nonfinite_input": int(np.sum(status_c == -1))}
    return {"steps": CHECK_STEPS, "max_difference": difference, "statuses": statuses,
            "match": difference <= CHECK_TOLERANCE and same_status}  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Generate the allocation's (or the flight code's) C; build and check it."""
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    if args.flight:
        return _run_flight(args, params)
    for option, value in (("--trajectory", args.trajectory), ("--model", args.model),
                          ("--variance", args.variance),
                          ("--observer", args.observer or None)):
        if value is not None:
            raise ParameterError(option, "applies to --flight only")
    function = pinv_allocation()
    example = wrench_commands(params, EXAMPLE_STEPS, args.seed + 1) if args.run else None
    files = write_sources(params.vector(), args.out, target=args.target, example=example)
    summary: dict[str, Any] = {
        "code": "allocation",
        "function": function.name(),
        "inputs": [function.name_in(i) for i in range(function.n_in())],
        "outputs": [function.name_out(i) for i in range(function.n_out())],
        "files": [str(f) for f in files],
        "vehicle": params.name,
        "target": args.target,
    }
    source = args.out / f"{ALLOCATION_FUNCTION}.c"
    try:
        if args.target == "host":
            library = build(params.vector())
            summary["build"] = {"compiler": "gcc", "flags": list(HOST_FLAGS),
                                "library": str(library)}  # fmt: skip
            summary["check"] = _check(ca.external(ALLOCATION_FUNCTION, str(library)), params,
                                      args.seed)  # fmt: skip
        else:
            obj = compile_c([source], kind="executable", flags=(*CORTEX_M7_FLAGS, "-c"),
                            libraries=(), compiler="arm-none-eabi-gcc",
                            name=f"{ALLOCATION_FUNCTION}.o")  # fmt: skip
            summary["build"] = {"compiler": "arm-none-eabi-gcc", "flags": list(CORTEX_M7_FLAGS),
                                "object": str(obj), "flash_bytes": flash_bytes(obj)}
        if args.run:
            summary["run"] = example_run(build_example, run_example, args.out, args.target,
                                         ("u",), tolerance=RUN_TOLERANCE)  # fmt: skip
    except (CompileError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"omav codegen: {exc}") from None
    if args.json:
        print(json_text(summary, 2))
    else:
        print("\n".join(summary["files"]))
        if "check" in summary:
            check = summary["check"]
            print(f"C against CasADi over {CHECK_STEPS} wrench commands ({check['statuses']}): "
                  f"max difference {check['max_difference']:.3g}")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"], "calls"))
    return 0 if codegen_checks_pass(summary) else 1


def _check_flight(compiled: omav_flight_codegen.CompiledOmavFlight,
                  recording: FlightRecording) -> dict[str, Any]:  # fmt: skip
    """``check``: the C on a recorded flight of the closed loop."""
    compiled.reset()
    difference, statuses = 0.0, {}
    steps = recording.u.shape[0]
    bits = np.zeros(steps, dtype=int)
    for k, (m, r) in enumerate(zip(recording.measurements, recording.references, strict=True)):
        status, u, bits[k] = compiled.step(m, r)
        statuses[status] = statuses.get(status, 0) + 1
        difference = max(difference, float(np.max(np.abs(u - recording.u[k]))),
                         float(np.max(np.abs(compiled.wrench_des - recording.wrench_des[k]))))
    names = [status_name(int(b)) for b in bits]
    allocation = {name: names.count(name) for name in STATUSES}
    same_bits = bool(np.array_equal(bits, recording.status))
    return {"steps": steps, "max_difference": difference, "statuses": statuses,
            "allocation": allocation, "same_allocation": same_bits,
            "match": difference <= CHECK_TOLERANCE and same_bits}  # fmt: skip


def _check_compensated_flight(compiled: omav_flight_codegen.CompiledOmavFlight,
                              model: GPModel | None, variance: str, observer: bool,
                              params: OmavParams, reference: Trajectory,
                              seed: int) -> dict[str, Any]:  # fmt: skip
    """``check`` with a GP model or the wrench observer, on the default mismatched plant.

    The C's halves with the observer's and the GP compensation's C between them flown in the
    loop against the default blocks with the same compensator; with the observer also
    ``observer``, its C against its CasADi filter replayed along the C's flight
    (:meth:`~omnispin.toolbox.omav.WrenchObserver.replay`), and its C timed inside C along the
    flight's desired wrenches and estimates.
    """
    config = SimulationConfig(seed=seed)
    duration = FLIGHT_CHECK_STEPS * config.dt_control

    def compensator() -> Any:
        gp = None if model is None else GPCompensator(
            model, CompensatorSettings(variance=variance), backend="c")
        return gp if not observer else WrenchObserver(
            params, config.dt_control, model=model, compensator=gp,
            settings=ObserverSettings(variance=variance), backend="c")

    compensators = {"blocks": compensator(), "c": compensator()}
    flown = {
        kind: simulate(params, reference, plant="default", config=config, duration_s=duration,
                       compensator=compensators[kind], **extra)
        for kind, extra in (("blocks", {}), ("c", {"flight_code": compiled}))
    }  # fmt: skip
    c, blocks = flown["c"], flown["blocks"]
    steps = int(min(c.t.size, blocks.t.size))
    difference = (max(float(np.max(np.abs(getattr(c, key)[:steps] - getattr(blocks, key)[:steps])))
                      for key in ("u_cmd", "wrench_des", "wrench_cmd")) if steps else 0.0)
    same = c.status == blocks.status and c.t.size == blocks.t.size
    allocation = {name: int(sum(status == name for status in c.status)) for name in STATUSES}
    check = {"steps": steps, "max_difference": difference, "plant": "default",
             "statuses": dict(Counter("ok" if status in STATUSES else status
                                      for status in c.status)),
             "allocation": allocation, "same_allocation": same,
             "match": difference <= CHECK_TOLERANCE and same}  # fmt: skip
    if observer:
        flown_observer = compensators["c"]
        wrench, external = flown_observer.replay(c.wrench_des, c.estimate, c.wrench_cmd)
        estimates = np.asarray(flown_observer.estimates).reshape(-1, 6)[: c.t.size]
        gap = float(np.max(np.abs(external - estimates), initial=0.0))
        if model is None:  # nothing after the observer: its output is the command
            gap = max(gap, float(np.max(np.abs(wrench - c.wrench_cmd), initial=0.0)))
        filter_c = flown_observer.compiled()
        filter_c.reset()
        seconds, _, _ = filter_c.time_sequence(c.wrench_des, c.estimate)
        check["observer"] = {"steps": int(c.t.size), "max_difference": gap,
                             "statuses": dict(flown_observer.statuses),
                             "match": gap <= CHECK_TOLERANCE,
                             "median_us": float(np.median(seconds) * 1e6),
                             "max_us": float(np.max(seconds) * 1e6)}  # fmt: skip
        check["match"] = check["match"] and check["observer"]["match"]
    return check


def _merge_objects(build: dict[str, Any], more: dict[str, Any]) -> None:
    """Add the objects of a further package to a :func:`cortex_m7_objects` summary."""
    build["objects"].update(more["objects"])
    build["flash_bytes_by_object"].update(more["flash_bytes_by_object"])
    sizes = build["flash_bytes_by_object"].values()
    build["flash_bytes"] = None if None in sizes else sum(sizes)


def _run_flight(args: argparse.Namespace, params: OmavParams) -> int:
    """``--flight``: the estimator, the geometric controller and the allocation as one step."""
    name = args.trajectory or "figure8"
    reference = reference_trajectory(name, args.trajectory_smoothing)
    start = reference.sample(0.0)
    code = OmavFlightCode.geometric(params, initial=Estimate(start.position, start.velocity,
                                                             start.rotation, start.omega))
    model = None if args.model is None else GPModel.load(args.model)
    if args.variance is not None and model is None:
        raise ParameterError("--variance", "applies to --model only")
    variance = args.variance or FLIGHT_VARIANCE
    observer = (WrenchObserver(params, SimulationConfig().dt_control, model=model,
                               settings=ObserverSettings(variance=variance))
                if args.observer else None)  # fmt: skip
    recording = record_flight(params, reference, FLIGHT_CHECK_STEPS, seed=args.seed)
    middle = slice((FLIGHT_CHECK_STEPS - FLIGHT_EXAMPLE_STEPS) // 2,
                   (FLIGHT_CHECK_STEPS + FLIGHT_EXAMPLE_STEPS) // 2)  # fmt: skip
    example = ((recording.measurements[middle], recording.references[middle]) if args.run
               else None)  # fmt: skip
    files = code.write_c(args.out, target=args.target, example=example, gp=model,
                         gp_settings=CompensatorSettings(variance=variance),
                         observer=observer)  # fmt: skip
    summary: dict[str, Any] = {
        "code": "flight",
        "vehicle": params.name,
        "target": args.target,
        "trajectory": name,
        "model": None if args.model is None else str(args.model),
        "observer": observer is not None,
        "variance": variance if model is not None else None,
        "dt_s": SimulationConfig().dt_control,
        "state": {part: code.step.state.width(part) for part in code.step.state.names},
        "params": {part: code.step.params.width(part) for part in code.step.params.names},
        "files": [str(f) for f in files],
    }
    try:
        if args.target == "host":
            compiled = code.compiled()
            summary["build"] = {"compiler": "gcc", "flags": list(HOST_FLAGS),
                                "library": str(compiled.library_path)}  # fmt: skip
            summary["check"] = (
                _check_flight(compiled, recording) if model is None and observer is None
                else _check_compensated_flight(compiled, model, variance, args.observer,
                                               params, reference, args.seed))
            compiled.reset()
            seconds, _, _ = compiled.time_sequence(recording.measurements,
                                                   recording.references)  # fmt: skip
            summary["timing"] = {"calls": int(seconds.size),
                                 "median_us": float(np.median(seconds) * 1e6),
                                 "max_us": float(np.max(seconds) * 1e6)}  # fmt: skip
        else:
            summary["build"] = cortex_m7_objects(
                args.out, omav_flight_codegen.OMAV_FLIGHT_FUNCTION, "omnispin_omav",
                *(() if model is None else ("omnispin_gp",)),
            )  # fmt: skip
            if observer is not None:
                _merge_objects(summary["build"], cortex_m7_objects(
                    args.out, OBSERVER_FUNCTION, "omnispin_observer"))
        if args.run:
            summary["run"] = example_run(omav_flight_codegen.build_example,
                                         omav_flight_codegen.run_example, args.out, args.target,
                                         ("allocation", "u"), tolerance=RUN_TOLERANCE)
    except (CompileError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"omav codegen: {exc}") from None
    if args.json:
        print(json_text(summary, 2))
    else:
        print(f"wrote {len(files)} files of the flight code to {args.out}; built for "
              f"{args.target}")  # fmt: skip
        if "check" in summary:
            check = summary["check"]
            print(f"C against the closed loop over {check['steps']} periods of the {name} "
                  f"({check['allocation']}): max difference {check['max_difference']:.3g}; "
                  f"median {summary['timing']['median_us']:.2f} us per step")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"], "steps"))
    return 0 if codegen_checks_pass(summary) else 1
