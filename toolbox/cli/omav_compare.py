"""``omnispin omav compare``: the Omav's flights side by side, from their flight logs.

Reads Omav flight logs (:meth:`omnispin.toolbox.omav.SimulationLog.read_csv`, what ``omav fly
--out`` writes), prints each one's errors (:func:`omnispin.toolbox.omav.tracking_errors`) and
overlays them (:func:`omnispin.toolbox.plotting.omav.plot_comparison`): a flight before and
after learning, two controllers, two vehicles (:mod:`omnispin.toolbox.cli.flight_compare`).
"""

from __future__ import annotations

from typing import Any

from omnispin.toolbox.cli.flight_compare import Comparison
from omnispin.toolbox.omav.simulation import SimulationLog, tracking_errors
from omnispin.toolbox.plotting.omav import plot_comparison

__all__ = ["OMAV"]


def _row(row: dict[str, Any]) -> str:
    """Attitude RMS [deg] and position RMS [mm] per axis, the samples, DIVERGED."""
    if row["samples"] == 0:
        return "(no samples: diverged at once)"
    att = " ".join(f"{v:7.3f}" for v in row["attitude_rms_deg"])
    pos = " ".join(f"{1000 * v:7.1f}" for v in row["position_rms_m"])
    return f"{att}     {pos}    {row['samples']}" + ("  DIVERGED" if row["diverged"] else "")


#: ``omav compare``: tracking errors per log.
OMAV = Comparison(
    vehicle="Omav", log_name="omav_fly_log.csv of omav fly --out", figure="omav_compare.png",
    read=SimulationLog.read_csv, measure=tracking_errors,
    header="attitude RMS [deg] (x y z)  position RMS [mm] (x y z)  samples", row=_row,
    plot=plot_comparison,
)  # fmt: skip
