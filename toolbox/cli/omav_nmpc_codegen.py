"""``omnispin omav nmpc-codegen``: the real-time-iteration NMPC as C for a flight computer.

The sequence the C is checked and its example program run on is
:func:`omnispin.toolbox.omav.mpc.own_model_sequence`: the CasADi real-time iteration flying its
own prediction model along a trajectory; the generated C replays the same states and
references.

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
from omnispin.solvers.omav_nmpc import NMPCSettings, nmpc_problem
from omnispin.solvers.omav_nmpc_codegen import (
    NMPC_STATUS,
    CompiledNMPC,
    build_example,
    run_example,
    write_sources,
)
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
)
from omnispin.toolbox.cli.trajectory_arguments import add_trajectory_argument, reference_trajectory
from omnispin.toolbox.omav.mpc import own_model_sequence
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.params import ParameterError

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``nmpc-codegen`` command to the ``omav`` group's subparsers."""
    defaults = NMPCSettings()
    p = subparsers.add_parser(
        "nmpc-codegen",
        help="generate C for the real-time-iteration NMPC for a flight computer",
        description="Write the Omav's trajectory-tracking NMPC (one Gauss-Newton SQP step per "
        "call, the QP solved by qrqp with a bounded iteration count) as C99 with a status code "
        "and non-finite guards, and build it: on the host (then checked against the CasADi "
        "real-time iteration and timed) or as Cortex-M7 objects.",
    )
    p.add_argument("--params", type=Path, help="Omav parameter file (default: reference)")
    p.add_argument("--model", type=Path,
                   help="GP model file (.npz) of the actuation mismatch added to the prediction "
                        "model (the GP-NMPC; default: the nominal model)")  # fmt: skip
    p.add_argument("--gp-arrays", action="store_true",
                   help="keep the GP's data as arrays the generated C loops over "
                        "(NMPCSettings(expand_gp=False)): smaller code, a slower step")  # fmt: skip
    p.add_argument("--horizon", type=int, default=defaults.horizon_steps,
                   help="shooting intervals N (default: %(default)s)")  # fmt: skip
    p.add_argument("--step", type=float, default=defaults.step_s,
                   help="interval length h [s] (default: %(default)s)")  # fmt: skip
    p.add_argument("--qp-max-iter", type=int, default=defaults.qp_max_iter,
                   help="qrqp's iteration cap per call (default: %(default)s)")  # fmt: skip
    add_trajectory_argument(p, "reference of the check and the example", "figure8")
    p.add_argument("--steps", type=int, default=50,
                   help="calls of the check and the example (default: %(default)s)")
    add_flight_code_arguments(p, "omnispin-out/omav-nmpc-codegen")
    p.set_defaults(func=run)


def _check(compiled: CompiledNMPC, sequence: tuple) -> dict[str, Any]:
    """The C against the CasADi RTI on the sequence from a reset; the C's timing of each call."""
    states, references, wrenches, statuses = sequence
    compiled.reset()
    seconds, c_wrenches, c_status = compiled.time_sequence(states, references)
    names = [NMPC_STATUS[int(code)] for code in c_status]
    difference = float(np.max(np.abs(c_wrenches - wrenches)))
    counts: dict[str, int] = {}
    for name in names:
        counts[name] = counts.get(name, 0) + 1
    return {
        "check": {"steps": int(len(states)), "max_difference": difference,
                  "same_status": names == statuses, "statuses": counts,
                  "match": difference <= CHECK_TOLERANCE and names == statuses},
        "timing": {"calls": int(len(states)), "median_ms": float(np.median(seconds) * 1e3),
                   "max_ms": float(np.max(seconds) * 1e3)},
    }  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Generate and build the NMPC's C; check it against the CasADi RTI on the host."""
    if args.steps < 1:
        raise ParameterError("--steps", "must be an integer >= 1")
    try:
        settings = NMPCSettings(horizon_steps=args.horizon, step_s=args.step,
                                qp_max_iter=args.qp_max_iter,
                                expand_gp=not args.gp_arrays)  # fmt: skip
    except ParameterError as exc:
        flag = {"horizon_steps": "--horizon", "step_s": "--step", "qp_max_iter": "--qp-max-iter"}
        raise ParameterError(flag.get(exc.field, exc.field), exc.constraint) from None
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    model = None if args.model is None else GPModel.load(args.model)
    problem = nmpc_problem(params, settings, model)
    reference = reference_trajectory(args.trajectory, args.trajectory_smoothing)
    sequence = own_model_sequence(problem, reference, args.steps)
    if not np.all(np.isfinite(sequence[0])):
        raise UsageError(f"--step, --horizon: the NMPC's flight of its own model diverged "
                         f"within --steps {args.steps} (a shorter --step or another --horizon)")
    files = write_sources(problem, args.out, target=args.target,
                          example=(sequence[0], sequence[1]))  # fmt: skip
    summary: dict[str, Any] = {
        "vehicle": params.name,
        "target": args.target,
        "horizon_steps": settings.horizon_steps,
        "step_s": settings.step_s,
        "variables": problem.n_variables,
        "constraints": int(problem.lbg.size),
        "qp_max_iter": settings.qp_max_iter,
        "expand_gp": settings.expand_gp,
        "model": None if model is None else {"path": str(args.model), "n_points": model.n_points,
                                             "outputs": list(model.output_names)},
        "trajectory": args.trajectory,
        "files": [str(f) for f in files],
    }
    try:
        if args.target == "host":
            compiled = CompiledNMPC(problem)
            summary["build"] = {"compiler": "gcc", "flags": list(HOST_FLAGS),
                                "library": str(compiled.library_path)}  # fmt: skip
            summary.update(_check(compiled, sequence))
        else:
            summary["build"] = cortex_m7_objects(args.out, "omav_nmpc_rti", "omnispin_nmpc")
        if args.run:
            summary["run"] = example_run(build_example, run_example, args.out, args.target,
                                         ('wrench',))
    except (CompileError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"omav nmpc-codegen: {exc}") from None
    if args.json:
        print(json_text(summary, 2))
    else:
        print(f"wrote {len(files)} NMPC files to {args.out}; built for {args.target}")
        if "check" in summary:
            print(f"C against CasADi over {summary['check']['steps']} calls: max difference "
                  f"{summary['check']['max_difference']:.3g}; median "
                  f"{summary['timing']['median_ms']:.3f} ms per call")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"]))
    return 0 if codegen_checks_pass(summary) else 1
