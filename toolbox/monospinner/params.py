"""Monospinner vehicle parameters: the type, its TOML file format and its validation.

A parameter file has a ``[vehicle]`` table whose keys carry their SI unit as a suffix and an
optional free-form ``[provenance]`` table saying where the values came from::

    [vehicle]
    type = "monospinner"
    name = "reference"
    mass_kg = 0.208
    inertia_kg_m2 = [[103e-5, 15e-5, 13e-5], [15e-5, 307e-5, 4e-5], [13e-5, 4e-5, 400e-5]]
    prop_position_m = [0.18, -0.03, 0.0]       # r_P^B
    drag_coefficients_N_m_s2 = [7e-5, 7e-5, 7e-5]  # diagonal of K_d^B (4.8)
    torque_ratio_m = 0.0155                     # kappa (4.6)
    thrust_coefficient_N_s2 = 5.18e-6           # kappa_f (4.5)
    prop_inertia_kg_m2 = 8.5e-6                 # I_P about the spin axis
    motor_time_constant_s = 0.075               # tau_mot (4.42)
    max_thrust_N = 2.83                         # optional
    gravity_m_s2 = 9.81                         # optional, default 9.81
    drag_law = "norm"                           # optional: "norm" (4.7) or "yaw" (4.41)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from omnispin.symbolic.monospinner import DRAG_LAWS, N_PARAMETERS
from omnispin.toolbox.params import (
    ParameterError,
    check_keys,
    inertia_matrix,
    read_toml,
    scalar,
    section,
    vector,
)

REQUIRED_KEYS = (
    "mass_kg",
    "inertia_kg_m2",
    "prop_position_m",
    "drag_coefficients_N_m_s2",
    "torque_ratio_m",
    "thrust_coefficient_N_s2",
    "prop_inertia_kg_m2",
    "motor_time_constant_s",
)
OPTIONAL_KEYS = ("type", "name", "max_thrust_N", "gravity_m_s2", "drag_law")

#: The shipped reference vehicle (thesis section 6, with the unstated values identified by
#: ``omnispin study monospinner-fit``).
REFERENCE_FILE = "monospinner_reference.toml"


@dataclass(frozen=True, eq=False)
class MonospinnerParams:
    """Physical parameters of one Monospinner (thesis (4.1)-(4.8), (4.42)).

    Attributes
    ----------
    mass
        m [kg].
    inertia
        I_B^B, 3x3 [kg m^2], about the centre of mass.
    prop_position
        r_P^B, propeller position relative to the centre of mass [m].
    drag
        Diagonal of the airframe drag matrix K_d^B (4.8) [N m s^2].
    torque_ratio
        kappa of (4.6) [m].
    thrust_coefficient
        kappa_f of (4.5) [N s^2].
    prop_inertia
        Propeller moment of inertia about its spin axis [kg m^2].
    motor_time_constant
        tau_mot of (4.42) [s].
    max_thrust
        Maximum propeller thrust [N], or ``None`` for unlimited.
    gravity
        ||g|| [m s^-2].
    drag_law
        ``"norm"`` for (4.7), ``"yaw"`` for the yaw-only law (4.41).
    name
        A label for reports.
    provenance
        Where the values came from (free-form, kept when the file is saved).
    """

    mass: float
    inertia: np.ndarray
    prop_position: np.ndarray
    drag: np.ndarray
    torque_ratio: float
    thrust_coefficient: float
    prop_inertia: float
    motor_time_constant: float
    max_thrust: float | None = None
    gravity: float = 9.81
    drag_law: str = "norm"
    name: str = "monospinner"
    provenance: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        validate(self)
        for name in ("inertia", "prop_position", "drag"):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=float))
        object.__setattr__(self, "inertia", 0.5 * (self.inertia + self.inertia.T))

    def vector(self) -> np.ndarray:
        """The parameter vector in the layout :data:`omnispin.symbolic.monospinner.PARAMETERS`."""
        i = self.inertia
        out = np.array(
            [
                self.mass,
                i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2],
                *self.prop_position,
                *self.drag,
                self.torque_ratio,
                self.thrust_coefficient,
                self.prop_inertia,
                self.gravity,
                self.motor_time_constant,
            ],
            dtype=float,
        )  # fmt: skip
        assert out.size == N_PARAMETERS
        return out

    def with_values(self, **changes: Any) -> MonospinnerParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def from_toml(cls, path: str | Path) -> MonospinnerParams:
        """Load and validate a parameter file."""
        return from_dict(read_toml(path), source=str(path))

    @classmethod
    def reference(cls) -> MonospinnerParams:
        """The shipped reference Monospinner."""
        text = resources.files("omnispin.toolbox.data").joinpath(REFERENCE_FILE)
        with resources.as_file(text) as path:
            return cls.from_toml(path)

    def to_dict(self) -> dict[str, Any]:
        """The file representation (see the module docstring)."""
        vehicle: dict[str, Any] = {
            "type": "monospinner",
            "name": self.name,
            "mass_kg": self.mass,
            "inertia_kg_m2": self.inertia.tolist(),
            "prop_position_m": self.prop_position.tolist(),
            "drag_coefficients_N_m_s2": self.drag.tolist(),
            "torque_ratio_m": self.torque_ratio,
            "thrust_coefficient_N_s2": self.thrust_coefficient,
            "prop_inertia_kg_m2": self.prop_inertia,
            "motor_time_constant_s": self.motor_time_constant,
            "gravity_m_s2": self.gravity,
            "drag_law": self.drag_law,
        }
        if self.max_thrust is not None:
            vehicle["max_thrust_N"] = self.max_thrust
        data: dict[str, Any] = {"vehicle": vehicle}
        if self.provenance:
            data["provenance"] = self.provenance
        return data

    def to_toml(self, path: str | Path, header: str = "") -> None:
        """Write the parameter file, with an optional comment header."""
        comment = "".join(f"# {line}\n" for line in header.splitlines())
        Path(path).write_text(comment + tomli_w.dumps(self.to_dict()))


def validate(params: MonospinnerParams) -> None:
    """Check every field; raise :class:`ParameterError` naming the first violated constraint."""
    scalar(params.mass, "vehicle.mass_kg", positive=True)
    inertia_matrix(params.inertia, "vehicle.inertia_kg_m2")
    vector(params.prop_position, "vehicle.prop_position_m", 3)
    vector(params.drag, "vehicle.drag_coefficients_N_m_s2", 3, nonnegative=True)
    scalar(params.torque_ratio, "vehicle.torque_ratio_m", positive=True)
    scalar(params.thrust_coefficient, "vehicle.thrust_coefficient_N_s2", positive=True)
    scalar(params.prop_inertia, "vehicle.prop_inertia_kg_m2", nonnegative=True)
    scalar(params.motor_time_constant, "vehicle.motor_time_constant_s", positive=True)
    scalar(params.gravity, "vehicle.gravity_m_s2", positive=True)
    if params.max_thrust is not None:
        scalar(params.max_thrust, "vehicle.max_thrust_N", positive=True)
    if params.drag_law not in DRAG_LAWS:
        raise ParameterError("vehicle.drag_law", f"must be one of {', '.join(DRAG_LAWS)}")
    if params.drag[2] <= 0.0:
        raise ParameterError(
            "vehicle.drag_coefficients_N_m_s2[2]",
            "must be > 0 (the yaw drag balances the propeller torque in hover)",
        )


def from_dict(data: dict[str, Any], source: str = "<dict>") -> MonospinnerParams:
    """Build validated parameters from a parsed parameter file."""
    vehicle = section(data, "vehicle")
    check_keys(vehicle, "vehicle", REQUIRED_KEYS, OPTIONAL_KEYS)
    kind = vehicle.get("type", "monospinner")
    if kind != "monospinner":
        raise ParameterError("vehicle.type", f'must be "monospinner" (got {kind!r})')
    max_thrust = vehicle.get("max_thrust_N")
    provenance = data.get("provenance", {})
    if not isinstance(provenance, dict):
        raise ParameterError("provenance", "must be a TOML table")
    name = vehicle.get("name", Path(source).stem)
    drag_law = vehicle.get("drag_law", "norm")
    if not isinstance(drag_law, str):
        raise ParameterError("vehicle.drag_law", f"must be one of {', '.join(DRAG_LAWS)}")
    return MonospinnerParams(
        mass=scalar(vehicle["mass_kg"], "vehicle.mass_kg", positive=True),
        inertia=inertia_matrix(vehicle["inertia_kg_m2"], "vehicle.inertia_kg_m2"),
        prop_position=vector(vehicle["prop_position_m"], "vehicle.prop_position_m", 3),
        drag=vector(
            vehicle["drag_coefficients_N_m_s2"], "vehicle.drag_coefficients_N_m_s2", 3,
            nonnegative=True,
        ),
        torque_ratio=scalar(vehicle["torque_ratio_m"], "vehicle.torque_ratio_m", positive=True),
        thrust_coefficient=scalar(
            vehicle["thrust_coefficient_N_s2"], "vehicle.thrust_coefficient_N_s2", positive=True
        ),
        prop_inertia=scalar(
            vehicle["prop_inertia_kg_m2"], "vehicle.prop_inertia_kg_m2", nonnegative=True
        ),
        motor_time_constant=scalar(
            vehicle["motor_time_constant_s"], "vehicle.motor_time_constant_s", positive=True
        ),
        max_thrust=None
        if max_thrust is None
        else scalar(max_thrust, "vehicle.max_thrust_N", positive=True),
        gravity=scalar(vehicle.get("gravity_m_s2", 9.81), "vehicle.gravity_m_s2", positive=True),
        drag_law=drag_law,
        name=str(name),
        provenance=provenance,
    )
