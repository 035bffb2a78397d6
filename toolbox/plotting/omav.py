"""Figures of the Omav: a flight's tracking errors and actuator commands, its analysis."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.symbolic.omav import ACTUATORS, ARM_AZIMUTHS, N_ARMS  # noqa: E402
from omnispin.toolbox.loop import CasadiBlock  # noqa: E402
from omnispin.toolbox.omav.analysis import OmavAnalysis, TrajectoryDemand  # noqa: E402
from omnispin.toolbox.omav.observer import WrenchObserver, gust_force  # noqa: E402
from omnispin.toolbox.omav.simulation import SimulationLog  # noqa: E402

__all__ = ["plot_analysis", "plot_comparison", "plot_flight", "plot_monte_carlo", "plot_observer"]


def plot_flight(log: SimulationLog, directory: Path, title: str) -> list[Path]:
    """Write the tracking-error and actuator plots of a flight; return their paths.

    Examples
    --------
    The two figures of a tenth of a second of the ``pitch`` trajectory, written into a
    directory that is created inside a temporary one:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> log = simulate(OmavParams.reference(), trajectory("pitch"), duration_s=0.1)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = plot_flight(log, Path(tmp) / "figures", "pitch")
    ...     print([path.name for path in paths], all(path.exists() for path in paths))
    ['omav_fly_errors.png', 'omav_fly_actuators.png'] True
    """
    directory.mkdir(parents=True, exist_ok=True)
    att = np.rad2deg(log.attitude_error())
    pos = log.position_error()
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for i, axis in enumerate("xyz"):
        axes[0].plot(log.t, att[:, i], label=f"body {axis}")
        axes[1].plot(log.t, 1000.0 * pos[:, i], label=f"inertial {axis}")
    axes[0].set_ylabel("attitude error (rotation vector) [deg]")
    axes[1].set_ylabel("position error [mm]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"Omav tracking errors, trajectory {title}")
    for ax in axes:
        ax.grid(True)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the curves
    fig.tight_layout()
    errors_path = directory / "omav_fly_errors.png"
    fig.savefig(errors_path, dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for arm in range(N_ARMS):
        upper = log.u_cmd[:, ACTUATORS["f"]][:, 2 * arm]  # f_iu, f_il of each arm in turn
        axes[0].plot(log.t, upper, label=f"arm {arm + 1}")  # arms 1-6, as the log's columns
        tilt = log.u_cmd[:, ACTUATORS["alpha"]][:, arm]
        axes[1].plot(log.t, np.rad2deg(tilt), label=f"arm {arm + 1}")
    axes[0].set_ylabel("upper-rotor thrust command [N]")
    axes[1].set_ylabel("tilt command [deg]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"Omav actuator commands, trajectory {title}")
    for ax in axes:
        ax.grid(True)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.tight_layout()
    actuators_path = directory / "omav_fly_actuators.png"
    fig.savefig(actuators_path, dpi=120)
    plt.close(fig)
    return [errors_path, actuators_path]


def plot_comparison(logs: dict[str, SimulationLog], path: Path) -> Path:
    """Overlay the tracking errors of several flights, one line per flight; return ``path``.

    Three rows of attitude error (body x, y, z, the rotation vector of ``R_D^T R``) and three
    of position error (inertial x, y, z), each flight in its colour, labelled by its key
    (e.g. its log file); a flight that diverged ends where it stopped.

    Examples
    --------
    >>> import tempfile
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> omav, pitch = OmavParams.reference(), trajectory("pitch")
    >>> logs = {"nominal": simulate(omav, pitch, duration_s=0.2),
    ...         "default": simulate(omav, pitch, plant="default", duration_s=0.2)}
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = plot_comparison(logs, Path(tmp) / "compare.png")
    ...     print(out.name, out.exists())
    compare.png True
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 2, sharex=True, figsize=(12, 7.5))
    for name, log in logs.items():
        att, pos = np.rad2deg(log.attitude_error()), 1000.0 * log.position_error()
        for i, axis in enumerate("xyz"):
            line = axes[i, 0].plot(log.t, att[:, i], lw=1.0, label=name)[0]
            axes[i, 1].plot(log.t, pos[:, i], lw=1.0, color=line.get_color(), label=name)
            axes[i, 0].set_ylabel(f"attitude error, body {axis} [deg]")
            axes[i, 1].set_ylabel(f"position error, {axis} [mm]")
    for ax in axes.ravel():
        ax.grid(True)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].set_title("attitude errors (rotation vector of R_D^T R)")
    axes[0, 1].set_title("position errors (inertial axes)")
    axes[0, 1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_monte_carlo(flights: list[dict], path: Path) -> Path:
    """Each flight's RMS attitude and position errors per axis, as points; return ``path``.

    ``flights`` are :func:`~omnispin.toolbox.omav.tracking_errors` of each draw (diverged
    flights left out, their count in the title); a bar marks each axis's mean.

    Examples
    --------
    >>> import tempfile
    >>> flights = [{"attitude_rms_deg": [1.0, 2.0, 3.0], "position_rms_m": [0.01] * 3,
    ...             "diverged": False}] * 3
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = plot_monte_carlo(flights, Path(tmp) / "mc.png")
    ...     print(out.name, out.exists())
    mc.png True
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    kept = [f for f in flights if not f["diverged"]]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    rng = np.random.default_rng(0)  # horizontal jitter of the points, for the eye only
    for ax, key, scale, unit in ((axes[0], "attitude_rms_deg", 1.0, "deg"),
                                 (axes[1], "position_rms_m", 1000.0, "mm")):  # fmt: skip
        values = scale * np.array([f[key] for f in kept], dtype=float).reshape(-1, 3)
        for i in range(3):
            x = i + rng.uniform(-0.15, 0.15, values.shape[0])
            ax.plot(x, values[:, i], "o", ms=3, alpha=0.6, color=f"C{i}")
            if values.size:
                ax.hlines(values[:, i].mean(), i - 0.3, i + 0.3, color="k", lw=2)
        ax.set_xticks(range(3), ["x", "y", "z"])
        ax.set_ylabel(f"RMS {key.split('_')[0]} error [{unit}]")
        ax.grid(True, axis="y")
    axes[0].set_xlabel("body axis")
    axes[1].set_xlabel("inertial axis")
    fig.suptitle(f"{len(flights)} flights, {len(flights) - len(kept)} diverged; bars: means")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_observer(observer: WrenchObserver, gust: CasadiBlock | None, directory: Path) -> Path:
    """Plot the wrench observer's external force and torque over a flight against the truth.

    The truth is the gust's force (:func:`~omnispin.toolbox.omav.observer.gust_force`, zero
    without one) and zero external torque; what the observer finds beyond it is actuation
    mismatch it has not been told of (its ``model``).

    Examples
    --------
    >>> import tempfile
    >>> from omnispin.toolbox.omav import OmavParams, WrenchObserver, simulate, trajectory
    >>> from omnispin.toolbox.omav.observer import wind_gust
    >>> omav, gust = OmavParams.reference(), wind_gust([3.0, 0.0, 0.0], duration_s=0.1)
    >>> observer = WrenchObserver(omav, 0.004)
    >>> log = simulate(omav, trajectory("pitch"), duration_s=0.1, compensator=observer,
    ...                disturbance=gust)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = plot_observer(observer, gust, Path(tmp))
    ...     print(path.name, path.exists())
    omav_fly_observer.png True
    """
    directory.mkdir(parents=True, exist_ok=True)
    estimates = np.asarray(observer.estimates).reshape(-1, 6)
    t = np.arange(estimates.shape[0]) * observer.dt
    truth = np.zeros((t.size, 3)) if gust is None or not t.size else gust_force(gust, t)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for i, axis in enumerate("xyz"):
        line = axes[0].plot(t, estimates[:, i], label=f"estimated, inertial {axis}")[0]
        axes[0].plot(t, truth[:, i], "--", color=line.get_color(), label=f"true, inertial {axis}")
        axes[1].plot(t, estimates[:, 3 + i], label=f"estimated, body {axis}")
    axes[1].axhline(0.0, color="k", lw=0.8, ls="--", label="true (none)")
    model = "with the learned mismatch model" if observer.model is not None else "without a model"
    axes[0].set_title(f"Wrench observer {model}: external wrench")
    axes[0].set_ylabel("external force [N]")
    axes[1].set_ylabel("external torque [N m]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.tight_layout()
    path = directory / "omav_fly_observer.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _plot_demand(ax: plt.Axes, demand: TrajectoryDemand) -> None:
    """The trajectory's demand over time, each quantity over its limit (1 is the limit)."""
    params = demand.params
    thrust = demand.u[:, ACTUATORS["f"]].max(axis=1) / params.thrust_max
    rate = np.abs(demand.tilt_rate).max(axis=1) / params.tilt_rate_max
    ax.plot(demand.t, thrust, label="largest rotor thrust / f_max")
    ax.plot(demand.t, rate, label="fastest tilt servo / its rate limit")
    ax.plot(demand.margin_t, 1.0 / demand.margin, "o-", ms=3,
            label="wrench / the envelope along it (1 / margin)")  # fmt: skip
    ax.axhline(1.0, color="k", lw=1.0, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("demand / limit")
    ax.set_ylim(0.0, 1.3 * max(1.0, float(np.nanmax([thrust.max(), rate.max()]))))
    ax.set_title(f"Trajectory {demand.name!r} flown exactly: feedforward wrench, pseudo-inverse "
                 "allocation (5.8)")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", ncol=3, fontsize="small")


def _is_level(q: np.ndarray) -> bool:
    """Whether the quaternion ``q`` is the level attitude (no rotation)."""
    return bool(np.allclose(q, [1.0, 0.0, 0.0, 0.0]))


def plot_analysis(
    analysis: OmavAnalysis, path: Path, demand: TrajectoryDemand | None = None
) -> Path:
    """The force envelope over the body directions and the torque available in hover.

    Left: the largest force with zero torque along each body direction (azimuth and
    elevation in the body frame) over the weight; where it is above 1 the vehicle hovers with
    that direction up, and the line at 1 bounds the attitudes it can hover at. The arms'
    azimuths are dotted; a star marks the body direction of the vertical at the analysed hover
    attitude (when it is not level). Right: the largest torque about each body axis, both
    signs, while hovering at the analysed attitude. With a :class:`TrajectoryDemand`, a third
    panel below: over the trajectory, the largest rotor thrust, the fastest tilt servo and the
    wrench, each over its limit.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from omnispin.toolbox.omav import OmavParams
    >>> from omnispin.toolbox.omav.analysis import analyze
    >>> analysis = analyze(OmavParams.reference(), resolution_deg=30.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = plot_analysis(analysis, Path(tmp) / "omav_analysis.png")
    ...     print(path.name, path.read_bytes()[1:4])
    omav_analysis.png b'PNG'
    """
    envelope = analysis.envelope
    ratio = envelope.thrust_to_weight
    if demand is None:
        fig, (ax1, ax2) = plt.subplots(
            1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [2.2, 1.0]}
        )
    else:
        fig = plt.figure(figsize=(12, 8.4))
        grid = fig.add_gridspec(2, 2, width_ratios=[2.2, 1.0], height_ratios=[1.15, 1.0])
        ax1, ax2 = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
        _plot_demand(fig.add_subplot(grid[1, :]), demand)
    mesh = ax1.pcolormesh(
        envelope.azimuth_deg, envelope.elevation_deg, ratio, shading="gouraud", cmap="viridis"
    )
    fig.colorbar(mesh, ax=ax1, label="largest force with zero torque / weight")
    if np.nanmin(ratio) < 1.0 < np.nanmax(ratio):
        lines = ax1.contour(envelope.azimuth_deg, envelope.elevation_deg, ratio, levels=[1.0],
                            colors="white", linewidths=1.5)  # fmt: skip
        ax1.clabel(lines, fmt={1.0: "hover limit"}, fontsize="small")
    weakest, direction = envelope.minimum
    ax1.plot(
        np.degrees(np.arctan2(direction[1], direction[0])) % 360.0,
        np.degrees(np.arcsin(np.clip(direction[2], -1.0, 1.0))),
        "rx", ms=9, mew=2, label=f"weakest: {weakest:.1f} N = {weakest / envelope.weight_N:.2f} mg",
    )  # fmt: skip
    up = np.asarray(analysis.hover.wrench_achieved[:3]) / envelope.weight_N  # R^T e_z
    if not _is_level(analysis.q_bar):
        ax1.plot(
            np.degrees(np.arctan2(up[1], up[0])) % 360.0,
            np.degrees(np.arcsin(np.clip(up[2], -1.0, 1.0))),
            "w*", ms=13, mec="k", label="the analysed hover's vertical",
        )  # fmt: skip
    for azimuth in np.degrees(ARM_AZIMUTHS):
        ax1.axvline(azimuth, color="white", lw=0.6, ls=":")
    ax1.set_xlim(0.0, 360.0)
    ax1.set_ylim(-90.0, 90.0)
    ax1.set_xticks(np.arange(0.0, 361.0, 60.0))
    ax1.set_yticks(np.arange(-90.0, 91.0, 30.0))
    ax1.set_xlabel("azimuth of the body direction [deg] (dotted: the arms)")
    ax1.set_ylabel("elevation of the body direction [deg]")
    ax1.set_title(f"Force envelope of {analysis.params.name} (weight {envelope.weight_N:.1f} N)")
    ax1.legend(loc="lower right", fontsize="small")

    axes = list(analysis.torque)
    x = np.arange(len(axes))
    for offset, sign, color in ((-0.2, "negative", "tab:orange"), (0.2, "positive", "tab:blue")):
        values = [analysis.torque[axis][sign].scale for axis in axes]
        ax2.bar(x + offset, values, width=0.4, color=color, label=f"{sign} about the axis")
    ax2.set_xticks(x, [f"body {axis}" for axis in axes])
    level = _is_level(analysis.q_bar)
    ax2.set_ylabel(f"largest torque in {'level ' if level else ''}hover [N m]")
    ax2.set_title("Torque available in hover" + ("" if level else "\nq = (" + ", ".join(
        f"{c:.3f}" for c in analysis.q_bar) + ")"))
    ax2.set_ylim(0.0, 1.3 * max(ax2.get_ylim()[1], 1e-9))
    ax2.grid(axis="y", alpha=0.3)
    ax2.legend(loc="upper left", fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
