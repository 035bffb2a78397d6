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

A real vehicle's flight comes as a file (:func:`read_measured_wrench`): a CSV flight log with
the time, the wrench commands and the IMU's samples at the control rate, the columns of
:data:`IMU_LOG_COLUMNS` (the simulator's flight logs have them, and more).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import WRENCH
from omnispin.toolbox.flight_log import numbers, read_columns
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import LOG_COLUMNS, SimulationLog
from scipy.signal import savgol_filter

__all__ = [
    "IMU_LOG_COLUMNS",
    "MeasuredWrench",
    "imu_wrench",
    "measured_wrench",
    "read_measured_wrench",
    "resample_uniform",
]

#: The columns a flight log needs for the measured wrench: the time, the wrench command and
#: the IMU's body rates and specific force (names of :data:`~omnispin.toolbox.omav.
#: simulation.LOG_COLUMNS`).
IMU_LOG_COLUMNS: tuple[str, ...] = (
    "t_s", *LOG_COLUMNS["wrench_cmd"], *LOG_COLUMNS["omega_meas"], *LOG_COLUMNS["accel_meas"],
)
#: Largest deviation of a logged sample period from the median one (a fraction of it): the
#: smoothing and the differences assume a uniform rate.
PERIOD_TOLERANCE = 0.01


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
    wrench_true: np.ndarray | None  #: the plant's wrench over the period (simulation), (N, 6)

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
    measured = imu_wrench(log.t, log.wrench_cmd, log.omega_meas, log.accel_meas, params,
                          window_s=window_s, order=order)  # fmt: skip
    return MeasuredWrench(t=measured.t, wrench_cmd=measured.wrench_cmd,
                          wrench_meas=measured.wrench_meas, wrench_true=log.wrench_true[:-1])


def imu_wrench(
    t: ArrayLike, wrench_cmd: ArrayLike, omega_meas: ArrayLike, accel_meas: ArrayLike,
    params: OmavParams, *, window_s: float = 0.1, order: int = 3,
) -> MeasuredWrench:
    """The measured wrench of each control period from a flight's IMU samples.

    What :func:`measured_wrench` does with a log, on arrays: ``t`` (N,) at the control rate,
    ``wrench_cmd`` (N, 6), ``omega_meas`` and ``accel_meas`` (N, 3); ``wrench_true`` is
    ``None``.

    Raises
    ------
    ValueError
        If the flight is shorter than the smoothing window or the order not below it.
    """
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t)))
    window = int(round(window_s / dt)) | 1  # odd
    if t.size < window + 1:
        raise ValueError(f"the log has {t.size} samples, fewer than the window {window} + 1")
    if not order < window:
        raise ValueError("the smoothing order must be below the window length")
    omega = savgol_filter(np.asarray(omega_meas, dtype=float), window, order, axis=0)
    accel = savgol_filter(np.asarray(accel_meas, dtype=float), window, order, axis=0)
    omega_dot = np.diff(omega, axis=0) / dt
    omega_mid = 0.5 * (omega[1:] + omega[:-1])
    inertia = params.inertia
    torque = omega_dot @ inertia.T + np.cross(omega_mid, omega_mid @ inertia.T)
    force = params.mass * accel[1:]
    wrench_meas = np.empty((t.size - 1, 6))
    wrench_meas[:, WRENCH["F"]] = force
    wrench_meas[:, WRENCH["M"]] = torque
    return MeasuredWrench(t=t[:-1], wrench_cmd=np.asarray(wrench_cmd, dtype=float)[:-1],
                          wrench_meas=wrench_meas, wrench_true=None)  # fmt: skip


