"""The wrench a real vehicle measures: from its IMU, as training data for the mismatch model.

The thesis obtains ``M_meas`` from an IMU (Part B1 section 6.1). Here, from a flight's log:

* ``M_meas = I omega_dot + omega x I omega`` (Euler's equation in B), with ``omega_dot`` the
  difference of the smoothed gyro over each control period;
* ``F_meas = m f`` with ``f`` the smoothed accelerometer (specific force, body frame).

Raw gyro differences at 250 Hz with 0.005 rad/s gyro noise add ``I sqrt(2) 0.005 / 0.004``,
about 0.2 N m, of noise to ``M_meas``: more than the mismatch itself. The gyro and the
accelerometer are therefore smoothed with a zero-phase Savitzky-Golay filter (SciPy's
``savgol_filter``: a local polynomial fit, no delay, which offline training data allows).

**Alignment.** The command ``W_cmd[k]`` acts over the control period ``[t_k, t_k+1)``. The
smoothed gyro difference ``(omega[k+1] - omega[k]) / T`` is the mean angular acceleration over
that period, and the accelerometer sample at ``t_k+1`` reads the specific force at its end;
both are paired with ``W_cmd[k]``. The last sample has no successor and is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omnispin.symbolic.omav import WRENCH
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import SimulationLog
from scipy.signal import savgol_filter

__all__ = ["MeasuredWrench", "measured_wrench"]


@dataclass(frozen=True)
class MeasuredWrench:
    """Wrenches of each control period of a flight, aligned (see the module docstring).

    Examples
    --------
    Two control periods in hover whose IMU finds 0.2 N m more yaw torque than commanded:

    >>> import numpy as np
    >>> cmd = np.tile([0.0, 0.0, 39.24, 0.0, 0.0, 0.0], (2, 1))
    >>> meas = cmd + [0.0, 0.0, 0.0, 0.0, 0.0, 0.2]
    >>> wrench = MeasuredWrench(t=np.array([0.0, 0.004]), wrench_cmd=cmd, wrench_meas=meas,
    ...                         wrench_true=meas)
    >>> (wrench.residual().round(12) + 0.0).tolist()
    [[0.0, 0.0, 0.0, 0.0, 0.0, 0.2], [0.0, 0.0, 0.0, 0.0, 0.0, 0.2]]
    """

    t: np.ndarray  #: start of each control period [s], (N,)
    wrench_cmd: np.ndarray  #: W_cmd^B, (N, 6)
    wrench_meas: np.ndarray  #: W_meas^B from the IMU, (N, 6)
    wrench_true: np.ndarray  #: the plant's wrench over the period (simulation only), (N, 6)

    def residual(self) -> np.ndarray:
        """Training targets ``W_meas - W_cmd`` of (5.10)-(5.11), (N, 6)."""
        return self.wrench_meas - self.wrench_cmd


def measured_wrench(
    log: SimulationLog, params: OmavParams, *, window_s: float = 0.1, order: int = 3
) -> MeasuredWrench:
    """The measured wrench of each control period of ``log``.

    Parameters
    ----------
    log
        A flight's log (measured body rates and specific forces at the controller rate).
    params
        The vehicle (mass and inertia of the Euler equation).
    window_s, order
        Length [s] and polynomial order of the Savitzky-Golay smoothing.

    Raises
    ------
    ValueError
        If the log is shorter than the smoothing window.

    Examples
    --------
    Half a second of the pitching trajectory on the default mismatched plant: the torque
    from the noisy gyro is within a few hundredths of a newton metre of the plant's, well
    below the mismatch it measures (about 0.2, 0.1, 0.5 N m, the signature of Table 5.1):

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import WRENCH
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> omav = OmavParams.reference()
    >>> log = simulate(omav, trajectory("pitch"), plant="default", duration_s=0.5)
    >>> wrench = measured_wrench(log, omav)
    >>> log.t.size, wrench.t.size  # the last sample has no successor
    (125, 124)
    >>> M = WRENCH["M"]
    >>> error = np.abs(wrench.wrench_meas - wrench.wrench_true)[:, M].mean(axis=0)
    >>> mismatch = np.abs(wrench.wrench_true - wrench.wrench_cmd)[:, M].mean(axis=0)
    >>> bool(np.all(error < 0.03)), mismatch.round(1).tolist()
    (True, [0.2, 0.1, 0.5])
    >>> measured_wrench(simulate(omav, trajectory("pitch"), duration_s=0.05), omav)
    Traceback (most recent call last):
    ...
    ValueError: the log has 12 samples, fewer than the window 25 + 1
    """
    dt = float(np.median(np.diff(log.t)))
    window = int(round(window_s / dt)) | 1  # odd
    if log.t.size < window + 1:
        raise ValueError(f"the log has {log.t.size} samples, fewer than the window {window} + 1")
    if not order < window:
        raise ValueError("the smoothing order must be below the window length")
    omega = savgol_filter(log.omega_meas, window, order, axis=0)
    accel = savgol_filter(log.accel_meas, window, order, axis=0)
    omega_dot = np.diff(omega, axis=0) / dt
    omega_mid = 0.5 * (omega[1:] + omega[:-1])
    inertia = params.inertia
    torque = omega_dot @ inertia.T + np.cross(omega_mid, omega_mid @ inertia.T)
    force = params.mass * accel[1:]
    wrench_meas = np.empty((log.t.size - 1, 6))
    wrench_meas[:, WRENCH["F"]] = force
    wrench_meas[:, WRENCH["M"]] = torque
    return MeasuredWrench(
        t=log.t[:-1],
        wrench_cmd=log.wrench_cmd[:-1],
        wrench_meas=wrench_meas,
        wrench_true=log.wrench_true[:-1],
    )
