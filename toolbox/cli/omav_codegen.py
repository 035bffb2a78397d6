"""``omnispin omav codegen``: the pseudo-inverse allocation (5.8) as C for a flight computer.

The wrench commands the C is checked on (and its example program replays) are the hover
wrench plus uniform deviations wide enough that some commands saturate rotors, and, for the
check, commands with a NaN or infinite entry.

JSON keys (``--json``) are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers.allocation import pinv_allocation
from omnispin.solvers.codegen import CompileError, compile_c, flash_bytes
from omnispin.solvers.compensation_codegen import CORTEX_M7_FLAGS, HOST_FLAGS
from omnispin.solvers.omav_allocation_codegen import (
    ALLOCATION_FUNCTION,
    build,
    build_example,
    run_example,
    write_sources,
)
from omnispin.toolbox.cli.main import (
    CHECK_TOLERANCE,
    UsageError,
    add_flight_code_arguments,
    codegen_checks_pass,
    example_run,
    example_run_line,
    seed_argument,
)
from omnispin.toolbox.omav.analysis import hover_wrench
from omnispin.toolbox.omav.params import OmavParams

__all__ = ["CHECK_STEPS", "EXAMPLE_STEPS", "RUN_TOLERANCE", "register", "run", "wrench_commands"]

#: Wrench commands of the host check of the generated C against the CasADi Function.
CHECK_STEPS = 2000
#: Wrench commands the example program replays.
EXAMPLE_STEPS = 200
#: Largest difference of the Cortex-M7's and the host's example outputs: the allocation calls
#: ``atan2``, which the board's newlib and the host's glibc may round differently in the last
#: bit.
RUN_TOLERANCE = 1e-12


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``codegen`` command to the ``omav`` group's subparsers."""
    p = subparsers.add_parser(
        "codegen",
        help="generate C for the pseudo-inverse allocation (5.8) for a flight computer",
        description="Write omav_pinv_allocation.c/.h (CasADi code generation, no runtime "
        "dependency) and omav_pinv_allocation_params.h with the vehicle's parameter vector, "
        "and build it: on the host (then checked against the CasADi Function) or as a "
        "Cortex-M7 object.",
    )
    p.add_argument("--params", type=Path, help="Omav parameter file (default: reference)")
    p.add_argument("--seed", type=seed_argument, default=0,
                   help="seed of the check's wrench commands (default: %(default)s)")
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
    """Generate the allocation's C and its parameter header; build and check it."""
    params = OmavParams.reference() if args.params is None else OmavParams.from_toml(args.params)
    function = pinv_allocation()
    example = wrench_commands(params, EXAMPLE_STEPS, args.seed + 1) if args.run else None
    files = write_sources(params.vector(), args.out, target=args.target, example=example)
    summary: dict[str, Any] = {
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
        print(json.dumps(summary, indent=2))
    else:
        print("\n".join(summary["files"]))
        if "check" in summary:
            check = summary["check"]
            print(f"C against CasADi over {CHECK_STEPS} wrench commands ({check['statuses']}): "
                  f"max difference {check['max_difference']:.3g}")  # fmt: skip
        if "run" in summary:
            print(example_run_line(summary["run"], "calls"))
    return 0 if codegen_checks_pass(summary) else 1
