"""Entry point of the ``omnispin`` command.

Each command group lives in its own module of :mod:`omnispin.toolbox.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking the parsed
arguments and returning the exit status). Bad input is reported as one line on stderr with exit
status 2 and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.solvers.codegen import (
    CORTEX_M7_FLAGS,
    STRICT_CORTEX_M7_FLAGS,
    TARGETS,
    compile_c,
    flash_bytes,
)
from omnispin.symbolic.errors import MissingExtraError
from omnispin.toolbox import __version__
from omnispin.toolbox.omav.plant import PlantError
from omnispin.toolbox.params import ParameterError

__all__ = [
    "CHECK_TOLERANCE",
    "COMMAND_MODULES",
    "EXIT_NO_HOVER",
    "UsageError",
    "add_flight_code_arguments",
    "build_parser",
    "codegen_checks_pass",
    "cortex_m7_objects",
    "example_run",
    "example_run_line",
    "json_text",
    "main",
    "output_directory",
    "seed_argument",
    "strict_json",
]

#: Modules of :mod:`omnispin.toolbox.cli` that register a command group, in help order.
COMMAND_MODULES: tuple[str, ...] = (
    "omnispin.toolbox.cli.demo",
    "omnispin.toolbox.cli.monospinner",
    "omnispin.toolbox.cli.omav",
    "omnispin.toolbox.cli.codegen",
    "omnispin.toolbox.cli.study",
    "omnispin.toolbox.cli.bench",
)


#: Exit status of a vehicle's ``analyze`` when the vehicle cannot hover (the analysis ran).
EXIT_NO_HOVER = 3


class UsageError(Exception):
    """Invalid command-line input that argparse cannot detect (reported with exit status 2).

    :func:`main` prints it as one line, ``omnispin: error: MESSAGE``, and returns 2.

    Examples
    --------
    >>> issubclass(UsageError, Exception), issubclass(UsageError, ValueError)
    (True, False)
    >>> raise UsageError("study monospinner-fit does not take --seed")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.cli.main.UsageError: study monospinner-fit does not take --seed
    """


#: Largest ``--seed``: seeds pass through 64-bit signed integers on their way to the noise.
SEED_MAX = 2**63 - 1


def seed_argument(text: str) -> int:
    """Argparse type of ``--seed``: an integer in ``[0, SEED_MAX]``.

    Examples
    --------
    >>> seed_argument("42"), seed_argument(" 7 "), seed_argument(str(SEED_MAX)) == 2**63 - 1
    (42, 7, True)
    >>> seed_argument("1.5")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a non-negative integer, got '1.5'
    >>> seed_argument("-1")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a non-negative integer, got -1
    >>> seed_argument(str(2**63))
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be at most 2**63 - 1, got 9223372036854775808
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value}")
    if value > SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be at most 2**63 - 1, got {value}")
    return value


#: Largest difference [N, N m] a code generator's host check allows between the compiled C
#: and the CasADi Function it implements (the same operations; a reordered sum's rounding
#: stays far below it).
CHECK_TOLERANCE = 1e-9


def codegen_checks_pass(summary: dict) -> bool:
    """Whether every check in a code generator's summary matched (exit status 1 if not).

    The host check of the C against CasADi (``check``), the estimator's (``estimator.check``)
    and the Cortex-M7 run against the host's (``run.host_comparison``), where present.

    Examples
    --------
    A summary without checks passes; one mismatch anywhere fails it:

    >>> codegen_checks_pass({}), codegen_checks_pass({"check": {"match": True}, "estimator": None})
    (True, True)
    >>> codegen_checks_pass({"check": {"match": True},
    ...                      "run": {"host_comparison": {"match": False}}})
    False
    >>> codegen_checks_pass({"estimator": {"check": {"match": False}}})
    False
    """
    checks = (summary.get("check"), (summary.get("estimator") or {}).get("check"),
              summary.get("run", {}).get("host_comparison"))  # fmt: skip
    return all(check is None or check["match"] for check in checks)


