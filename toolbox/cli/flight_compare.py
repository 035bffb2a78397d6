"""``omnispin VEHICLE compare``: several flights side by side, from their flight logs.

One command for every vehicle (:class:`Comparison` says how to read, measure, tabulate and
plot that vehicle's logs): reads the logs, prints a line per flight, overlays them in one
figure with ``--out``; ``--json`` prints ``{"flights": [...], "figure": path or null}``
(``docs/cli.md``). The vehicles' comparisons are :data:`omnispin.toolbox.cli.omav_compare.
OMAV` and :data:`omnispin.toolbox.cli.monospinner_compare.MONOSPINNER`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omnispin.toolbox.cli.main import json_text, output_directory
from omnispin.toolbox.params import ParameterError

__all__ = ["Comparison", "register"]


@dataclass(frozen=True)
class Comparison:
    """How ``compare`` treats one vehicle's flight logs.

    Attributes
    ----------
    vehicle
        The vehicle's name in the help texts (``"Omav"``).
    log_name
        What its logs are called in the help (``"omav_fly_log.csv of omav fly --out"``).
    figure
        The figure's file name in ``--out``.
    read
        Path -> the flight (the vehicle's log type).
    measure
        The flight -> its JSON object (without ``log``).
    header
        The text table's header (after the ``log`` column).
    row
        The JSON object -> its text line (after the ``log`` column).
    plot
        ``{log: flight}``, path -> the figure's path.
    """

    vehicle: str
    log_name: str
    figure: str
    read: Callable[[Path], Any]
    measure: Callable[[Any], dict[str, Any]]
    header: str
    row: Callable[[dict[str, Any]], str]
    plot: Callable[[dict[str, Any], Path], Path]


def register(commands: argparse._SubParsersAction, comparison: Comparison) -> None:
    """Add ``compare`` for ``comparison``'s vehicle to its command group."""
    parser = commands.add_parser(
        "compare", help="compare flights from their flight logs",
        description=f"Read {comparison.vehicle} flight logs ({comparison.log_name}), print a "
        "line per flight and overlay them in one figure.",
    )  # fmt: skip
    parser.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                        help=f"flight logs ({comparison.log_name})")  # fmt: skip
    parser.add_argument("--out", type=output_directory, metavar="DIR",
                        help=f"write {comparison.figure} here")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_compare, comparison=comparison)


def run_compare(args: argparse.Namespace) -> int:
    """Read the logs, print a line per flight, write the figure."""
    comparison: Comparison = args.comparison
    names = [str(path) for path in args.logs]
    if len(set(names)) != len(names):
        raise ParameterError("LOG", "each log may be given once")
    flights = {name: comparison.read(path) for name, path in zip(names, args.logs, strict=True)}
    rows = [{"log": name, **comparison.measure(flight)} for name, flight in flights.items()]
    figure = (None if args.out is None
              else str(comparison.plot(flights, args.out / comparison.figure)))  # fmt: skip
    if args.json:
        print(json_text({"flights": rows, "figure": figure}))
        return 0
    width = max(len(name) for name in names)
    print(f"{'log':<{width}}  {comparison.header}")
    for row in rows:
        print(f"{row['log']:<{width}}  {comparison.row(row)}")
    if figure is not None:
        print(f"figure {figure}")
    return 0
