"""Figures of a Monospinner: its analysis, a flight, the region of attraction."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.symbolic.monospinner import INERTIAL_LAYOUT  # noqa: E402
from omnispin.toolbox.controllability import RANK_RTOL  # noqa: E402
from omnispin.toolbox.monospinner.analysis import Analysis  # noqa: E402
from omnispin.toolbox.monospinner.closed_loop import Trajectories  # noqa: E402
from omnispin.toolbox.monospinner.flight import FlightResult, euler_123  # noqa: E402
from omnispin.toolbox.monospinner.roa import RegionOfAttraction  # noqa: E402
from omnispin.toolbox.monospinner.robustness import MonteCarloResult  # noqa: E402

__all__ = ["plot_analysis", "plot_comparison", "plot_flight", "plot_monte_carlo", "plot_roa"]


def plot_analysis(
    analysis: Analysis, path: Path, reference_spectrum: np.ndarray | None = None
) -> None:
    """Spectrum of A_c (4.43) and the PBH distance to rank loss of every mode.

    Parameters
    ----------
    analysis
        A completed analysis with a hover solution.
    path
        Where to write the PNG.
    reference_spectrum
        Eigenvalues to overlay (e.g. the thesis's), or ``None``.

    Raises
    ------
    ValueError
        If the analysis has no hover solution (nothing to plot).

    Examples
    --------
    The reference vehicle's spectrum with the thesis's overlaid, written as a PNG into a
    temporary directory; an analysis without hover is refused with its reason:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> from omnispin.toolbox.monospinner.analysis import THESIS_SPECTRUM
    >>> vehicle = MonospinnerParams.reference()
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "analysis.png"
    ...     plot_analysis(analyze(vehicle), path, THESIS_SPECTRUM)
    ...     print(path.exists(), path.read_bytes()[1:4])
    True b'PNG'
    >>> plot_analysis(analyze(vehicle.replace(max_thrust=1.0)), Path("unused.png"))
    Traceback (most recent call last):
    ...
    ValueError: no hover solution: every physical root needs more than the maximum thrust 1 N
    """
    lin, ctrl = analysis.linearization, analysis.controllability
    if lin is None or ctrl is None:
        raise ValueError(f"no hover solution: {analysis.hover.reason}")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    eig = np.linalg.eigvals(lin.A_c)
    ax1.scatter(eig.real, eig.imag, marker="x", s=60, color="tab:blue", label="model, A_c")
    if reference_spectrum is not None:
        ax1.scatter(
            reference_spectrum.real, reference_spectrum.imag, marker="o", s=90,
            facecolors="none", edgecolors="tab:red", label="thesis",
        )
    ax1.axvline(0.0, color="k", lw=0.8)
    ax1.set_xlabel("Re(lambda) [1/s]")
    ax1.set_ylabel("Im(lambda) [rad/s]")
    ax1.set_title(f"Spectrum of A_c  ({analysis.params.name})")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="upper left")

    labels, ratios, colors = [], [], []
    for name, result in (("full", ctrl.full), ("reduced", ctrl.reduced), ("A_c", ctrl.augmented)):
        for m in result.modes:
            lam = m.eigenvalue
            re = 0.0 if abs(lam.real) < 5e-3 else lam.real
            im = 0.0 if abs(lam.imag) < 5e-3 else lam.imag
            labels.append(f"{name}: {re:.2f}{im:+.2f}i (x{m.multiplicity})")
            ratios.append(max(m.sigma_ratio, 1e-17))
            colors.append("tab:green" if m.full_rank else "tab:red")
    y = np.arange(len(labels))
    ax2.barh(y, ratios, color=colors)
    ax2.set_xscale("log")
    ax2.axvline(RANK_RTOL, color="k", ls="--", lw=1.0, label="rank tolerance")
    ax2.legend(loc="lower right", fontsize=8)
    ax2.set_yticks(y, labels, fontsize=7)
    ax2.invert_yaxis()
    ax2.set_xlabel("sigma_min / sigma_max of [lambda I - A, B]")
    ax2.set_title("PBH test per eigenvalue (red: rank deficient)")
    ax2.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_flight(
    result: FlightResult, path: Path, title: str, events: tuple[tuple[float, str], ...] = ()
) -> None:
    """Position with its reference, roll/pitch and body rates of a scenario against time.

    The platform phase of a take-off, if any, comes first (no reference: the controller is
    off). Roll and pitch are the Euler (1, 2, 3) angles from E to B
    (:func:`~omnispin.toolbox.monospinner.flight.euler_123`), as Figs. 4.8 and 4.9 plot them;
    ``events`` are ``(time, label)`` pairs drawn as vertical lines.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.flight import hand_launch
    >>> vehicle = MonospinnerParams.reference()
    >>> result = hand_launch(design_controller(vehicle), vehicle, duration=2.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "hand_launch.png"
    ...     plot_flight(result, path, "Hand launch", ((0.0, " release"),))
    ...     print(path.read_bytes()[1:4])
    b'PNG'
    """
    parts = [(result.flight.t, result.flight.plant[:, 0], result.flight.s_ref[:, 0])]
    if result.platform is not None:
        phase = result.platform
        parts.insert(0, (phase.t, phase.plant, np.full((phase.t.size, 3), np.nan)))
    t = np.concatenate([part[0] for part in parts])
    x = np.concatenate([part[1] for part in parts])
    reference = np.concatenate([part[2] for part in parts])
    colours = ("tab:blue", "tab:orange", "tab:green")
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for i, (name, colour) in enumerate(zip("xyz", colours, strict=True)):
        axes[0].plot(t, x[:, INERTIAL_LAYOUT.index(f"s_{name}")], color=colour, label=name)
        axes[0].plot(t, reference[:, i], color=colour, ls="--", lw=1, label=f"{name}_ref")
    axes[0].set_ylabel("position [m]")
    angles = np.degrees(euler_123(x))
    axes[1].plot(t, angles[:, 0], label="roll")
    axes[1].plot(t, angles[:, 1], label="pitch")
    axes[1].set_ylabel("Euler (1,2,3) E to B [deg]")
    for name in ("p_B", "q_B", "r_B"):
        axes[2].plot(t, x[:, INERTIAL_LAYOUT.index(name)], label=name)
    axes[2].set_ylabel("body rates $\\omega_{BE}^B$ [rad/s]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        for t_event, _ in events:
            ax.axvline(t_event, color="grey", ls=":", lw=1)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # beside the curves
        ax.grid(alpha=0.3)
    for t_event, label in events:
        axes[0].annotate(label, (t_event, axes[0].get_ylim()[1]), fontsize=8, ha="left",
                         va="bottom")  # fmt: skip
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_comparison(flights: dict[str, Trajectories], path: Path) -> Path:
    """Overlay several logs' flights: distance from the reference and tilt; return ``path``.

    One colour per log (labelled by its key), every vehicle of a log in it; the tilt is the
    angle between body z and inertial z (Euler (1, 2, 3) roll and pitch combined).

    Examples
    --------
    >>> import tempfile
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.flight import hand_launch
    >>> vehicle = MonospinnerParams.reference()
    >>> caught = hand_launch(design_controller(vehicle), vehicle, duration=2.0).flight
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = plot_comparison({"throw": caught}, Path(tmp) / "compare.png")
    ...     print(out.name, out.exists())
    compare.png True
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for k, (name, flight) in enumerate(flights.items()):
        colour = f"C{k % 10}"
        distance = flight.distance()
        for j in range(distance.shape[1]):
            angles = euler_123(flight.plant[:, j])
            tilt = np.degrees(np.arccos(np.clip(np.cos(angles[:, 0]) * np.cos(angles[:, 1]),
                                                -1.0, 1.0)))  # fmt: skip
            label = name if j == 0 else None
            axes[0].plot(flight.t, distance[:, j], color=colour, lw=1.0, label=label)
            axes[1].plot(flight.t, tilt, color=colour, lw=0.8, label=label)
    axes[0].set_ylabel("distance from the reference [m]")
    axes[1].set_ylabel("tilt of body z [deg]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_monte_carlo(result: MonteCarloResult, path: Path) -> Path:
    """Histogram of the vehicles' distances from the reference at the end; return ``path``.

    Logarithmic bins; the failure distance is marked, diverged vehicles are counted in the
    title.

    Examples
    --------
    >>> import tempfile
    >>> result = MonteCarloResult(
    ...     failures=1, final_distance=np.array([0.02, 0.05, np.inf]),
    ...     finite=np.array([True, True, False]), vehicles_p=np.zeros((18, 3)),
    ...     duration=10.0, perturbation=0.1, failure_distance=5.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = plot_monte_carlo(result, Path(tmp) / "mc.png")
    ...     print(out.name, out.exists())
    mc.png True
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    distance = result.final_distance[np.isfinite(result.final_distance)]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if distance.size:
        low = max(float(distance.min()), 1e-4)
        high = max(float(distance.max()), result.failure_distance) * 1.5
        ax.hist(distance, bins=np.geomspace(low, high, 30), color="tab:blue", alpha=0.8)
    ax.axvline(result.failure_distance, color="tab:red", ls="--",
               label=f"failure distance {result.failure_distance:g} m")  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel("distance from the reference at the end [m]")
    ax.set_ylabel("vehicles")
    ax.set_title(f"{result.n_vehicles} vehicles perturbed by up to "
                 f"{100 * result.perturbation:g} %, {result.duration:g} s: {result.failures} "
                 f"failed ({int(np.sum(~result.finite))} diverged)")  # fmt: skip
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_roa(roa: RegionOfAttraction, path: Path) -> None:
    """Recovery probability over body-rate deviation and tilt, and the samples.

    Examples
    --------
    The map of 16 small throws (all recovered, on one bin), written as a PNG into a
    temporary directory:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.roa import region_of_attraction
    >>> vehicle = MonospinnerParams.reference()
    >>> roa = region_of_attraction(design_controller(vehicle), vehicle, n_samples=16,
    ...                            max_rate_fraction=0.1, max_angle_deg=5.0, duration=2.0,
    ...                            bins=(1, 1))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = Path(tmp) / "roa.png"
    ...     plot_roa(roa, path)
    ...     print(path.exists(), path.read_bytes()[1:4])
    True b'PNG'
    """
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    mesh = ax1.pcolormesh(100 * roa.rate_edges, roa.tilt_edges, roa.probability.T,
                          vmin=0, vmax=1, cmap="RdYlGn")
    fig.colorbar(mesh, ax=ax1, label="recovery probability")
    ax1.set_xlabel("body-rate deviation $|\\omega_0-\\bar\\omega|/|\\bar\\omega|$ [%]")
    ax1.set_ylabel("tilt of $n_a$ from vertical [deg]")
    ax1.set_title("Recovery probability (binned)")
    tilt = np.degrees(roa.tilt)
    ax2.scatter(100 * roa.rate_fraction[~roa.recovered], tilt[~roa.recovered], s=6,
                color="tab:red", label="not recovered")
    ax2.scatter(100 * roa.rate_fraction[roa.recovered], tilt[roa.recovered], s=6,
                color="tab:green", label="recovered")
    ax2.set_xlabel("body-rate deviation [%]")
    ax2.set_ylabel("tilt [deg]")
    ax2.set_title("Sampled throws")
    ax2.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