def example_run(
    build_example: Callable[[Path, str], Path],
    run_example: Callable[[Path, str], dict[str, Any]],
    out: Path,
    target: str,
    outputs: Sequence[str],
    tolerance: float = 0.0,
) -> dict[str, Any]:
    """A code generator's ``--run``: its example program, and for the Cortex-M7 the host's.

    ``build_example(out, target)`` and ``run_example(program, target)`` are the generator's
    (:mod:`omnispin.solvers`); ``outputs`` the keys of the run's results to compare. Returns
    ``command``, ``returncode``, ``steps``, ``done``, ``stack_used_bytes`` (and
    ``state_bytes``, ``workspace_bytes`` where the program prints them); for ``cortex-m7``
    ``host_comparison``: ``steps``, ``max_difference`` (over ``outputs``; ``None`` if their
    shapes differ), ``same_status``, ``match`` (the same status codes and outputs within
    ``tolerance``: bit for bit by default; code that calls the C library's ``sin`` or ``cos``
    may differ in the last bit, the board's newlib and the host's glibc rounding differently).
    """
    result = run_example(build_example(out, target), target)
    summary = {"command": result["command"], "returncode": result["returncode"],
               "steps": int(result["status"].size), "done": result["done"]}  # fmt: skip
    for key in ("state_bytes", "workspace_bytes"):
        if key in result:
            summary[key] = result[key]
    summary["stack_used_bytes"] = result["stack_used_bytes"]
    if target == "cortex-m7":
        host = run_example(build_example(out, "host"), "host")
        same_shape = all(host[k].shape == result[k].shape for k in outputs)
        difference = (max(float(np.max(np.abs(host[k] - result[k]), initial=0.0))
                          for k in outputs) if same_shape else None)  # fmt: skip
        same_status = same_shape and bool(np.array_equal(host["status"], result["status"]))
        summary["host_comparison"] = {
            "steps": int(host["status"].size), "max_difference": difference,
            "same_status": same_status,
            "match": bool(same_status and difference is not None and difference <= tolerance),
        }  # fmt: skip
    return summary


def example_run_line(run: dict[str, Any], unit: str = "calls") -> str:
    """The line a code generator prints for its ``--run`` (:func:`example_run`'s summary).

    Examples
    --------
    A host run, and Cortex-M7 runs compared with the host's, bit for bit and within the last
    bits of the C library's ``atan2``:

    >>> example_run_line({"steps": 100, "done": True})
    'example: 100 calls, done True'
    >>> example_run_line({"steps": 250, "done": True,
    ...                   "host_comparison": {"match": True, "max_difference": 0.0}},
    ...                  unit="steps")
    "example: 250 steps, done True, identical to the host's: True"
    >>> example_run_line({"steps": 200, "done": True,
    ...                   "host_comparison": {"match": True, "max_difference": 2.2e-16}})
    "example: 200 calls, done True, the host's within 2.2e-16: True"
    """
    comparison = run.get("host_comparison")
    line = f"example: {run['steps']} {unit}, done {run['done']}"
    if comparison is None:
        return line
    difference = comparison.get("max_difference")
    if difference:
        return f"{line}, the host's within {difference:.2g}: {comparison['match']}"
    return f"{line}, identical to the host's: {comparison['match']}"


def flight_code_summary(compiled: Any, seconds: np.ndarray | None) -> dict[str, Any] | None:
    """``flight_code`` of a ``fly`` command's JSON: the compiled C flown and its calls' times.

    ``compiled`` is a vehicle's compiled flight code (``None``: none was flown, and so
    ``None``), ``seconds`` the wall-clock time of each of its calls from Python.

    Examples
    --------
    >>> flight_code_summary(None, None) is None
    True
    """
    if compiled is None:
        return None
    seconds = np.zeros(0) if seconds is None else np.asarray(seconds, dtype=float)
    return {"library": str(compiled.library_path), "calls": int(seconds.size),
            "call_median_us": float(np.median(seconds) * 1e6) if seconds.size else None,
            "call_max_us": float(np.max(seconds) * 1e6) if seconds.size else None}  # fmt: skip


def cortex_m7_objects(out: Path, generated: str, wrapper: str, *more: str) -> dict[str, Any]:
    """Cortex-M7 objects of a package's generated C and its hand-written wrapper, and sizes.

    ``OUT/GENERATED.c`` is CasADi's code, built with
    :data:`~omnispin.solvers.codegen.CORTEX_M7_FLAGS`; ``OUT/WRAPPER.c`` the
    wrapper, and the further hand-written files ``more``, built with the further warnings of
    :data:`~omnispin.solvers.codegen.STRICT_CORTEX_M7_FLAGS`. Returns
    ``compiler``, ``objects`` (name to path), ``flash_bytes`` (text and data in all, ``None``
    without ``arm-none-eabi-size``) and ``flash_bytes_by_object``.
    """
    flags = {generated: CORTEX_M7_FLAGS, **dict.fromkeys((wrapper, *more), STRICT_CORTEX_M7_FLAGS)}
    objects = {
        f"{name}.o": compile_c([out / f"{name}.c"], kind="executable", flags=(*flags[name], "-c"),
                               libraries=(), compiler="arm-none-eabi-gcc", name=f"{name}.o")
        for name in flags
    }  # fmt: skip
    sizes = {name: flash_bytes(path) for name, path in objects.items()}
    total = None if None in sizes.values() else sum(sizes.values())
    return {"compiler": "arm-none-eabi-gcc", "objects": {k: str(v) for k, v in objects.items()},
            "flash_bytes": total, "flash_bytes_by_object": sizes}  # fmt: skip