def resample_uniform(
    t: np.ndarray, signals: dict[str, np.ndarray], *, held: tuple[str, ...] = ()
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Signals sampled at increasing times ``t``, on the uniform grid of the median period.

    The grid starts at ``t[0]`` and ends at or before ``t[-1]``; a signal named in ``held`` is
    held from each sample's time (zero-order hold: a command in force until the next), every
    other is interpolated linearly (``numpy.interp``, per column).

    Examples
    --------
    A clock running 10 % slow between two rows; the command held, the gyro interpolated:

    >>> t = np.array([0.0, 0.004, 0.0084, 0.012, 0.016])
    >>> grid, out = resample_uniform(t, {"cmd": np.arange(5.0)[:, None],
    ...                                  "gyro": 10 * t[:, None]}, held=("cmd",))
    >>> grid.round(4).tolist(), out["cmd"].ravel().tolist()
    ([0.0, 0.004, 0.008, 0.012, 0.016], [0.0, 1.0, 1.0, 3.0, 4.0])
    >>> out["gyro"].ravel().round(6).tolist()
    [0.0, 0.04, 0.08, 0.12, 0.16]
    """
    period = float(np.median(np.diff(t)))
    grid = t[0] + period * np.arange(int(np.floor((t[-1] - t[0]) / period + 1e-9)) + 1)
    out = {}
    for name, values in signals.items():
        if name in held:
            index = np.searchsorted(t, grid + 1e-9 * period, side="right") - 1
            out[name] = values[np.clip(index, 0, t.size - 1)]
        else:
            out[name] = np.column_stack([np.interp(grid, t, column) for column in values.T])
    return grid, out


def read_measured_wrench(
    path: str | Path, params: OmavParams, *, window_s: float = 0.1, order: int = 3,
    resample: bool = False,
) -> MeasuredWrench:
    """The measured wrench of a flight log file: a real vehicle's flight, or the simulator's.

    The file is a CSV with a header naming at least :data:`IMU_LOG_COLUMNS` (in any order,
    further columns ignored, ``#`` lines skipped): ``t_s``; ``wrench_cmd_F_x_N`` ...
    ``wrench_cmd_M_z_N_m``, the body wrench the allocation was given; ``omega_meas_x_rad_s``
    ..., the gyro; ``accel_meas_x_m_s2`` ..., the accelerometer's specific force in B; a row
    per control period, sampled uniformly (each period within 1 % of the median). An Omav
    flight log of :meth:`~omnispin.toolbox.omav.SimulationLog.write_csv` is such a file, and
    then gives what :func:`measured_wrench` gives for the log, without ``wrench_true``.

    With ``resample`` a log whose clock jitters is first put on the uniform grid of its
    median period (:func:`resample_uniform`): the IMU's samples interpolated linearly, each
    command held from its row's time (what the vehicle flew), instead of being refused.

    Raises
    ------
    ParameterError
        Naming the file, and the column or the constraint it violates.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, simulate, trajectory
    >>> omav = OmavParams.reference()
    >>> log = simulate(omav, trajectory("pitch"), plant="default", duration_s=0.5)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     from_file = read_measured_wrench(log.write_csv(f"{folder}/flight.csv"), omav)
    >>> bool(np.array_equal(from_file.wrench_meas, measured_wrench(log, omav).wrench_meas))
    True
    """
    columns, _ = read_columns(path, require_facts=False, required=IMU_LOG_COLUMNS)
    for name in IMU_LOG_COLUMNS:
        columns[name] = numbers(columns, name, path)
        bad = np.flatnonzero(~np.isfinite(columns[name]))
        if bad.size:
            raise ParameterError(f"{path}: row {bad[0] + 1}", f"column {name} must be finite")
    t = columns["t_s"]
    periods = np.diff(t)
    if t.size < 2 or not np.all(periods > 0.0):
        raise ParameterError(f"{path}: t_s", "must increase from row to row (two rows or more)")
    median = float(np.median(periods))
    worst = int(np.argmax(np.abs(periods - median)))
    stack = {name: np.column_stack([columns[c] for c in LOG_COLUMNS[name]])
             for name in ("wrench_cmd", "omega_meas", "accel_meas")}  # fmt: skip
    if resample:
        t, stack = resample_uniform(t, stack, held=("wrench_cmd",))
    elif abs(periods[worst] - median) > PERIOD_TOLERANCE * median:
        raise ParameterError(f"{path}: t_s", f"must be sampled uniformly: period "
                             f"{periods[worst]:g} s after row {worst + 1}, the median "
                             f"{median:g} s (resample it: --resample)")  # fmt: skip
    try:
        return imu_wrench(t, stack["wrench_cmd"], stack["omega_meas"], stack["accel_meas"],
                          params, window_s=window_s, order=order)  # fmt: skip
    except ValueError as exc:
        raise ParameterError(str(path), str(exc)) from None
