"""MPC variants against the thesis's controllers (Part A section 4's outlook; Part B1).

``omnispin study mpc`` runs two comparisons:

1. **Monospinner**: the thrust-constrained linear MPC
   (:class:`omnispin.toolbox.monospinner.MPCController`) against the clipped LQR (4.44) on the
   region of attraction of sampled throws (:func:`omnispin.toolbox.monospinner.roa_maps`): the
   reference vehicle hovers at 75 % of its maximum thrust, so the throws saturate it. Both fly
   the same throws, noise, estimator and clipping: the constant-gain extended Kalman filter
   (:class:`omnispin.toolbox.monospinner.ConstantGainEKF`), and again with the thesis's
   Kalman filter (4.49) (``kalman_filter`` in the summary). Figure ``monospinner_roa.png``:
   the recovery probability over body-rate deviation and tilt of each with the extended
   filter, and their difference.
2. **Omav**: the 63-degree figure-8 with the default true plant, flown by the geometric PID
   (5.4)-(5.7), the PID with the GP compensation (5.15)-(5.20), the nominal NMPC and the NMPC
   with the learned GP mean in its prediction model
   (:func:`omnispin.toolbox.omav.nmpc_comparison.figure8_flights`). Figure
   ``omav_figure8.png``: the attitude error per body axis of each flight.

Each section is written to its own JSON file as it finishes; ``--resume`` skips finished
sections. The summary keys are documented in ``docs/cli.md``.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.toolbox.monospinner import (  # noqa: E402
    MonospinnerParams,
    MPCSettings,
    RegionOfAttraction,
    roa_maps,
    saturated_fractions,
)
from omnispin.toolbox.omav import OmavParams  # noqa: E402
from omnispin.toolbox.omav.nmpc_comparison import figure8_flights  # noqa: E402
from omnispin.toolbox.omav.simulation import SimulationLog  # noqa: E402
from omnispin.toolbox.study_runner import cached_section, check_resume  # noqa: E402
from tqdm import tqdm  # noqa: E402

__all__ = ["FLIGHTS", "THROWS", "TITLE", "report", "run"]

TITLE = "MPC: Monospinner region of attraction, Omav figure-8 tracking (issue 10)"

#: Throws of the region-of-attraction comparison (full, quick).
THROWS = {False: 2000, True: 300}

#: The flights of the Omav comparison, in the order of the figure's legend.
FLIGHTS = {
    "pid": "PID",
    "gp_pid": "GP-compensated PID",
    "nominal": "nominal NMPC",
    "gp": "GP-NMPC",
}


def run(
    out_dir: Path,
    quick: bool = False,
    progress: bool = True,
    *,
    plant: str = "default",
    seed: int = 0,
    resume: bool = False,
) -> dict[str, Any]:
    """Run both comparisons; write the figures and section files; return the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # the sections of a resumed run must come from the same settings (and MPC defaults)
    check_resume(out_dir, {"quick": quick, "plant": plant, "seed": seed,
                           "mpc": asdict(MPCSettings())}, resume)  # fmt: skip
    bar = tqdm(total=2, desc="mpc", disable=not progress)

    def monospinner() -> dict:
        n = THROWS[quick]
        vehicle = MonospinnerParams.reference()
        maps = roa_maps(vehicle, n_samples=n, seed=seed, estimator="ekf", progress=progress)
        _plot_roa(maps, out_dir / "monospinner_roa.png")
        lqr, mpc = maps["lqr"].recovered, maps["mpc"].recovered
        thesis_filter = roa_maps(vehicle, n_samples=n, seed=seed, estimator="kalman",
                                 progress=progress)
        return {"lqr": float(lqr.mean()), "mpc": float(mpc.mean()), "samples": n,
                "estimator": "ekf",
                "both": int(np.sum(lqr & mpc)), "only_lqr": int(np.sum(lqr & ~mpc)),
                "only_mpc": int(np.sum(~lqr & mpc)),
                "saturated_at_release": saturated_fractions(maps),
                "recovery_time_s": {name: float(np.median(m.recovery_time[lqr & mpc]))
                                    for name, m in maps.items()},
                "missed_returning": {name: int(np.sum(m.returning)) for name, m in maps.items()},
                "kalman_filter": {name: float(m.recovered.mean())
                                  for name, m in thesis_filter.items()}}  # fmt: skip

    roa = cached_section(out_dir / "monospinner_roa.json", resume, monospinner)
    bar.update()

    def omav() -> dict:
        flights = figure8_flights(OmavParams.reference(), quick, plant=plant, seed=seed)
        _plot_figure8(flights.logs, out_dir / "omav_figure8.png")
        return flights.summary(details=True)

    nmpc = cached_section(out_dir / "omav_nmpc.json", resume, omav)
    bar.update()
    bar.close()
    gp_better = [g < n for g, n in zip(nmpc["gp_attitude_rms_deg"],
                                       nmpc["nominal_attitude_rms_deg"], strict=True)]  # fmt: skip
    return {
        "plant": plant,
        "seed": seed,
        "monospinner_roa": roa,
        "omav_nmpc": nmpc,
        "targets": {
            "mpc_minus_lqr_points": 100.0 * (roa["mpc"] - roa["lqr"]),
            "mpc_20_points_more": bool(roa["mpc"] - roa["lqr"] >= 0.2),
            # the nominal NMPC, timed in flight around the call from Python; the benchmark
            # (omnispin bench mpc) times the same generated C inside C
            "nominal_nmpc_median_at_most_2_ms": bool(
                nmpc["details"]["nominal_solve_median_ms"] <= 2.0
            ),
            "gp_nmpc_better_every_axis": bool(all(gp_better)),
        },
    }


