"""Nominal geometric full-pose controller of the Omav (thesis Part B1 (5.4)-(5.7)).

The controller block itself is the CasADi Function
:func:`omnispin.symbolic.omav_loop.geometric_controller`; :class:`GeometricController` calls it
from Python and hands it to the compiled loop. :class:`Reference` and :class:`Estimate` are
the controller's inputs as NumPy values.

The controller computes the desired wrench ``W_des^B = (F_des^B, M_des^B)`` such that, if it
is produced exactly, the position error obeys (5.6) and the attitude error obeys (5.7): both
behave like damped second-order systems with a damping ratio and a natural frequency per axis.

Conventions: ``R`` maps body (B) coordinates to inertial (E) coordinates and ``R_D`` does the
same for the reference frame D. The attitude error (5.4) is
``e_R = 1/2 (R_D^T R - R^T R_D)^vee``: the thesis's ``R^DB`` is ``R_D^T R``, the matrix taking
B-coordinates to D-coordinates. This is the sign for which, to first order, ``e_omega`` of
(5.5) is the time derivative of ``e_R``, as the thesis states (with the opposite sign (5.7)
would be unstable). ``e_omega = omega_BD^B = omega - R^T R_D omega_D``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omnispin.symbolic.omav_loop import (
    CONTROLLER_PARAMETERS,
    CONTROLLER_STATE,
    ESTIMATE,
    GAINS,
    REFERENCE,
    geometric_controller,
)
from omnispin.toolbox.loop import BlockRunner, CasadiBlock
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.params import ParameterError
from scipy.spatial.transform import Rotation

__all__ = [
    "ControllerGains",
    "Estimate",
    "GeometricController",
    "Reference",
    "attitude_error",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "rate_error",
]


def vee(m: np.ndarray) -> np.ndarray:
    """The vector ``a`` of a skew-symmetric matrix ``[a x]`` (the ``vee`` map of (5.4))."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body to inertial) of the unit quaternion ``(w, x, y, z)``.

    Examples
    --------
    A random unit quaternion gives a rotation (orthonormal, determinant 1), the same as the
    symbolic layer's :func:`~omnispin.symbolic.rotations.quaternion_to_rotation`, and ``-q``
    the same rotation:

    >>> import numpy as np
    >>> from omnispin.symbolic.rotations import quaternion_to_rotation
    >>> q = np.random.default_rng(0).standard_normal(4)
    >>> q /= np.linalg.norm(q)
    >>> R = quaternion_to_matrix(q)
    >>> bool(np.allclose(R.T @ R, np.eye(3))), round(float(np.linalg.det(R)), 12)
    (True, 1.0)
    >>> bool(np.allclose(R, np.asarray(quaternion_to_rotation(q))))
    True
    >>> bool(np.allclose(quaternion_to_matrix(-q), R))
    True
    """
    return Rotation.from_quat(np.r_[q[1:4], q[0]]).as_matrix()


def matrix_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix.

    Examples
    --------
    A 270-degree turn about z is the -90-degree one; :func:`quaternion_to_matrix` returns the
    matrix:

    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> rot = Rotation.from_rotvec([0.0, 0.0, 1.5 * np.pi]).as_matrix()
    >>> q = matrix_to_quaternion(rot)
    >>> (q.round(4) + 0.0).tolist()
    [0.7071, 0.0, 0.0, -0.7071]
    >>> bool(np.allclose(quaternion_to_matrix(q), rot))
    True
    """
    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0.0 else -q


def attitude_error(rot: np.ndarray, rot_ref: np.ndarray) -> np.ndarray:
    """Attitude error ``e_R = 1/2 (R_D^T R - R^T R_D)^vee`` of (5.4), in B.

    Examples
    --------
    A body turned by 0.3 rad about its x axis from the reference has the error
    ``sin(0.3) e_x``; on the reference it is zero:

    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> rot_ref = Rotation.from_euler("z", 0.5).as_matrix()
    >>> rot = rot_ref @ Rotation.from_rotvec([0.3, 0.0, 0.0]).as_matrix()
    >>> bool(np.allclose(attitude_error(rot, rot_ref), [np.sin(0.3), 0.0, 0.0]))
    True
    >>> attitude_error(rot_ref, rot_ref).tolist()
    [0.0, 0.0, 0.0]
    """
    err = rot_ref.T @ rot
    return 0.5 * vee(err - err.T)


def rate_error(
    rot: np.ndarray, omega: np.ndarray, rot_ref: np.ndarray, omega_ref: np.ndarray
) -> np.ndarray:
    """Rate error ``e_omega = omega_BD^B = omega - R^T R_D omega_D`` of (5.5), in B.

    Examples
    --------
    A body turning with the reference frame, its rate ``omega_D`` expressed in B, has no rate
    error, whatever its attitude:

    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> rot_ref = Rotation.from_euler("z", 0.5).as_matrix()
    >>> rot = rot_ref @ Rotation.from_rotvec([0.3, 0.0, 0.0]).as_matrix()
    >>> omega_ref = np.array([0.1, -0.2, 0.4])
    >>> omega = rot.T @ rot_ref @ omega_ref
    >>> bool(np.allclose(rate_error(rot, omega, rot_ref, omega_ref), 0.0))
    True
    >>> rate_error(rot, omega + [0.0, 0.0, 0.1], rot_ref, omega_ref).round(9).tolist()
    [0.0, 0.0, 0.1]
    """
    return omega - rot.T @ rot_ref @ omega_ref


