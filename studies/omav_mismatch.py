"""The mismatch presets of the Omav against the signature of the thesis's Table 5.1.

``omnispin study omav-mismatch`` flies the pitching trajectory (0 -> 60 -> 0 degrees) with
the nominal controller against each mismatch preset (``default``, calibrated to Table 5.1's
signature; ``severe``), for many random draws of the imperfections in one compiled batch, and
reports the mean absolute wrench error per axis (:func:`omnispin.toolbox.omav.calibration.
mismatch_signature`). It writes ``mismatch_signature.png``: the torque error per body axis of
each preset, the first draw as the IMU measures it, and Table 5.1's nominal row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.toolbox.omav.calibration import (  # noqa: E402
    THESIS_TABLE_5_1,
    mismatch_signature,
)
from omnispin.toolbox.omav.params import MISMATCH_PRESETS, OmavParams  # noqa: E402

__all__ = ["TITLE", "report", "run"]

TITLE = "Omav mismatch presets against Table 5.1 (Part B1 section 6.1)"


def run(out_dir: Path, quick: bool = False, progress: bool = True) -> dict[str, Any]:
    """Measure every preset's signature; write the figure; return the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = OmavParams.reference()
    draws = 4 if quick else 16
    presets = {
        name: mismatch_signature(params, mismatch, draws=draws)
        for name, mismatch in MISMATCH_PRESETS.items()
    }
    figure = _plot(presets, out_dir / "mismatch_signature.png")
    return {"thesis_table_5_1": THESIS_TABLE_5_1, "presets": presets, "figure": str(figure)}


def _plot(presets: dict[str, dict[str, Any]], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(9.5, 4.0))
    axes = np.arange(3)
    width = 0.8 / (2 * len(presets) + 1)
    ax.bar(axes, THESIS_TABLE_5_1["mean"], width, yerr=THESIS_TABLE_5_1["std"], capsize=3,
           label="thesis Table 5.1 (nominal, measured; bar: std)", color="0.6")  # fmt: skip
    for k, (name, sig) in enumerate(presets.items()):  # one colour per preset, hatched: IMU
        label = f"{name}: true, mean of {sig['draws']} draws (bar: spread over draws)"
        ax.bar(axes + (2 * k + 1) * width, sig["torque_mean_N_m"], width, color=f"C{k}",
               yerr=sig["torque_mean_spread_N_m"], capsize=3, label=label)  # fmt: skip
        ax.bar(axes + (2 * k + 2) * width, sig["draw0"]["measured_torque_mean_N_m"], width,
               yerr=sig["draw0"]["measured_torque_std_N_m"], capsize=3, hatch="//",
               color=f"C{k}", edgecolor="white", alpha=0.6,
               label=f"{name}: draw 0 measured by the IMU (bar: std over time)")  # fmt: skip
    ax.set_xticks(axes + 0.4 - width / 2, ["body x", "body y", "body z"])
    ax.set_ylabel("|M_cmd - M| [N m]")
    ax.set_title("Torque mismatch on the pitching trajectory")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def report(summary: dict[str, Any]) -> str:
    """The signatures as a table."""
    lines = ["preset    |M_cmd - M| [N m] x, y, z (true; draw 0 by IMU)     |F_cmd - F| [N]"]
    for name, sig in summary["presets"].items():
        true = ", ".join(f"{v:.3f}" for v in sig["torque_mean_N_m"])
        imu = ", ".join(f"{v:.3f}" for v in sig["draw0"]["measured_torque_mean_N_m"])
        force = ", ".join(f"{v:.2f}" for v in sig["force_mean_N"])
        lines.append(f"{name:9s} {true}  ({imu})   {force}")
    thesis = ", ".join(f"{v:.2f}" for v in summary["thesis_table_5_1"]["mean"])
    lines.append(f"thesis    {thesis} (measured)")
    return "\n".join(lines)
