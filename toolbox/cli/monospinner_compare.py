"""``omnispin monospinner compare``: the Monospinner's flights side by side, from their logs.

Reads Monospinner flight logs (:meth:`omnispin.toolbox.monospinner.Trajectories.read_csv`,
the ``fly.csv`` of ``monospinner fly``), prints each one's distances from the reference and
overlays them (:func:`omnispin.toolbox.plotting.monospinner.plot_comparison`), as ``omav
compare`` does for the Omav (:mod:`omnispin.toolbox.cli.flight_compare`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from omnispin.toolbox.cli.flight_compare import Comparison
from omnispin.toolbox.monospinner.closed_loop import Trajectories
from omnispin.toolbox.plotting.monospinner import plot_comparison

__all__ = ["MONOSPINNER", "flight_distances"]


def flight_distances(flight: Trajectories) -> dict[str, Any]:
    """Per vehicle of a log: alive, and its centre of mass's distance from the reference.

    ``vehicles`` counts them; ``max_distance_m`` is each one's largest distance,
    ``final_distance_m`` its mean over the last second [m].

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.flight import hand_launch
    >>> vehicle = MonospinnerParams.reference()
    >>> caught = hand_launch(design_controller(vehicle), vehicle, duration=3.0).flight
    >>> d = flight_distances(caught)
    >>> d["vehicles"], d["alive"], d["max_distance_m"][0] > d["final_distance_m"][0]
    (1, [True], True)
    """
    distance = flight.distance()
    last = flight.t >= flight.t[-1] - 1.0
    return {"vehicles": int(flight.alive.size), "alive": [bool(a) for a in flight.alive],
            "max_distance_m": np.nanmax(distance, axis=0).tolist(),
            "final_distance_m": np.nanmean(distance[last], axis=0).tolist()}  # fmt: skip


def _row(row: dict[str, Any]) -> str:
    """Vehicles, how many alive, the largest distances (the largest over the vehicles)."""
    return (f"{row['vehicles']:8d}  {sum(row['alive']):5d}  {max(row['max_distance_m']):20.3f}"
            f"  {max(row['final_distance_m']):24.3f}")


#: ``monospinner compare``: distances from the reference per log.
MONOSPINNER = Comparison(
    vehicle="Monospinner", log_name="fly.csv of monospinner fly", figure="monospinner_compare.png",
    read=Trajectories.read_csv, measure=flight_distances,
    header="vehicles  alive  largest distance [m]  over the last second [m]", row=_row,
    plot=plot_comparison,
)  # fmt: skip
