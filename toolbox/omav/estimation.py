"""State estimation of the Omav: motion capture fused with the IMU.

The estimator block is the CasADi Function
:func:`omnispin.symbolic.omav_loop.mocap_imu_estimator` (a fixed-gain alpha-beta filter on
the motion-capture position, the motion-capture attitude, dead reckoning with the IMU between
samples); :class:`MocapImuEstimator` calls it from Python and hands it to the compiled loop.
:class:`Measurement` is an estimator's input: what the sensors delivered at one control step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omnispin.symbolic.omav_loop import (
    ESTIMATOR_PARAMETERS,
    ESTIMATOR_STATE,
    MEASUREMENT,
    mocap_imu_estimator,
)
from omnispin.toolbox.loop import BlockRunner, CasadiBlock
from omnispin.toolbox.omav.control import Estimate
from omnispin.toolbox.omav.params import OmavParams

__all__ = ["Measurement", "MocapImuEstimator"]


@dataclass(frozen=True)
class Measurement:
    """The sensor data of one control step (layout :data:`MEASUREMENT`).

    Attributes
    ----------
    gyro
        Measured body rates ``omega_BE^B`` of (5.1) [rad/s].
    accel
        Measured specific force, body frame [m/s^2].
    mocap_position
        Latest motion-capture position [m].
    mocap_rotation
        Latest motion-capture attitude (body to inertial).
    mocap_new
        Whether that sample arrived since the previous control step.
    t
        Time of the control step [s].

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.omav_loop import MEASUREMENT
    >>> hover = Measurement(
    ...     gyro=np.zeros(3), accel=np.array([0.0, 0.0, 9.81]), mocap_position=np.ones(3),
    ...     mocap_rotation=np.eye(3), mocap_new=True, t=0.0,
    ... )
    >>> vector = hover.vector()
    >>> vector.shape, MEASUREMENT.split(vector)["mocap_new"].tolist()
    ((19,), [1.0])
    """

    gyro: np.ndarray
    accel: np.ndarray
    mocap_position: np.ndarray
    mocap_rotation: np.ndarray
    mocap_new: bool
    t: float

    def vector(self) -> np.ndarray:
        """The measurement as a vector in the layout :data:`MEASUREMENT`."""
        return MEASUREMENT.pack(
            gyro=self.gyro, accel=self.accel, mocap_p=self.mocap_position,
            mocap_R=self.mocap_rotation.ravel(order="F"), mocap_new=float(self.mocap_new),
        )  # fmt: skip


class MocapImuEstimator:
    """The default estimator: motion-capture pose, IMU dead reckoning, alpha-beta filter.

    It estimates the state ``x = (p_dot^E, omega_BE^B)`` of (5.1) with the pose that the
    controller (5.4)-(5.7) needs. The thesis gives only the motion capture's 100 Hz pose
    (Part B1 section 6), not the estimator; this one is a choice of the toolbox.

    Parameters
    ----------
    params
        The vehicle (for gravity).
    initial
        The estimate at the start of a flight (the simulator passes the true initial pose).
    dt, dt_mocap
        Control period and motion-capture period [s].
    alpha, beta
        Position and velocity correction gains of the alpha-beta filter.

    Examples
    --------
    Starting at rest, the filter finds the velocity of a vehicle the motion capture sees
    gliding at constant velocity (the IMU measuring gravity alone):

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> from omnispin.toolbox.omav.control import Estimate
    >>> omav = OmavParams.reference()
    >>> rest = Estimate(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    >>> estimator = MocapImuEstimator(omav, rest, dt=0.01, dt_mocap=0.01)
    >>> v, gravity = np.array([0.5, 0.0, -0.2]), np.array([0.0, 0.0, omav.gravity])
    >>> for k in range(200):
    ...     sample = Measurement(np.zeros(3), gravity, v * 0.01 * k, np.eye(3), True, 0.01 * k)
    ...     estimate = estimator(sample)
    >>> (estimate.velocity.round(3) + 0.0).tolist()
    [0.5, 0.0, -0.2]
    >>> bool(np.allclose(estimate.position, sample.mocap_position))
    True
    >>> estimator.reset()  # back to the initial estimate
    >>> estimator(Measurement(np.zeros(3), gravity, np.zeros(3), np.eye(3), True, 0.0)).velocity
    array([0., 0., 0.])
    """

    def __init__(
        self,
        params: OmavParams,
        initial: Estimate,
        *,
        dt: float,
        dt_mocap: float,
        alpha: float = 0.4,
        beta: float = 0.1,
    ) -> None:
        self.params = params
        self.initial = initial
        self.gains = ESTIMATOR_PARAMETERS.pack(
            alpha=alpha, beta=beta, dt=dt, dt_mocap=dt_mocap, gravity=params.gravity
        )
        self._runner = BlockRunner(self.casadi_block())

    def casadi_block(self) -> CasadiBlock:
        """The estimator as a CasADi block, starting from :attr:`initial`."""
        state0 = ESTIMATOR_STATE.pack(
            p=self.initial.position, v=self.initial.velocity,
            R=self.initial.rotation.ravel(order="F"),
        )  # fmt: skip
        return CasadiBlock(mocap_imu_estimator(), state0, self.gains)

    def reset(self) -> None:
        """Return to the initial estimate."""
        self._runner.reset()

    def __call__(self, measurement: Measurement) -> Estimate:
        """The estimate at this control step; the pose is then predicted to the next one."""
        (estimate,) = self._runner(measurement.vector())
        return Estimate.from_vector(estimate)
