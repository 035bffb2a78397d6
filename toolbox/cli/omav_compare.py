"""``omnispin omav compare``: several flights' tracking errors side by side, from their logs.

Reads Omav flight logs (:meth:`omnispin.toolbox.omav.SimulationLog.read_csv`, what ``omav fly
--out`` writes), prints each one's errors (:func:`omnispin.toolbox.omav.tracking_errors`) and
overlays them in one figure (:func:`omnispin.toolbox.plotting.omav.plot_comparison`): a flight
before and after learning, two controllers, two vehicles. JSON keys in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from omnispin.toolbox.cli.main import json_text, output_directory
from omnispin.toolbox.omav.simulation import SimulationLog, tracking_errors
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.omav import plot_comparison

__all__ = ["FIGURE", "register", "run_compare"]

#: The figure ``--out`` gets.
FIGURE = "omav_compare.png"


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``compare`` to the ``omav`` command group."""
    parser = commands.add_parser(
        "compare", help="compare flights' tracking errors from their flight logs",
        description="Read Omav flight logs (omav fly --out writes them), print each flight's "
        "RMS and largest attitude and position errors and overlay them in one figure.",
    )  # fmt: skip
    parser.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                        help="flight logs (CSV of omav fly --out)")  # fmt: skip
    parser.add_argument("--out", type=output_directory, metavar="DIR",
                        help=f"write {FIGURE} here")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    """Read the logs, print their errors, write the figure."""
    names = [str(path) for path in args.logs]
    if len(set(names)) != len(names):
        raise ParameterError("LOG", "each log may be given once")
    logs = {name: SimulationLog.read_csv(path) for name, path in zip(names, args.logs,
                                                                        strict=True)}  # fmt: skip
    flights = [{"log": name, **tracking_errors(log)} for name, log in logs.items()]
    figure = None if args.out is None else str(plot_comparison(logs, args.out / FIGURE))
    summary: dict[str, Any] = {"flights": flights, "figure": figure}
    if args.json:
        print(json_text(summary))
        return 0
    width = max(len(name) for name in names)
    print(f"{'log':<{width}}  attitude RMS [deg] (x y z)  position RMS [mm] (x y z)  samples")
    for flight in flights:
        if flight["samples"] == 0:
            print(f"{flight['log']:<{width}}  (no samples: diverged at once)")
            continue
        att = " ".join(f"{v:7.3f}" for v in flight["attitude_rms_deg"])
        pos = " ".join(f"{1000 * v:7.1f}" for v in flight["position_rms_m"])
        tail = "  DIVERGED" if flight["diverged"] else ""
        print(f"{flight['log']:<{width}}  {att}     {pos}    {flight['samples']}{tail}")
    if figure is not None:
        print(f"figure {figure}")
    return 0
