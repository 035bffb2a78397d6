"""Omav parameters: the validated type and its TOML file (SI units in the key names).

The file has three tables: ``[vehicle]`` (rigid body and geometry), ``[actuators]`` (rotor and
servo limits) and ``[mismatch]`` (the default true-plant mismatch of
:mod:`omnispin.toolbox.omav.plant`). The shipped reference is
``omnispin/toolbox/data/omav_reference.toml``; every value in it that the thesis does not give
is a documented choice (``docs/omav.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.symbolic.omav import N_ROTORS, PARAMETERS, decomposed_matrix
from omnispin.toolbox.params import (
    ParameterError,
    ParameterTable,
    VehicleParams,
    inertia_matrix,
    nonnegative,
    positive,
    real,
    spec_field,
    table,
    table_field,
    text,
)

__all__ = [
    "MAX_ACTUATION_CONDITION",
    "MISMATCH_PRESETS",
    "PART_B2",
    "PART_B2_STATIC",
    "SEVERE",
    "MismatchParams",
    "OmavParams",
]

#: Largest condition number of the decomposed actuation matrix ``A`` (5.8) an arm geometry
#: may give: the allocation inverts ``A A^T``. Arms from about 1.4 micrometres to 700 km pass
#: (the condition number grows as 1.41 times the arm length in metres at large lengths).
MAX_ACTUATION_CONDITION = 1e6


@dataclass(frozen=True, eq=False, kw_only=True)
class MismatchParams(ParameterTable):
    """Magnitudes of the default actuation mismatch ``eta(u)`` of (5.3) (the ``[mismatch]`` table).

    See :class:`omnispin.toolbox.omav.plant.DefaultMismatch` for how each enters. The
    defaults are the ``default`` preset, calibrated to the signature of the thesis's Table 5.1
    (``omnispin study omav-mismatch``, ``docs/omav.md``); :data:`SEVERE` is a vehicle with a
    large lift loss.

    Attributes
    ----------
    thrust_coefficient_spread
        Standard deviation of each rotor's relative thrust factor.
    lower_rotor_thrust_ratio
        Lower rotor's thrust relative to the upper one's, in (0, 1].
    thrust_scale
        Every rotor's thrust relative to the model's, before the spread and the coaxial loss
        (1: the model's thrust coefficient is the upper rotor's; ``2 / (1 + ratio)``: it was
        identified on whole pairs, so the mean lift is the model's).
    interference_gain
        Thrust loss for a neighbour's wake aimed at a rotor, in [0, 1).
    servo_offset_std
        Standard deviation of each servo's zero offset [rad].
    servo_offset_common
        Zero offset common to every servo (a systematic calibration bias, signed) [rad].
    servo_backlash
        Total play of each tilt mechanism [rad].
    servo_time_constant
        First-order servo lag [s].
    motor_time_constant
        First-order motor (thrust) lag [s].

    Raises
    ------
    ParameterError
        If a value is negative (the common servo offset is signed) or not > 0 where it must
        be, the lower-rotor ratio is above 1, the interference gain is 1 or more, or the thrust
        spread is 0.5 or more; the error names the file key.

    Examples
    --------
    The defaults are the reference vehicle's; their ``thrust_scale`` keeps the mean lift of
    a coaxial pair at the model's, and a lower rotor cannot lift more than the upper one:

    >>> from omnispin.toolbox.omav import OmavParams
    >>> mismatch = MismatchParams()
    >>> OmavParams.reference().mismatch == mismatch
    True
    >>> round(mismatch.thrust_scale * (1.0 + mismatch.lower_rotor_thrust_ratio) / 2.0, 12)
    1.0
    >>> sorted(MISMATCH_PRESETS), PART_B2_STATIC.servo_time_constant
    (['default', 'partb2', 'partb2-static', 'severe'], 0.0)
    >>> mismatch.replace(lower_rotor_thrust_ratio=1.2)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: mismatch.lower_rotor_thrust_ratio: must be in (0, 1]
    >>> MismatchParams(servo_backlash=-0.01)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: mismatch.servo_backlash_rad: must be >= 0 (got -0.01)
    """

    thrust_coefficient_spread: float = spec_field("mismatch", "", nonnegative, default=0.08)
    lower_rotor_thrust_ratio: float = spec_field("mismatch", "", positive, default=0.85)
    thrust_scale: float = spec_field("mismatch", "", positive, default=2.0 / 1.85)
    interference_gain: float = spec_field("mismatch", "", nonnegative, default=0.03)
    servo_offset_std: float = spec_field("mismatch", "rad", nonnegative, default=0.01)
    servo_offset_common: float = spec_field("mismatch", "rad", real, default=0.04)
    servo_backlash: float = spec_field("mismatch", "rad", nonnegative, default=0.01)
    servo_time_constant: float = spec_field("mismatch", "s", nonnegative, default=0.04)
    motor_time_constant: float = spec_field("mismatch", "s", nonnegative, default=0.02)

    def _check(self) -> None:
        if self.lower_rotor_thrust_ratio > 1.0:
            raise ParameterError("mismatch.lower_rotor_thrust_ratio", "must be in (0, 1]")
        if self.interference_gain >= 1.0:
            raise ParameterError("mismatch.interference_gain", "must be in [0, 1)")
        if self.thrust_coefficient_spread >= 0.5:
            raise ParameterError("mismatch.thrust_coefficient_spread", "must be in [0, 0.5)")


#: The severe mismatch: 10 % of the lift lost in the lower rotors, slow servos, strong
#: interference (the toolbox's first default; mean F_z error about -4 N on the pitching
#: trajectory, torque mismatch 0.12-0.19 N m with body z the smallest).
SEVERE = MismatchParams(
    thrust_coefficient_spread=0.05,
    lower_rotor_thrust_ratio=0.8,
    thrust_scale=1.0,
    interference_gain=0.1,
    servo_offset_std=0.01,
    servo_offset_common=0.0,
    servo_backlash=0.01,
    servo_time_constant=0.06,
    motor_time_constant=0.025,
)
#: The vehicle of Part B2 (section 4 names its unmodelled effects: "aerodynamic disturbances
#: among the rotors, unknown servo dynamics, backlashes"): a mismatch dominated by effects
#: that vary with the command rather than by a constant offset. Strong tilt-dependent
#: interference between neighbouring pairs (a wake aimed straight at a pair costs 20 % of its
#: thrust), slow servos (0.12 s) with 0.05 rad (2.9 degrees) of play, motors of 0.03 s, no
#: common servo bias (the ``default`` preset's constant yaw torque) and a smaller thrust
#: spread. The thesis gives none of these numbers; they are choices (``docs/informative.md``).
PART_B2 = MismatchParams(
    thrust_coefficient_spread=0.04,
    interference_gain=0.2,
    servo_offset_common=0.0,
    servo_backlash=0.05,
    servo_time_constant=0.12,
    motor_time_constant=0.03,
)
#: :data:`PART_B2` without its actuator dynamics (no servo or motor lag, no backlash): its
#: static imperfections only (thrust spread, tilt-dependent interference, servo offsets), so
#: the torque mismatch is a function of the command alone, as the GP of Part B2 section 4
#: models it, as long as the tilt commands change slower than the servos' rate limit
#: (``tilt_rate_max``; ``docs/informative.md``: the vehicle on which that assumption holds).
PART_B2_STATIC = PART_B2.replace(servo_backlash=0.0, servo_time_constant=0.0,
                                 motor_time_constant=0.0)  # fmt: skip
#: Named mismatch magnitudes: ``default`` (calibrated to Table 5.1's signature), ``severe``,
#: ``partb2`` (:data:`PART_B2`), ``partb2-static`` (:data:`PART_B2_STATIC`).
MISMATCH_PRESETS: dict[str, MismatchParams] = {
    "default": MismatchParams(), "severe": SEVERE, "partb2": PART_B2,
    "partb2-static": PART_B2_STATIC,
}


@dataclass(frozen=True, eq=False, kw_only=True)
class OmavParams(VehicleParams):
    """Validated Omav parameters (SI units; file keys carry the unit as a suffix).

    The rigid body of (5.1) and the actuation model ``h(u)`` of (5.2): six arms in a hexagon,
    a coaxial rotor pair and a tilt servo per arm (18 actuators, Part B1 section 3).

    Attributes
    ----------
    mass
        ``m`` of (5.1) [kg].
    inertia
        ``I_B^B`` of (5.1) [kg m^2].
    arm_length
        Distance from the z-axis to each rotor pair [m].
    arm_offset_z
        Height of the rotor plane above the centre of mass [m].
    gravity
        ``||g||`` [m s^-2].
    name
        A label for reports.
    torque_coefficient
        Drag-torque-to-thrust ratio ``kappa`` of every rotor [m].
    thrust_min, thrust_max
        Thrust limits per rotor [N].
    tilt_min, tilt_max
        Tilt limits per arm [rad], within [-pi, pi] and containing 0.
    tilt_rate_max
        Servo rate limit [rad/s].
    mismatch
        Magnitudes of the default true plant (5.3) (:class:`MismatchParams`).
    provenance
        Where the values came from (free-form, kept when the file is saved).

    Raises
    ------
    ParameterError
        If a value is missing or out of range, ``|arm_offset_z| >= arm_length``, the thrust
        or tilt limits are inverted, the twelve rotors cannot lift the vehicle, or the tilt
        range leaves [-pi, pi] or excludes 0; the error names the file key and the constraint.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> omav.mass, omav.arm_length
    (4.0, 0.3)
    >>> omav.replace(thrust_max=3.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: actuators.thrust_max_N: the 12 rotors must lift ...
    """

    VEHICLE_TYPE = "omav"
    REFERENCE_FILE = "omav_reference.toml"
    LAYOUT = PARAMETERS

    mass: float = spec_field("vehicle", "kg", positive)
    inertia: np.ndarray = spec_field("vehicle", "kg_m2", inertia_matrix)
    arm_length: float = spec_field("vehicle", "m", positive)
    arm_offset_z: float = spec_field("vehicle", "m", real)
    gravity: float = spec_field("vehicle", "m_s2", positive, default=9.81)
    name: str = spec_field("vehicle", "", text, default="omav")
    torque_coefficient: float = spec_field("actuators", "m", positive)
    thrust_min: float = spec_field("actuators", "N", nonnegative)
    thrust_max: float = spec_field("actuators", "N", positive)
    tilt_min: float = spec_field("actuators", "rad", real)
    tilt_max: float = spec_field("actuators", "rad", real)
    tilt_rate_max: float = spec_field("actuators", "rad_s", positive)
    mismatch: MismatchParams = table_field(MismatchParams)
    provenance: dict[str, Any] = spec_field("provenance", "", table, default={}, compare=False)

    def _check(self) -> None:
        if abs(self.arm_offset_z) >= self.arm_length:
            raise ParameterError("vehicle.arm_offset_z_m", "must satisfy |offset| < arm_length_m")
        if not self.thrust_max > self.thrust_min:
            raise ParameterError("actuators.thrust_max_N", "must be > actuators.thrust_min_N")
        weight = self.mass * self.gravity
        if N_ROTORS * self.thrust_max <= weight:
            raise ParameterError(
                "actuators.thrust_max_N",
                f"the {N_ROTORS} rotors must lift the vehicle ({N_ROTORS} * thrust_max_N > "
                f"mass_kg * gravity_m_s2 = {weight:.4g} N)",
            )
        if self.tilt_min < -math.pi - 1e-12:
            raise ParameterError("actuators.tilt_min_rad", "must be >= -pi")
        if self.tilt_max > math.pi + 1e-12:
            raise ParameterError("actuators.tilt_max_rad", "must be <= pi")
        if not self.tilt_max > self.tilt_min:
            raise ParameterError("actuators.tilt_max_rad", "must be > actuators.tilt_min_rad")
        if not self.tilt_min <= 0.0 <= self.tilt_max:
            raise ParameterError("actuators.tilt_min_rad", "the tilt range must contain 0")
        # the allocation (5.8) inverts A A^T: arms of a micrometre or a thousand km make it
        # numerically singular (the reference vehicle's condition number is 4.7)
        matrix = np.asarray(decomposed_matrix()(self.vector()))
        condition = np.linalg.cond(matrix) if np.all(np.isfinite(matrix)) else np.inf
        if not condition <= MAX_ACTUATION_CONDITION:
            raise ParameterError(
                "vehicle.arm_length_m",
                f"the arms must give an actuation map A of (5.8) with a condition number of at "
                f"most {MAX_ACTUATION_CONDITION:g} (got {condition:.3g})",
            )

    def named_values(self) -> dict[str, float]:
        """Entries of the parameter vector :data:`omnispin.symbolic.omav.PARAMETERS`."""
        i = self.inertia
        return {
            "mass": self.mass,
            "I_xx": i[0, 0], "I_yy": i[1, 1], "I_zz": i[2, 2],
            "I_xy": i[0, 1], "I_xz": i[0, 2], "I_yz": i[1, 2],
            "arm_length": self.arm_length,
            "arm_offset_z": self.arm_offset_z,
            "kappa": self.torque_coefficient,
            "gravity": self.gravity,
            "thrust_min": self.thrust_min,
            "thrust_max": self.thrust_max,
            "tilt_min": self.tilt_min,
            "tilt_max": self.tilt_max,
            "tilt_rate_max": self.tilt_rate_max,
        }  # fmt: skip