def _plot_roa(maps: dict[str, RegionOfAttraction], path: Path) -> Path:
    lqr, mpc = maps["lqr"], maps["mpc"]
    extent = [lqr.tilt_edges[0], lqr.tilt_edges[-1], lqr.rate_edges[0], lqr.rate_edges[-1]]
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.8), constrained_layout=True)
    for ax, (name, roa) in zip(axes[:2], (("LQR (clipped)", lqr), ("MPC", mpc)), strict=True):
        image = ax.imshow(roa.probability, origin="lower", aspect="auto", extent=extent,
                          vmin=0.0, vmax=1.0, cmap="viridis")  # fmt: skip
        ax.set_title(f"{name}: {roa.recovered.mean():.1%} of {roa.recovered.size} recover")
        fig.colorbar(image, ax=ax, label="recovery probability")
    difference = mpc.probability - lqr.probability
    limit = max(float(np.nanmax(np.abs(difference))), 1e-3)
    image = axes[2].imshow(difference, origin="lower", aspect="auto", extent=extent,
                           vmin=-limit, vmax=limit, cmap="RdBu")  # fmt: skip
    axes[2].set_title("MPC minus LQR")
    fig.colorbar(image, ax=axes[2], label="difference of probability")
    for ax in axes:
        ax.set_xlabel("initial tilt [deg]")
        ax.set_ylabel("body-rate deviation / |omega_bar|")
    fig.suptitle("Monospinner throws at the saturation limit (hover at 75 % of f_max), "
                 "both with the constant-gain extended Kalman filter")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _plot_figure8(logs: dict[str, SimulationLog], path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(10.5, 7.5), sharex=True, constrained_layout=True)
    for name, label in FLIGHTS.items():
        log = logs[name]
        error = np.degrees(log.attitude_error())
        rms = np.sqrt(np.mean(error**2, axis=0))
        for k, ax in enumerate(axes):
            ax.plot(log.t, error[:, k], lw=0.9, label=f"{label} (RMS {rms[k]:.2f} deg)")
    for k, ax in enumerate(axes):
        ax.set_ylabel(f"e_R body {'xyz'[k]} [deg]")
        ax.grid(True)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the curves
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Omav figure-8 (63 deg), default true plant: attitude error")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1%}"


def report(summary: dict[str, Any]) -> str:
    """Both comparisons as short tables."""
    roa, nmpc = summary["monospinner_roa"], summary["omav_nmpc"]
    sat = roa["saturated_at_release"]
    lines = [
        f"Monospinner throws recovered ({roa['samples']}, extended Kalman filter): "
        f"LQR {roa['lqr']:.1%}, MPC {roa['mpc']:.1%}; with the Kalman filter (4.49): "
        f"LQR {roa['kalman_filter']['lqr']:.1%}, MPC {roa['kalman_filter']['mpc']:.1%}",
        f"  of them saturated at release ({sat['samples']}): LQR {_percent(sat['lqr'])}, "
        f"MPC {_percent(sat['mpc'])}",
        f"  median recovery time (both recover): LQR {roa['recovery_time_s']['lqr']:.1f} s, "
        f"MPC {roa['recovery_time_s']['mpc']:.1f} s; misses still returning at the end: "
        f"LQR {roa['missed_returning']['lqr']}, MPC {roa['missed_returning']['mpc']}",
        f"Omav NMPC solve: median {nmpc['solve_median_ms']:.3f} ms, "
        f"max {nmpc['solve_max_ms']:.3f} ms",
        "figure-8 attitude RMS [deg]   x      y      z",
    ]
    for name, label in FLIGHTS.items():
        rms = nmpc[f"{name}_attitude_rms_deg"]
        lines.append(f"{label:28s} " + " ".join(f"{v:6.3f}" for v in rms))
    return "\n".join(lines)
