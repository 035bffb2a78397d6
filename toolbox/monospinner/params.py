"""Monospinner vehicle parameters: the type, its TOML file format and its validation.

A parameter file has a ``[vehicle]`` table whose keys carry their SI unit as a suffix (the
naming rule of :mod:`omnispin.toolbox.params`) and an optional free-form ``[provenance]``
table saying where the values came from::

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
    max_thrust_N = 2.83                         # optional (a design clips at f_bar / 0.75)
    gravity_m_s2 = 9.81                         # optional, default 9.81
    drag_law = "norm"                           # optional: "norm" (4.7) or "yaw" (4.41)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.symbolic.monospinner import DRAG_LAWS, PARAMETERS
from omnispin.toolbox.params import (
    DICT_SOURCE,
    ParameterError,
    VehicleParams,
    inertia_matrix,
    nonnegative,
    nonnegative3,
    one_of,
    positive,
    spec_field,
    table,
    text,
    vector3,
)

__all__ = ["MonospinnerParams"]


@dataclass(frozen=True, eq=False, kw_only=True)
class MonospinnerParams(VehicleParams):
    """Physical parameters of one Monospinner (thesis (4.1)-(4.8), (4.42)).

    Every field is validated on construction and on :meth:`replace`; an invalid value raises
    :class:`~omnispin.toolbox.params.ParameterError` naming its file key.

    Attributes
    ----------
    mass
        m [kg].
    inertia
        I_B^B, 3x3 [kg m^2], about the centre of mass.
    prop_position
        r_P^B, propeller position relative to the centre of mass [m].
    drag_coefficients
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
        Maximum propeller thrust [N], or ``None``: unlimited for the analysis; a controller
        design then clips at ``f_bar / HOVER_THRUST_FRACTION`` (hover at 75 % of the maximum,
        :func:`~omnispin.toolbox.monospinner.control.design_controller`).
    gravity
        ||g|| [m s^-2].
    drag_law
        ``"norm"`` for (4.7), ``"yaw"`` for the yaw-only law (4.41).
    name
        A label for reports.
    provenance
        Where the values came from (free-form, kept when the file is saved).

    Raises
    ------
    ParameterError
        If a field is missing, not finite or out of its range (a mass not > 0, a negative
        drag coefficient, an inertia that is not that of a physical body, an unknown drag
        law, ...), or the yaw drag ``K_d,zz`` is not > 0 (it balances the propeller torque in
        hover); the error names the file key and the constraint.

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> vehicle.mass
    0.208
    >>> vehicle.replace(mass=-1.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass_kg: must be > 0 (got -1)
    """

    VEHICLE_TYPE = "monospinner"
    #: The shipped reference vehicle (thesis section 6, with the unstated values identified by
    #: ``omnispin study monospinner-fit``).
    REFERENCE_FILE = "monospinner_reference.toml"
    LAYOUT = PARAMETERS

    mass: float = spec_field("vehicle", "kg", positive)
    inertia: np.ndarray = spec_field("vehicle", "kg_m2", inertia_matrix)
    prop_position: np.ndarray = spec_field("vehicle", "m", vector3)
    drag_coefficients: np.ndarray = spec_field("vehicle", "N_m_s2", nonnegative3)
    torque_ratio: float = spec_field("vehicle", "m", positive)
    thrust_coefficient: float = spec_field("vehicle", "N_s2", positive)
    prop_inertia: float = spec_field("vehicle", "kg_m2", nonnegative)
    motor_time_constant: float = spec_field("vehicle", "s", positive)
    max_thrust: float | None = spec_field("vehicle", "N", positive, default=None)
    gravity: float = spec_field("vehicle", "m_s2", positive, default=9.81)
    drag_law: str = spec_field("vehicle", "", one_of(*DRAG_LAWS), default="norm")
    name: str = spec_field("vehicle", "", text, default="monospinner")
    provenance: dict[str, Any] = spec_field("provenance", "", table, default={}, compare=False)

    def _check(self) -> None:
        if self.drag_coefficients[2] <= 0.0:
            raise ParameterError(
                "vehicle.drag_coefficients_N_m_s2[2]",
                "must be > 0 (the yaw drag balances the propeller torque in hover)",
            )

    @classmethod
    def _prepare(cls, values: dict[str, Any], source: str) -> dict[str, Any]:
        if source != DICT_SOURCE:  # a file's name; from a mapping the field's default
            values.setdefault("name", Path(source).stem)
        return values

    def named_values(self) -> dict[str, float]:
        """Entries of the parameter vector :data:`omnispin.symbolic.monospinner.PARAMETERS`."""
        i = self.inertia
        return {
            "mass": self.mass,
            "I_xx": i[0, 0], "I_yy": i[1, 1], "I_zz": i[2, 2],
            "I_xy": i[0, 1], "I_xz": i[0, 2], "I_yz": i[1, 2],
            "r_P_x": self.prop_position[0],
            "r_P_y": self.prop_position[1],
            "r_P_z": self.prop_position[2],
            "K_d_xx": self.drag_coefficients[0],
            "K_d_yy": self.drag_coefficients[1],
            "K_d_zz": self.drag_coefficients[2],
            "kappa": self.torque_ratio,
            "kappa_f": self.thrust_coefficient,
            "I_P": self.prop_inertia,
            "gravity": self.gravity,
            "tau_mot": self.motor_time_constant,
        }  # fmt: skip