def json_text(value: Any, indent: int | None = None) -> str:
    """The JSON text a command prints or writes: :func:`strict_json` of ``value``, valid JSON.

    Examples
    --------
    >>> import math
    >>> json_text({"rms": [0.5, math.inf], "diverged": True})
    '{"rms": [0.5, null], "diverged": true}'
    """
    return json.dumps(strict_json(value), indent=indent, allow_nan=False)


def strict_json(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by ``None``, for JSON that parsers accept.

    A study's or benchmark's number is not finite when what it measures did not happen or
    failed (an empty bin, a diverged flight's error); JSON has no such numbers, so it is
    ``null`` there.

    Examples
    --------
    Nested containers are walked (tuples become lists); other values pass unchanged:

    >>> import json, math
    >>> strict_json({"a": math.nan, "b": [1.0, math.inf, (2, -math.inf)], "c": "x"})
    {'a': None, 'b': [1.0, None, [2, None]], 'c': 'x'}
    >>> json.dumps(strict_json({"error_m": math.nan}), allow_nan=False)
    '{"error_m": null}'
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: strict_json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(item) for item in value]
    return value


def output_directory(text: str) -> Path:
    """Argparse type of ``--out``: a directory, created when needed (not an existing file).

    Examples
    --------
    An existing directory or a path not there yet is accepted (and not created here); an
    existing file is refused:

    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> output_directory(str(folder)) == folder, output_directory(str(folder / "new")).exists()
    (True, False)
    >>> (folder / "summary.json").write_text("{}")
    2
    >>> output_directory(str(folder / "summary.json"))
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a directory, '.../summary.json' is a file
    >>> import shutil
    >>> shutil.rmtree(folder)
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"must be a directory, {text!r} is a file")
    return path


def add_flight_code_arguments(parser: argparse.ArgumentParser, out: str) -> None:
    """The options every code generator for a flight computer takes.

    ``--target host|cortex-m7``, ``--run`` (the example program, under qemu for the
    Cortex-M7, compared with the host's), ``--out`` (default ``out``) and ``--json``.
    """
    parser.add_argument("--target", choices=TARGETS, default="host")
    parser.add_argument(
        "--run", action="store_true",
        help="run the example program; for cortex-m7 under qemu-system-arm -M mps2-an500, "
        "compared with the host build (exit status 1 if they differ at all)",
    )
    parser.add_argument("--out", type=output_directory, default=Path(out),
                        help="output directory (default: %(default)s)")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print the JSON summary")


def build_parser() -> argparse.ArgumentParser:
    """Assemble the argument parser from the registered command modules."""
    parser = argparse.ArgumentParser(
        prog="omnispin",
        description="Model, analyse, design and control the Monospinner and the Omav.",
    )
    parser.add_argument("--version", action="version", version=f"omnispin {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``omnispin`` command and return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ParameterError, UsageError, MissingExtraError) as exc:
        print(f"omnispin: error: {exc}", file=sys.stderr)
        return 2
    except PlantError as exc:  # a user's plant, flown by any command
        print(f"omnispin: error: --plant: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output that cannot be written, a file that cannot be read
        where = f"{exc.filename}: " if exc.filename is not None else ""
        print(f"omnispin: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except MemoryError:  # e.g. --samples beyond what the batch's records fit in
        print("omnispin: error: not enough memory for this run (fewer samples, a shorter "
              "flight or fewer instances)", file=sys.stderr)  # fmt: skip
        return 2
    except KeyboardInterrupt:
        print("omnispin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # ``python -m`` runs this file as ``__main__``, a second copy of the module whose
    # ``UsageError`` is not the one the commands raise: run the module they import
    sys.exit(importlib.import_module("omnispin.toolbox.cli.main").main())
