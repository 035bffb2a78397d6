"""``omnispin omav sliding-codegen``: the learned gain schedule of aerial sliding as C.

The sequence the C is checked on and its example program replays is a closed-loop flight of
the policy in the simplified simulator (:class:`omnispin.toolbox.sliding.simulation.SlidingBatch`,
the nominal instance, deployment slew limit) on an evaluation surface: the measurements before
the input filters (:func:`~omnispin.toolbox.sliding.simulation.unfiltered_measurements`) go
into the C, whose gains are compared with the CasADi schedule's and with those the simulator
applied.

JSON keys (``--json``) are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.codegen import (
    HOST_FLAGS,
    CompileError,
)
from omnispin.solvers.sliding_codegen import (
    SCHEDULE_FUNCTION,
    SLIDING_STATUS,
    CompiledGainSchedule,
    build_example,
    initial_state,
    run_example,
    schedule_functions,
    write_sources,
)
from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS, SCHEDULED_GAINS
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
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.sliding import surfaces
from omnispin.toolbox.sliding.controllers import StudentPolicy
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import (
    SlidingBatch,
    Trajectory,
    env_vector,
    schedule_parameters,
    unfiltered_measurements,
)

__all__ = ["MAX_DURATION_S", "SURFACES", "register", "run"]

#: Evaluation surfaces of the check flight (:mod:`omnispin.toolbox.sliding.surfaces`).
SURFACES: tuple[str, ...] = ("heterogeneous", "step", "rock")
#: Longest check flight [s]: its measurements are written into the example program's source.
MAX_DURATION_S = 120.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sliding-codegen`` command to the ``omav`` group's subparsers."""
    p = subparsers.add_parser(
        "sliding-codegen",
        help="generate C for the learned gain schedule of aerial sliding",
        description="Write a trained sliding policy with its input and output filters, the "
        "slew-rate limit and the gain map (7.6)-(7.7) as C99 with a status code and "
        "non-finite guards, and build it: on the host (then checked along a simulated flight "
        "against the CasADi schedule and the simulator's gains) or as Cortex-M7 objects.",
    )
    p.add_argument("--policy", type=Path, required=True,
                   help="policy file (policy_KIND.json of omnispin study omav-sliding, or "
                        "StudentPolicy.save)")  # fmt: skip
    p.add_argument("--params", type=Path,
                   help="sliding parameter file (TOML; default: the shipped omav_sliding.toml)")
    p.add_argument("--surface", choices=SURFACES, default="heterogeneous",
                   help="evaluation surface of the check flight (default: %(default)s)")
    p.add_argument("--duration", type=float,
                   help="length of the check flight [s] (default: the whole task, approach, "
                        "settling and slide)")  # fmt: skip
    p.add_argument("--seed", type=seed_argument, default=0,
                   help="sensor-noise seed of the check flight (default: %(default)s)")
    add_flight_code_arguments(p, "omnispin-out/omav-sliding-codegen")
    p.set_defaults(func=run)


def _surface(name: str, trajectory: Trajectory) -> np.ndarray:
    if name == "step":
        return surfaces.step_evaluation(trajectory.tip_z0)
    if name == "rock":
        return surfaces.rock_evaluation()
    return surfaces.heterogeneous_evaluation(trajectory.tip_z0)


