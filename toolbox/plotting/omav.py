"""Figures of an Omav flight: tracking errors and actuator commands."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omnispin.symbolic.omav import ACTUATORS, N_ARMS  # noqa: E402
from omnispin.toolbox.omav.simulation import SimulationLog  # noqa: E402

__all__ = ["plot_flight"]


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
        axes[0].plot(log.t, upper, label=f"arm {arm}")
        tilt = log.u_cmd[:, ACTUATORS["alpha"]][:, arm]
        axes[1].plot(log.t, np.rad2deg(tilt), label=f"arm {arm}")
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
