"""``omnispin VEHICLE params``: a vehicle's parameter file, to start a design from.

Every vehicle's command group has this command (:func:`register`): it prints or writes the
shipped reference file with the comment on each value, or a vehicle file (``--params``)
changed by ``--set TABLE.KEY=VALUE``, validated, so that a design variant is one command::

    omnispin omav params --set vehicle.mass_kg=7.0 --out heavy.toml
    omnispin omav analyze --params heavy.toml
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import Any

from omnispin.toolbox.cli.main import json_text
from omnispin.toolbox.params import ParameterError, VehicleParams

__all__ = ["parse_setting", "register", "run_params"]


def parse_setting(text: str) -> tuple[str, Any]:
    """``TABLE.KEY=VALUE`` as ``(path, value)``; the value is read as TOML, else as a string.

    Examples
    --------
    >>> parse_setting("vehicle.mass_kg=7.0")
    ('vehicle.mass_kg', 7.0)
    >>> parse_setting("vehicle.inertia_kg_m2=[[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.2]]")[1][2]
    [0, 0, 0.2]
    >>> parse_setting("vehicle.name=heavy")
    ('vehicle.name', 'heavy')
    >>> parse_setting("mass")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: --set: must be TABLE.KEY=VALUE (got 'mass')
    """
    path, equals, value = text.partition("=")
    if not equals or not path.strip():
        raise ParameterError("--set", f"must be TABLE.KEY=VALUE (got {text!r})")
    try:
        parsed = tomllib.loads(f"value = {value}")["value"]
    except tomllib.TOMLDecodeError:
        parsed = value  # a bare word: a string such as a name
    return path.strip(), parsed


def register(commands: argparse._SubParsersAction, params_type: type[VehicleParams]) -> None:
    """Add ``params`` to a vehicle's command group, for its parameter type."""
    kind = params_type.VEHICLE_TYPE
    parser = commands.add_parser(
        "params",
        help=f"print or write a parameter file of the {kind.capitalize()} (the reference, or a "
        "changed one)",
        description=f"Without options, the shipped reference {kind.capitalize()} file with the "
        "comment on "
        "each value. With --params and/or --set, that vehicle validated and changed, as a "
        "file without comments.",
    )
    parser.add_argument("--params", type=Path, metavar="FILE",
                        help="vehicle file to start from (default: the reference)")  # fmt: skip
    parser.add_argument(
        "--set", action="append", default=[], metavar="TABLE.KEY=VALUE", dest="settings",
        help="change one value by its file key, in the file's units (repeatable), e.g. "
        "vehicle.mass_kg=7.0",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, metavar="FILE",
                        help="write the file here instead of printing it")  # fmt: skip
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    parser.add_argument("--json", action="store_true",
                        help="print the parameters as one JSON object instead")  # fmt: skip
    parser.set_defaults(func=run_params, params_type=params_type)


def run_params(args: argparse.Namespace) -> int:
    """Print or write the parameter file."""
    params_type: type[VehicleParams] = args.params_type
    changes = dict(parse_setting(text) for text in args.settings)
    if args.params is None and not changes:
        text = params_type.reference_text()
        vehicle = params_type.reference()
    else:
        start = (params_type.reference() if args.params is None
                 else params_type.from_toml(args.params))  # fmt: skip
        vehicle = start.with_file_values(changes)
        source = "the reference vehicle" if args.params is None else str(args.params)
        header = f"{params_type.VEHICLE_TYPE} parameters: {source}"
        if changes:
            header += " with " + ", ".join(f"{k} = {v!r}" for k, v in changes.items())
        text = vehicle.toml_text(header)
    if args.json:
        print(json_text(vehicle.to_dict()))
        return 0
    if args.out is None:
        sys.stdout.write(text)
        return 0
    if args.out.exists() and not args.force:
        raise ParameterError("--out", f"{args.out} exists (--force overwrites it)")
    try:
        args.out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ParameterError("--out", f"cannot write {args.out} ({exc.strerror})") from None
    print(f"wrote {args.out}")
    return 0