@dataclass(frozen=True)
class Reference:
    """One sample of a full-pose reference trajectory (layout :data:`REFERENCE`).

    The controller (5.4)-(5.7) tracks it: ``e_p = p - p_des`` in (5.6), ``R_D`` in (5.4) and
    ``omega_D`` in (5.5).

    Attributes
    ----------
    position
        ``p_des^E`` [m].
    velocity
        ``p_des_dot^E`` [m/s].
    acceleration
        ``p_des_ddot^E`` [m/s^2].
    rotation
        ``R_D``, reference frame D to E.
    omega
        ``omega_DE^D`` [rad/s].
    omega_dot
        Time derivative of ``omega_DE^D`` [rad/s^2].

    Examples
    --------
    A sample of a trajectory, as the vector the controller block takes and back:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import trajectory
    >>> ref = trajectory("pitch").sample(3.0)
    >>> vector = ref.vector()
    >>> vector.shape
    (24,)
    >>> back = Reference.from_vector(vector)
    >>> bool(np.array_equal(back.rotation, ref.rotation) and np.array_equal(back.vector(), vector))
    True
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray

    def vector(self) -> np.ndarray:
        """The sample as a vector in the layout :data:`REFERENCE`."""
        return REFERENCE.pack(
            p=self.position, v=self.velocity, a=self.acceleration,
            R=self.rotation.ravel(order="F"), omega=self.omega, omega_dot=self.omega_dot,
        )  # fmt: skip

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> Reference:
        """The sample of a vector in the layout :data:`REFERENCE`."""
        r = REFERENCE.split(np.asarray(vector, dtype=float).ravel())
        rotation = r["R"].reshape(3, 3, order="F")
        return cls(r["p"], r["v"], r["a"], rotation, r["omega"], r["omega_dot"])


@dataclass(frozen=True)
class Estimate:
    """The state estimate a controller sees (layout :data:`ESTIMATE`).

    The errors of (5.4)-(5.6) are taken between it and a :class:`Reference`.

    Attributes
    ----------
    position
        ``p^E`` [m].
    velocity
        ``p_dot^E`` [m/s].
    rotation
        ``R``, body to inertial.
    omega
        Measured body rates ``omega_BE^B`` [rad/s].

    Examples
    --------
    >>> import numpy as np
    >>> estimate = Estimate(np.zeros(3), np.zeros(3), np.eye(3), np.array([0.1, 0.2, 0.3]))
    >>> vector = estimate.vector()
    >>> vector.shape
    (18,)
    >>> back = Estimate.from_vector(vector)
    >>> back.omega.tolist(), bool(np.array_equal(back.rotation, np.eye(3)))
    ([0.1, 0.2, 0.3], True)
    """

    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    omega: np.ndarray

    def vector(self) -> np.ndarray:
        """The estimate as a vector in the layout :data:`ESTIMATE`."""
        return ESTIMATE.pack(
            p=self.position, v=self.velocity, R=self.rotation.ravel(order="F"), omega=self.omega
        )

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> Estimate:
        """The estimate of a vector in the layout :data:`ESTIMATE`."""
        e = ESTIMATE.split(np.asarray(vector, dtype=float).ravel())
        return cls(e["p"], e["v"], e["R"].reshape(3, 3, order="F"), e["omega"])


@dataclass(frozen=True)
class ControllerGains:
    """Gains of (5.6)-(5.7); the defaults are the thesis's (Part B1 section 6.2).

    Attributes
    ----------
    position_damping
        ``zeta_p`` of (5.6).
    position_frequency_rad_s
        ``omega_n,p`` of (5.6) [rad/s].
    attitude_damping
        ``zeta_a`` of (5.7) per body axis: the thesis's (1.3, 3.5) for roll and pitch and
        (0.74, 3.5) for yaw give 1.3, 1.3, 0.74.
    attitude_frequency_rad_s
        ``omega_n,a`` of (5.7) per body axis [rad/s].
    attitude_integral_gain
        ``k_I`` of the attitude integral term ``-omega_n,a^2 k_I int(e_R) dt`` [1/s] (the
        integral term of Part B1 section 6.2).
    position_integral_gain
        ``k_I`` of the position integral term ``-omega_n,p^2 k_I int(e_p) dt`` [1/s].
    integral_limit
        Anti-windup bound on each component of the integrated errors [rad s] or [m s].

    Raises
    ------
    ValueError
        If a damping ratio or natural frequency is not finite and > 0, an integral gain is
        negative or ``integral_limit`` is not > 0.

    Examples
    --------
    The thesis's gains, in the layout of the controller block:

    >>> from omnispin.symbolic.omav_loop import GAINS
    >>> gains = ControllerGains()
    >>> GAINS.split(gains.vector())["zeta_a"].tolist()
    [1.3, 1.3, 0.74]
    >>> ControllerGains(attitude_damping=(1.3, 1.3, -0.74))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: attitude_damping: must be finite and > 0
    """

    position_damping: float = 0.707
    position_frequency_rad_s: float = 3.5
    attitude_damping: tuple[float, float, float] = (1.3, 1.3, 0.74)
    attitude_frequency_rad_s: tuple[float, float, float] = (3.5, 3.5, 3.5)
    attitude_integral_gain: float = 0.3
    position_integral_gain: float = 0.0
    integral_limit: float = 0.5

    def __post_init__(self) -> None:
        positive = ("position_damping", "position_frequency_rad_s", "attitude_damping",
                    "attitude_frequency_rad_s", "integral_limit")  # fmt: skip
        for name in positive:
            if not all(np.isfinite(v) and v > 0.0 for v in np.ravel(getattr(self, name))):
                raise ParameterError(name, "must be finite and > 0")
        for name in ("attitude_integral_gain", "position_integral_gain"):
            if not getattr(self, name) >= 0.0:
                raise ParameterError(name, "must be >= 0")

    def vector(self) -> np.ndarray:
        """The gains in the layout :data:`GAINS` of the controller block."""
        return GAINS.pack(
            zeta_p=self.position_damping,
            omega_p=self.position_frequency_rad_s,
            zeta_a=self.attitude_damping,
            omega_a=self.attitude_frequency_rad_s,
            k_i_attitude=self.attitude_integral_gain,
            k_i_position=self.position_integral_gain,
            integral_limit=self.integral_limit,
        )


class GeometricController:
    """The nominal full-pose controller (5.4)-(5.7); outputs the desired wrench ``W_des^B``.

    See :func:`omnispin.symbolic.omav_loop.geometric_controller` for the law. The integrals of
    the position and attitude errors are the block's state; :meth:`reset` zeroes them.

    Parameters
    ----------
    params
        The vehicle (mass, inertia, gravity of the law).
    gains
        The gains of (5.6)-(5.7); the thesis's by default.

    Examples
    --------
    On the reference, the controller outputs the feedforward wrench:

    >>> from omnispin.toolbox.omav import GeometricController, OmavParams, trajectory
    >>> omav = OmavParams.reference()
    >>> ref = trajectory("pitch").sample(0.0)
    >>> estimate = Estimate(ref.position, ref.velocity, ref.rotation, ref.omega)
    >>> GeometricController(omav)(ref, estimate, 0.004).round(4).tolist()
    [0.0, 0.0, 39.24, 0.0, 0.0, 0.0]
    """

    def __init__(self, params: OmavParams, gains: ControllerGains | None = None) -> None:
        self.params = params
        self.gains = gains or ControllerGains()
        self._runners: dict[float, BlockRunner] = {}
        self.reset()

    def casadi_block(self, dt: float) -> CasadiBlock:
        """The controller as a CasADi block for a control period of ``dt`` seconds."""
        params = CONTROLLER_PARAMETERS.pack(
            vehicle=self.params.vector(), gains=self.gains.vector(), dt=dt
        )
        return CasadiBlock(geometric_controller(), np.zeros(CONTROLLER_STATE.size), params)

    def reset(self) -> None:
        """Zero the integrators."""
        self.state = np.zeros(CONTROLLER_STATE.size)

    @property
    def position_integral(self) -> np.ndarray:
        """Integrated position error [m s]."""
        return self.state[CONTROLLER_STATE["position_integral"]]

    @property
    def attitude_integral(self) -> np.ndarray:
        """Integrated attitude error [rad s]."""
        return self.state[CONTROLLER_STATE["attitude_integral"]]

    def __call__(self, reference: Reference, estimate: Estimate, dt: float) -> np.ndarray:
        """Desired wrench ``W_des^B`` (force [N], torque [N m]) for the estimated state.

        Parameters
        ----------
        reference
            Reference sample (position, attitude and their derivatives): a :class:`Reference`
            or its vector (layout :data:`~omnispin.symbolic.omav_loop.REFERENCE`).
        estimate
            Estimated position, velocity, attitude and measured body rates: an
            :class:`Estimate` or its vector (layout :data:`~omnispin.symbolic.omav_loop.ESTIMATE`).
        dt
            Controller period [s], used by the integrators.
        """
        runner = self._runners.get(dt)
        if runner is None:
            runner = self._runners[dt] = BlockRunner(self.casadi_block(dt))
        runner.state = self.state
        (wrench,) = runner(reference.vector() if isinstance(reference, Reference) else reference,
                           estimate.vector() if isinstance(estimate, Estimate) else estimate)
        self.state = runner.state
        return wrench

