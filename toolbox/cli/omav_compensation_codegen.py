"""``omnispin omav compensation-codegen``: the GP-compensation solver as C for a flight computer.

The same command is ``omnispin codegen compensation`` (:mod:`omnispin.toolbox.cli.codegen`),
its name before the Omav's code generators were gathered in the ``omav`` group.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.codegen import (
    TARGETS,
    CompileError,
)
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.solvers.compensation_codegen import (
    build,
    fuzz,
    model_hash,
    run_example,
    write_sources,
)
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import UsageError, json_text, output_directory, seed_argument
from omnispin.toolbox.params import ParameterError

__all__ = ["QEMU_TOLERANCE", "register", "run_compensation"]

#: Largest difference accepted between the Cortex-M7 (qemu) and the host results.
QEMU_TOLERANCE = 1e-12


def register(subparsers: argparse._SubParsersAction, name: str = "compensation-codegen") -> None:
    """Add the compensation code generator as ``name`` to a group's subparsers (``omav``)."""
    comp = subparsers.add_parser(
        name,
        help="generate C for the GP-compensation solver (5.15)-(5.20) of a learned model",
        description="Write the self-contained C99 compensator for a GP model file "
        "(omnispin-gp-1), build it for the target and report code size and stack use; "
        "optionally run the example (under qemu for cortex-m7, compared with the host) and "
        "fuzz it with AddressSanitizer and UndefinedBehaviorSanitizer.",
    )
    comp.add_argument("--model", type=Path, required=True, help="GP model file (.npz)")
    comp.add_argument("--out", type=output_directory, required=True, help="output directory")
    comp.add_argument("--target", choices=TARGETS, default="host")
    comp.add_argument(
        "--variance", choices=("local", "exact"), default="local",
        help="sigma of the uncertainty filter: local (M nearest points, default) or exact",
    )
    comp.add_argument("--local-points", type=int, default=8, help="M of the local variance")
    comp.add_argument("--max-iterations", type=int, default=10, help="iteration cap")
    comp.add_argument("--filter-gain", type=float, default=0.98, help="a of (5.19)")
    comp.add_argument("--sigmoid-slope", type=float, default=50.0, help="kappa of (5.20)")
    comp.add_argument("--sigma-threshold", type=float, default=0.2, help="sigma_th [N m]")
    comp.add_argument(
        "--sequence", type=Path,
        help="recorded command sequence for the example: .npy or CSV, K x 6 (default: a "
        "smooth sequence through the training inputs)",
    )
    comp.add_argument(
        "--run", action="store_true",
        help="run the example; for cortex-m7 under qemu-system-arm -M mps2-an500, compared "
        "with the host build (exit status 1 if they differ by more than 1e-12)",
    )
    comp.add_argument(
        "--fuzz", type=int, metavar="N", default=0,
        help="fuzz the solver with N random inputs under ASan/UBSan (exit status 1 on a "
        "violation)",
    )
    comp.add_argument(
        "--seed", type=seed_argument, default=1, help="seed of the fuzzing inputs"
    )
    comp.add_argument("--json", action="store_true", help="print JSON")
    comp.set_defaults(func=run_compensation, command_name=name)


def _sequence(path: Path | None) -> np.ndarray | None:
    if path is None:
        return None
    try:
        data = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=",")
        return np.atleast_2d(np.asarray(data, dtype=float))
    except (OSError, ValueError, TypeError) as exc:  # also an array of strings or objects
        raise ParameterError(str(path), f"is not a readable K x 6 sequence ({exc})") from None


def _compare(host: dict[str, Any], target: dict[str, Any]) -> dict[str, Any]:
    same_shape = host["delta_w"].shape == target["delta_w"].shape
    if not same_shape:
        return {"steps": int(target["delta_w"].shape[0]), "max_difference": None,
                "same_status": False, "same_iterations": False, "match": False}
    diff = max(
        float(np.max(np.abs(host[key] - target[key]), initial=0.0))
        for key in ("delta_w", "sigma", "beta")
    )
    same_status = bool(np.array_equal(host["status"], target["status"]))
    same_iterations = bool(np.array_equal(host["iterations"], target["iterations"]))
    return {
        "steps": int(host["delta_w"].shape[0]),
        "max_difference": diff,
        "same_status": same_status,
        "same_iterations": same_iterations,
        "match": diff <= QEMU_TOLERANCE and same_status and same_iterations,
    }


def run_compensation(args: argparse.Namespace) -> int:
    """Generate, build, and optionally run and fuzz the compensation C code."""
    model = GPModel.load(args.model)
    try:
        settings = CompensatorSettings(
            filter_gain=args.filter_gain,
            sigmoid_slope=args.sigmoid_slope,
            sigma_threshold=args.sigma_threshold,
            max_iterations=args.max_iterations,
            variance=args.variance,
            local_points=args.local_points,
        )
    except ParameterError as exc:  # each setting is the option of the same name
        raise ParameterError("--" + exc.field.replace("_", "-"), exc.constraint) from None
    if args.fuzz < 0:
        raise ParameterError("--fuzz", "must be >= 0")
    sequence = _sequence(args.sequence)
    try:
        files = write_sources(
            model, args.out, settings=settings, target=args.target,
            sequence=sequence, source=str(args.model),
        )
    except ParameterError as exc:
        if exc.field != "sequence":
            raise
        raise ParameterError("--sequence", exc.constraint) from None
    status = 0
    try:
        report = build(args.out, args.target)
        out: dict[str, Any] = {
            "model": str(args.model),
            "model_hash": model_hash(model),
            "n_points": model.n_points,
            "n_gps": model.n_outputs,
            "outputs": list(model.output_names),
            "settings": settings.as_dict(),
            "files": [str(f) for f in files],
            "build": report.as_dict(),
        }
        if args.run:
            result = run_example(report)
            run = {"command": result["command"], "returncode": result["returncode"],
                   "steps": int(result["status"].size), "done": result["done"],
                   "stack_used_bytes": result["stack_used_bytes"]}
            if args.target == "cortex-m7":
                host = run_example(build(args.out, "host"))
                run["host_comparison"] = _compare(host, result)
                status = status or (0 if run["host_comparison"]["match"] else 1)
            out["run"] = run
        if args.fuzz:
            out["fuzz"] = fuzz(model, args.fuzz, seed=args.seed, settings=settings)
            clean = out["fuzz"]["returncode"] == 0 and out["fuzz"].get("violations") == 0
            status = status or (0 if clean else 1)
    except (CompileError, subprocess.TimeoutExpired) as exc:
        raise UsageError(f"{args.command_name}: {exc}") from None
    if args.json:
        print(json_text(out))
    else:
        b = out["build"]
        print(f"wrote {len(files)} files to {args.out} ({model.n_points} points, "
              f"{model.n_outputs} GPs, variance {settings.variance})")
        budget = {True: "fits", False: "does not fit", None: "n/a on the host"}
        print(f"{b['target']}: flash {b['flash_bytes']} B, static RAM {b['static_ram_bytes']} B, "
              f"worst stack {b['stack_bytes']} B (+ {', '.join(b['stack_external'])}); "
              f"64 KB / 16 KB budget: {budget[b['fits_budget']]}")
        if "run" in out:
            print(f"run: {out['run']}")
        if "fuzz" in out:
            print(f"fuzz: {out['fuzz']}")
    return status
