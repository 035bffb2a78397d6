"""Parameters of aerial sliding (thesis Part C): vehicle, end effector, actuators, contact, task.

The shipped file is ``omnispin/toolbox/data/omav_sliding.toml``; every value the thesis does
not give is a documented choice there and in ``docs/sliding.md``. The vehicle is the Omav of
:mod:`omnispin.symbolic.omav` (one rigid body (7.1)) at Part C's 4.5 kg:
:meth:`SlidingParams.omav` returns its :class:`~omnispin.toolbox.omav.OmavParams`.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from typing import Any, ClassVar, Self

import numpy as np
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.params import (
    ParameterError,
    ParameterTable,
    inertia_matrix,
    nonnegative,
    positive,
    spec_field,
    table,
    vector,
    vector3,
)

__all__ = ["SlidingParams"]


def _pair(value: Any, path: str) -> np.ndarray:
    """Two finite numbers ``[low, high]`` with ``0 < low < high``."""
    out = vector(value, path, 2)
    if not 0.0 < out[0] < out[1]:
        raise ParameterError(path, "must be [low, high] with 0 < low < high")
    return out


def _triple_positive(value: Any, path: str) -> np.ndarray:
    out = vector(value, path, 3)
    if not np.all(out > 0.0):
        raise ParameterError(path, "must be three numbers > 0")
    return out


def _fraction(value: Any, path: str) -> float:
    out = nonnegative(value, path)
    if out >= 1.0:
        raise ParameterError(path, "must be in [0, 1)")
    return out


@dataclass(frozen=True, eq=False, kw_only=True)
class SlidingParams(ParameterTable):
    """Validated parameters of the sliding simulation and controller (SI units).

    Examples
    --------
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sp = SlidingParams.reference()
    >>> sp.mass, sp.penetration
    (4.5, 0.07)
    >>> sp.replace(control_period=-1.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: task.control_period_s: must be > 0 (got -1)
    """

    REFERENCE_FILE: ClassVar[str] = "omav_sliding.toml"
    #: Length of the actuator delay line in control periods.
    MAX_DELAY_STEPS: ClassVar[int] = 16

    # [vehicle] -- the rigid body (7.1)
    mass: float = spec_field("vehicle", "kg", positive)  #: m (Part C: 4.5 kg)
    inertia: np.ndarray = spec_field("vehicle", "kg_m2", inertia_matrix)  #: I_B^B
    # [end_effector] -- Fig. 7.2, in the body frame from the geometric centre
    r_com: np.ndarray = spec_field("end_effector", "m", vector3)  #: centre of mass
    r_end: np.ndarray = spec_field("end_effector", "m", vector3)  #: tip of the pole
    # [actuators] -- one saturated, delayed wrench (section 3.4)
    force_limit: np.ndarray = spec_field("actuators", "N", _triple_positive)
    force_z_min: float = spec_field("actuators", "N", nonnegative)  #: lower bound of F_z^B
    torque_limit: np.ndarray = spec_field("actuators", "N_m", _triple_positive)
    delay: float = spec_field("actuators", "s", nonnegative)
    # [contact]
    contact_stiffness: float = spec_field("contact", "N_m", positive)
    contact_damping: float = spec_field("contact", "N_s_m2", nonnegative)
    stick_speed: float = spec_field("contact", "m_s", positive)  #: v_eps_min
    stick_safety: float = spec_field("contact", "", positive)  #: beta
    # [sensor]
    force_noise: float = spec_field("sensor", "N", nonnegative)  #: F/T sensor, std per axis
    gyro_noise: float = spec_field("sensor", "rad_s", nonnegative)  #: std per axis
    # [controller] -- (7.4)-(7.10)
    penetration: float = spec_field("controller", "m", positive)  #: delta of (7.10)
    damping_ratio: float = spec_field("controller", "", positive)  #: zeta of (7.7)
    translational_gain_range: np.ndarray = spec_field("controller", "1_s2", _pair)
    angular_gain_range: np.ndarray = spec_field("controller", "1_s2", _pair)
    #: constant stiffness per world axis (x normal, y lateral, z sliding) [1/s^2]
    translational_gains: np.ndarray = spec_field("controller", "1_s2", _triple_positive)
    #: constant stiffness per body axis (roll, pitch, yaw) [1/s^2]
    angular_gains: np.ndarray = spec_field("controller", "1_s2", _triple_positive)
    # [policy] -- data processing and remarks of sections 3.5-3.6
    input_time_constant: float = spec_field("policy", "s", nonnegative)
    output_time_constant: float = spec_field("policy", "s", nonnegative)
    slew_rate: float = spec_field("policy", "1_s", positive)  #: deployment, normalised gain
    # [task]
    control_period: float = spec_field("task", "s", positive)
    substeps: float = spec_field("task", "", positive)
    approach_distance: float = spec_field("task", "m", positive)
    approach_time: float = spec_field("task", "s", positive)
    settle_time: float = spec_field("task", "s", nonnegative)
    accel_time: float = spec_field("task", "s", positive)
    slide_speed: float = spec_field("task", "m_s", nonnegative)
    slide_time: float = spec_field("task", "s", positive)
    # [reward] -- weights l of (7.12)
    weight_attitude: float = spec_field("reward", "", nonnegative)  #: l_eR
    weight_position: float = spec_field("reward", "", nonnegative)  #: l_p
    weight_distance: float = spec_field("reward", "", nonnegative)  #: l_d
    weight_rate: float = spec_field("reward", "", nonnegative)  #: l_omega
    weight_action: float = spec_field("reward", "", nonnegative)  #: l_a
    # [randomisation] -- domain randomisation, half-widths of uniform perturbations
    random_mass: float = spec_field("randomisation", "", _fraction)  #: relative
    random_inertia: float = spec_field("randomisation", "", _fraction)  #: relative
    random_lever: float = spec_field("randomisation", "m", nonnegative)  #: per axis
    random_delay_steps: float = spec_field("randomisation", "", nonnegative)
    random_saturation: float = spec_field("randomisation", "", _fraction)  #: relative
    random_stiffness: float = spec_field("randomisation", "", _fraction)  #: relative
    random_noise: float = spec_field("randomisation", "", _fraction)  #: relative
    provenance: dict[str, Any] = spec_field("provenance", "", table, default={}, compare=False)

    def _check(self) -> None:
        if int(self.substeps) != self.substeps:
            raise ParameterError("task.substeps", "must be an integer")
        if self.delay_steps >= self.MAX_DELAY_STEPS - self.random_delay_steps:
            raise ParameterError(
                "actuators.delay_s",
                f"must be shorter than {self.MAX_DELAY_STEPS} control periods minus the "
                "randomised spread",
            )
        if int(self.random_delay_steps) != self.random_delay_steps:
            raise ParameterError("randomisation.random_delay_steps", "must be an integer")
        if self.random_delay_steps > self.delay_steps:
            raise ParameterError(
                "randomisation.random_delay_steps",
                f"must be at most the actuator delay in control periods ({self.delay_steps}: "
                "actuators.delay_s / task.control_period_s), so no drawn delay is negative",
            )
        if self.force_z_min >= self.mass * 9.81:
            raise ParameterError("actuators.force_z_min_N", "must be below the weight")
        # every randomised instance can carry its weight: the lowest saturation of F_z above
        # the heaviest vehicle's weight
        heaviest = self.mass * (1.0 + self.random_mass) * 9.81
        if self.force_limit[2] * (1.0 - self.random_saturation) <= heaviest:
            raise ParameterError(
                "actuators.force_limit_N",
                f"its z component times (1 - randomisation.random_saturation) must exceed the "
                f"heaviest randomised weight, {heaviest:.2f} N",
            )
        for name, gains, index, limits in (
            ("translational_gains_1_s2", self.translational_gains, 0,
             self.translational_gain_range),
            ("angular_gains_1_s2", self.angular_gains, 1, self.angular_gain_range),
        ):  # fmt: skip
            if not limits[0] <= gains[index] <= limits[1]:
                raise ParameterError(
                    f"controller.{name}",
                    f"entry {index} (the adapted axis) must lie in the gain range "
                    f"[{limits[0]:g}, {limits[1]:g}] (got {gains[index]:g})",
                )

    @classmethod
    def reference(cls) -> Self:
        """The shipped parameters (``omav_sliding.toml``)."""
        resource = resources.files("omnispin.toolbox.data").joinpath(cls.REFERENCE_FILE)
        with resources.as_file(resource) as path:
            return cls.from_toml(path)

    @property
    def delay_steps(self) -> int:
        """The actuator delay in whole control periods."""
        return int(round(self.delay / self.control_period))

    @property
    def lever(self) -> np.ndarray:
        """``r_end - r_com``: the tip seen from the centre of mass, in B (the contact lever)."""
        return self.r_end - self.r_com

    def omav(self) -> OmavParams:
        """The Omav of Part B at this mass and inertia: the one rigid-body model (7.1)."""
        return OmavParams.reference().replace(
            mass=self.mass, inertia=self.inertia, name="omav-sliding"
        )
