"""``omnispin monospinner compare``: several flights side by side, from their flight logs.

Reads Monospinner flight logs (:meth:`omnispin.toolbox.monospinner.Trajectories.read_csv`,
the ``fly.csv`` of ``monospinner fly``), prints each one's distances from the reference and
overlays them (:func:`omnispin.toolbox.plotting.monospinner.plot_comparison`), as ``omav
compare`` does for the Omav. JSON keys in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.toolbox.cli.main import json_text, output_directory
from omnispin.toolbox.monospinner.closed_loop import Trajectories
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.plotting.monospinner import plot_comparison

__all__ = ["FIGURE", "flight_distances", "register", "run_compare"]

#: The figure ``--out`` gets.
FIGURE = "monospinner_compare.png"


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``compare`` to the ``monospinner`` command group."""
    parser = commands.add_parser(
        "compare", help="compare flights from their flight logs",
        description="Read Monospinner flight logs (monospinner fly writes fly.csv), print each "
        "flight's distance from the reference and overlay them in one figure.",
    )  # fmt: skip
    parser.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                        help="flight logs (fly.csv of monospinner fly)")  # fmt: skip
    parser.add_argument("--out", type=output_directory, metavar="DIR",
                        help=f"write {FIGURE} here")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_compare)


def flight_distances(flight: Trajectories) -> dict[str, Any]:
    """Per vehicle of a log: alive, and its centre of mass's distance from the reference.

    ``max_distance_m`` is the largest distance, ``final_distance_m`` its mean over the last
    second [m].

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.flight import hand_launch
    >>> vehicle = MonospinnerParams.reference()
    >>> caught = hand_launch(design_controller(vehicle), vehicle, duration=3.0).flight
    >>> d = flight_distances(caught)
    >>> d["alive"], d["max_distance_m"][0] > d["final_distance_m"][0]
    ([True], True)
    """
    distance = flight.distance()
    last = flight.t >= flight.t[-1] - 1.0
    return {"alive": [bool(a) for a in flight.alive],
            "max_distance_m": np.nanmax(distance, axis=0).tolist(),
            "final_distance_m": np.nanmean(distance[last], axis=0).tolist()}  # fmt: skip


def run_compare(args: argparse.Namespace) -> int:
    """Read the logs, print their distances, write the figure."""
    names = [str(path) for path in args.logs]
    if len(set(names)) != len(names):
        raise ParameterError("LOG", "each log may be given once")
    flights = {name: Trajectories.read_csv(path) for name, path in zip(names, args.logs,
                                                                          strict=True)}  # fmt: skip
    rows = [{"log": name, "vehicles": int(f.alive.size), **flight_distances(f)}
            for name, f in flights.items()]  # fmt: skip
    figure = None if args.out is None else str(plot_comparison(flights, args.out / FIGURE))
    summary: dict[str, Any] = {"flights": rows, "figure": figure}
    if args.json:
        print(json_text(summary))
        return 0
    width = max(len(name) for name in names)
    print(f"{'log':<{width}}  vehicles  alive  largest distance [m]  over the last second [m]")
    for row in rows:
        print(f"{row['log']:<{width}}  {row['vehicles']:8d}  {sum(row['alive']):5d}  "
              f"{max(row['max_distance_m']):20.3f}  {max(row['final_distance_m']):24.3f}")
    if figure is not None:
        print(f"figure {figure}")
    return 0