def _check_flight(params: SlidingParams, policy: StudentPolicy, surface: str, steps: int,
                 seed: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The policy's flight: its unfiltered measurements (steps, 6) and applied ``k`` (steps, 2)."""
    trajectory = Trajectory()
    batch = SlidingBatch(params, 1)
    env = env_vector(params, trajectory, training=False)[:, None]
    rollout = batch.rollout(env, _surface(surface, trajectory)[:, None], np.array([seed]),
                            steps, lambda z, priv: policy(z))  # fmt: skip
    alpha_in = SCHEDULE_PARAMETERS.split(schedule_parameters(params))["alpha_in"][0]
    applied = np.column_stack([rollout.series("k_t")[:, 0], rollout.series("k_a")[:, 0]])
    return unfiltered_measurements(rollout.z[:, 0, :], alpha_in), applied


def _check(compiled: CompiledGainSchedule, policy: StudentPolicy, measurements: np.ndarray,
           applied: np.ndarray) -> dict[str, Any]:  # fmt: skip
    """The C along the flight from a reset against the CasADi schedule and the simulator."""
    schedule, _ = schedule_functions(policy.casadi())
    state, reference = initial_state(), []
    for row in measurements:
        gains, state, _ = schedule(row, state, compiled.parameters)
        reference.append(np.asarray(gains).ravel())
    compiled.reset()
    seconds, gains, status = compiled.time_sequence(measurements)
    counts: dict[str, int] = {}
    for code in status:
        counts[SLIDING_STATUS[int(code)]] = counts.get(SLIDING_STATUS[int(code)], 0) + 1
    difference = float(np.max(np.abs(gains - np.array(reference))))
    k = SCHEDULED_GAINS["k"]
    flight = float(np.max(np.abs(gains[:, k] - applied)))
    ok = counts.get("ok", 0) == len(status)
    return {
        "check": {"steps": int(len(status)), "max_difference": difference, "statuses": counts,
                  "max_difference_to_flight": flight,
                  "match": bool(ok and difference <= CHECK_TOLERANCE
                                and flight <= CHECK_TOLERANCE)},
        "timing": {"calls": int(len(status)), "median_us": float(np.median(seconds) * 1e6),
                   "max_us": float(np.max(seconds) * 1e6)},
        "gains_range": {"min": gains.min(axis=0).tolist(), "max": gains.max(axis=0).tolist()},
    }  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Generate and build the gain schedule's C; check it along a simulated flight (host)."""
    params = (SlidingParams.reference() if args.params is None
              else SlidingParams.from_toml(args.params))  # fmt: skip
    task = params.approach_time + params.settle_time + params.slide_time
    duration = task if args.duration is None else args.duration
    if not params.control_period <= duration <= MAX_DURATION_S:
        raise ParameterError("--duration", f"must be at least one control period "
                             f"({params.control_period} s) and at most {MAX_DURATION_S} s "
                             f"(got {args.duration})")  # fmt: skip
    steps = int(round(duration / params.control_period))
    policy = StudentPolicy.load(args.policy)
    if policy.z_mean.size != 6:
        raise ParameterError(f"{args.policy}: z_mean", "must have the six measurements of "
                             f"section 4.1 (got {policy.z_mean.size})")  # fmt: skip
    parameters = schedule_parameters(params)
    measurements, applied = _check_flight(params, policy, args.surface, steps, args.seed)
    if not np.all(np.isfinite(measurements)):
        first = int(np.flatnonzero(~np.all(np.isfinite(measurements), axis=1))[0])
        raise UsageError(f"--surface, --duration: the policy's check flight on the {args.surface} "
                         f"surface diverged after {first * params.control_period:g} s (a "
                         f"shorter --duration or another --surface)")  # fmt: skip
    files = write_sources(policy.casadi(), parameters, args.out, target=args.target,
                          example=measurements)  # fmt: skip
    summary: dict[str, Any] = {
        "params": "reference" if args.params is None else str(args.params),
        "policy": str(args.policy),
        "target": args.target,
        "surface": args.surface,
        "steps": steps,
        "control_period_s": params.control_period,
        "parameters": {name: (value.tolist() if value.size > 1 else float(value[0]))
                       for name, value in SCHEDULE_PARAMETERS.split(parameters).items()},
        "files": [str(f) for f in files],
    }  # fmt: skip
    try:
        if args.target == "host":
            compiled = CompiledGainSchedule(policy.casadi(), parameters)
            summary["build"] = {"compiler": "gcc", "flags": list(HOST_FLAGS),
                                "library": str(compiled.library_path)}  # fmt: skip
            summary.update(_check(compiled, policy, measurements, applied))
        else:
            summary["build"] = cortex_m7_objects(args.out, SCHEDULE_FUNCTION, "omnispin_sliding")
        if args.run:
            summary["run"] = example_run(build_example, run_example, args.out, args.target,
                                         ('gains',))
    except (CompileError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"omav sliding-codegen: {exc}") from None
    if args.json:
        print(json_text(summary, 2))
    else:
        print(f"wrote {len(files)} gain-schedule files to {args.out}; built for {args.target}")
        if "check" in summary:
            print(f"C against CasADi over {summary['check']['steps']} calls: max difference "
                  f"{summary['check']['max_difference']:.3g}, to the simulator's gains "
                  f"{summary['check']['max_difference_to_flight']:.3g}; median "
                  f"{summary['timing']['median_us']:.2f} us per call")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"]))
    return 0 if codegen_checks_pass(summary) else 1
