"""Omav parameters: a validated type, TOML load and save (SI units in the key names).

The file has three tables: ``[vehicle]`` (rigid body and geometry), ``[actuators]`` (rotor and
servo limits) and ``[mismatch]`` (the default true-plant mismatch of
:mod:`omnispin.toolbox.omav.plant`).
The shipped reference is ``toolbox/data/omav_reference.toml``; every value in it that the
thesis does not give is a documented choice (``docs/omav.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from omnispin.symbolic.omav import N_ROTORS, PARAMETERS
from omnispin.toolbox.params import (
    ParameterError,
    check_keys,
    inertia_matrix,
    read_toml,
    scalar,
    section,
)

VEHICLE_KEYS = ("mass_kg", "inertia_kg_m2", "arm_length_m", "arm_offset_z_m", "gravity_m_s2")
ACTUATOR_KEYS = (
    "torque_coefficient_m",
    "thrust_min_N",
    "thrust_max_N",
    "tilt_min_rad",
    "tilt_max_rad",
    "tilt_rate_max_rad_s",
)
MISMATCH_KEYS = (
    "thrust_coefficient_spread",
    "lower_rotor_thrust_ratio",
    "interference_gain",
    "servo_offset_std_rad",
    "servo_backlash_rad",
    "servo_time_constant_s",
    "motor_time_constant_s",
)


@dataclass(frozen=True)
class MismatchParams:
    """Magnitudes of the default actuation mismatch ``eta(u)`` of (5.3)."""

    thrust_coefficient_spread: float = 0.05  #: std of each rotor's relative thrust factor
    lower_rotor_thrust_ratio: float = 0.8  #: lower rotor's thrust relative to nominal
    interference_gain: float = 0.1  #: thrust loss for a neighbour's wake aimed at a rotor
    servo_offset_std_rad: float = 0.01  #: std of each servo's zero offset [rad]
    servo_backlash_rad: float = 0.01  #: total play of each tilt mechanism [rad]
    servo_time_constant_s: float = 0.06  #: first-order servo lag [s]
    motor_time_constant_s: float = 0.025  #: first-order motor (thrust) lag [s]


@dataclass(frozen=True)
class OmavParams:
    """Validated Omav parameters (SI units). Build with :func:`from_dict` or :func:`load`."""

    mass_kg: float
    inertia_kg_m2: np.ndarray
    arm_length_m: float
    arm_offset_z_m: float
    gravity_m_s2: float
    torque_coefficient_m: float
    thrust_min_N: float  # noqa: N815 (unit suffix)
    thrust_max_N: float  # noqa: N815 (unit suffix)
    tilt_min_rad: float
    tilt_max_rad: float
    tilt_rate_max_rad_s: float
    mismatch: MismatchParams = field(default_factory=MismatchParams)

    def vector(self) -> np.ndarray:
        """Numeric parameter vector in the layout :data:`omnispin.symbolic.omav.PARAMETERS`."""
        inertia = self.inertia_kg_m2
        values = {
            "mass": self.mass_kg,
            "I_xx": inertia[0, 0],
            "I_yy": inertia[1, 1],
            "I_zz": inertia[2, 2],
            "I_xy": inertia[0, 1],
            "I_xz": inertia[0, 2],
            "I_yz": inertia[1, 2],
            "arm_length": self.arm_length_m,
            "arm_offset_z": self.arm_offset_z_m,
            "kappa": self.torque_coefficient_m,
            "gravity": self.gravity_m_s2,
            "thrust_min": self.thrust_min_N,
            "thrust_max": self.thrust_max_N,
            "tilt_min": self.tilt_min_rad,
            "tilt_max": self.tilt_max_rad,
            "tilt_rate_max": self.tilt_rate_max_rad_s,
        }
        return np.array([values[name] for name in PARAMETERS], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """Nested dictionary in the file layout (inverse of :func:`from_dict`)."""
        return {
            "vehicle": {
                "mass_kg": self.mass_kg,
                "inertia_kg_m2": self.inertia_kg_m2.tolist(),
                "arm_length_m": self.arm_length_m,
                "arm_offset_z_m": self.arm_offset_z_m,
                "gravity_m_s2": self.gravity_m_s2,
            },
            "actuators": {key: getattr(self, key) for key in ACTUATOR_KEYS},
            "mismatch": {key: getattr(self.mismatch, key) for key in MISMATCH_KEYS},
        }


def _mismatch_from_dict(table: Any) -> MismatchParams:
    check_keys(table, "mismatch", (), MISMATCH_KEYS)
    defaults = MismatchParams()
    values = {}
    for key in MISMATCH_KEYS:
        name = f"mismatch.{key}"
        value = scalar(table.get(key, getattr(defaults, key)), name, nonnegative=True)
        values[key] = value
    if not values["lower_rotor_thrust_ratio"] > 0.0 or values["lower_rotor_thrust_ratio"] > 1.0:
        raise ParameterError("mismatch.lower_rotor_thrust_ratio", "must be in (0, 1]")
    if values["interference_gain"] >= 1.0:
        raise ParameterError("mismatch.interference_gain", "must be in [0, 1)")
    if values["thrust_coefficient_spread"] >= 0.5:
        raise ParameterError("mismatch.thrust_coefficient_spread", "must be in [0, 0.5)")
    return MismatchParams(**values)


def from_dict(data: Any) -> OmavParams:
    """Validate a parsed parameter file and return :class:`OmavParams`.

    Raises
    ------
    ParameterError
        Naming the first field that is missing, unknown or violates its constraint.
    """
    vehicle = section(data, "vehicle")
    actuators = section(data, "actuators")
    check_keys(data, "file", ("vehicle", "actuators"), ("mismatch",))
    check_keys(vehicle, "vehicle", VEHICLE_KEYS)
    check_keys(actuators, "actuators", ACTUATOR_KEYS)
    mass = scalar(vehicle["mass_kg"], "vehicle.mass_kg", positive=True)
    inertia = inertia_matrix(vehicle["inertia_kg_m2"], "vehicle.inertia_kg_m2")
    arm_length = scalar(vehicle["arm_length_m"], "vehicle.arm_length_m", positive=True)
    arm_offset = scalar(vehicle["arm_offset_z_m"], "vehicle.arm_offset_z_m")
    if abs(arm_offset) >= arm_length:
        raise ParameterError("vehicle.arm_offset_z_m", "must satisfy |offset| < arm_length_m")
    gravity = scalar(vehicle["gravity_m_s2"], "vehicle.gravity_m_s2", positive=True)
    kappa = scalar(
        actuators["torque_coefficient_m"], "actuators.torque_coefficient_m", positive=True
    )
    thrust_min = scalar(actuators["thrust_min_N"], "actuators.thrust_min_N", nonnegative=True)
    thrust_max = scalar(actuators["thrust_max_N"], "actuators.thrust_max_N", positive=True)
    if not thrust_max > thrust_min:
        raise ParameterError("actuators.thrust_max_N", "must be > actuators.thrust_min_N")
    if N_ROTORS * thrust_max <= mass * gravity:
        raise ParameterError(
            "actuators.thrust_max_N",
            f"the {N_ROTORS} rotors must lift the vehicle ({N_ROTORS} * thrust_max_N > "
            f"mass_kg * gravity_m_s2 = {mass * gravity:.4g} N)",
        )
    tilt_min = scalar(actuators["tilt_min_rad"], "actuators.tilt_min_rad")
    tilt_max = scalar(actuators["tilt_max_rad"], "actuators.tilt_max_rad")
    if tilt_min < -math.pi - 1e-12:
        raise ParameterError("actuators.tilt_min_rad", "must be >= -pi")
    if tilt_max > math.pi + 1e-12:
        raise ParameterError("actuators.tilt_max_rad", "must be <= pi")
    if not tilt_max > tilt_min:
        raise ParameterError("actuators.tilt_max_rad", "must be > actuators.tilt_min_rad")
    if not tilt_min <= 0.0 <= tilt_max:
        raise ParameterError("actuators.tilt_min_rad", "the tilt range must contain 0")
    tilt_rate = scalar(
        actuators["tilt_rate_max_rad_s"], "actuators.tilt_rate_max_rad_s", positive=True
    )
    mismatch = _mismatch_from_dict(data.get("mismatch", {}))
    return OmavParams(
        mass_kg=mass,
        inertia_kg_m2=inertia,
        arm_length_m=arm_length,
        arm_offset_z_m=arm_offset,
        gravity_m_s2=gravity,
        torque_coefficient_m=kappa,
        thrust_min_N=thrust_min,
        thrust_max_N=thrust_max,
        tilt_min_rad=tilt_min,
        tilt_max_rad=tilt_max,
        tilt_rate_max_rad_s=tilt_rate,
        mismatch=mismatch,
    )


def load(path: str | Path) -> OmavParams:
    """Read and validate an Omav parameter file."""
    return from_dict(read_toml(path))


def save(params: OmavParams, path: str | Path) -> None:
    """Write parameters to a TOML file that :func:`load` reads back unchanged."""
    with Path(path).open("wb") as fh:
        tomli_w.dump(params.to_dict(), fh)


def reference() -> OmavParams:
    """The shipped reference Omav, ``toolbox/data/omav_reference.toml``."""
    resource = resources.files("omnispin.toolbox") / "data" / "omav_reference.toml"
    with resources.as_file(resource) as path:
        return load(path)
