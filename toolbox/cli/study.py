"""``omnispin study NAME``: run a reproduced result of the thesis and save its summary."""

from __future__ import annotations

import argparse
import importlib
import inspect
from pathlib import Path

from omnispin.studies import STUDIES
from omnispin.toolbox.cli.main import (
    UsageError,
    json_text,
    output_directory,
    seed_argument,
)
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.plant import PLANTS, load_plant
from omnispin.toolbox.params import ParameterError

__all__ = ["FORWARDED", "register", "run"]

#: Options forwarded to a study's ``run`` as keyword arguments when given.
FORWARDED = ("seed", "scheduler", "resume", "workers", "plant")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``study`` command."""
    parser = subparsers.add_parser(
        "study",
        help="reproduce a result of the thesis",
        description="Run a study; it writes its figures, files and summary.json into "
        "OUT/NAME and prints the summary with --json.",
    )
    parser.add_argument("name", choices=sorted(STUDIES), help="study to run")
    parser.add_argument("--quick", action="store_true", help="smaller run of the same code")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--out", type=output_directory, default="omnispin-out", metavar="DIR",
        help="output folder (default: %(default)s)",
    )
    parser.add_argument("--seed", type=seed_argument, help="random seed")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address")
    parser.add_argument("--resume", action="store_true", default=None, help="skip finished work")
    parser.add_argument("--workers", type=int, help="number of local worker processes")
    parser.add_argument(
        "--plant", metavar="PLANT",
        help=f"true plant of an Omav study: {', '.join(PLANTS)} or MODULE:FUNCTION",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the study and write ``summary.json``."""
    module = importlib.import_module(STUDIES[args.name])
    options = {k: getattr(args, k) for k in FORWARDED if getattr(args, k) is not None}
    accepted = inspect.signature(module.run).parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in accepted.values())
    for key in options:
        if key not in accepted and not takes_any:
            raise UsageError(f"study {args.name} does not take --{key}")
    if args.workers is not None and args.workers < 1:
        raise ParameterError("--workers", "must be >= 1")
    if args.plant is not None:  # before the study's first flight, not at it
        try:
            load_plant(args.plant, OmavParams.reference())
        except ValueError as exc:
            raise ParameterError("--plant", str(exc)) from None
    out_dir = Path(args.out) / args.name
    summary = module.run(out_dir, quick=args.quick, progress=not args.no_progress, **options)
    summary = {"study": args.name, "title": module.TITLE, "quick": args.quick, **summary}
    text = json_text(summary, 2)
    (out_dir / "summary.json").write_text(text)
    if args.json:
        print(text)
    else:
        if hasattr(module, "report"):  # a study with a printed result (a table)
            print(module.report(summary))
        print(f"{module.TITLE}: results in {out_dir}")
    return 0
