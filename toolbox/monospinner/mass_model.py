"""Simplified mechanical model of a Monospinner design (Part A, sections 5.1-5.2).

The vehicle is planar. Three components are point masses: the battery (0.06 kg), the
electronics (0.045 kg) and the motor with its propeller (0.04 kg); the frame is made of thin
rods of 0.06 kg/m (section 5.1).

Geometry, in the **design frame** D in which the design grid and its figures are drawn
(the thesis's "coordinate system shown" is not defined in the text; this one is chosen so that
the thesis's chosen electronics position gives a vehicle like the reference, see below):

* the origin is the motor (the propeller axis), the plane of the vehicle is ``z = 0`` and the
  propeller axis is ``+z``;
* the hub of the Y is at ``(-L, 0)``, ``L = 0.15 m`` (a Y of about 30 cm across, like the
  trispinner of section 5.2), so the motor arm points along ``+x``;
* the battery sits at the tip of the second arm of the Y, ``hub + L (cos 120deg, sin 120deg)
  = (-1.5 L, +0.866 L)``: motor and battery are two vertices of the equilateral triangle of
  the Y's tips (side ``sqrt(3) L``, about 26 cm);
* the electronics sit at the free position ``(x_e, y_e)``, connected to the hub by a straight
  rod; the two arms (hub-motor, hub-battery) are rods too.

The B-frame has its origin at the centre of mass and its axes parallel to D's (x along the
motor arm, z along the propeller axis, ``n_P^B = e_z``), so ``r_P^B = -(centre of mass in D)``.
The inertia about the centre of mass is that of the point masses plus the rods (``m l^2 / 12``
about their centres, perpendicular to their axis); a planar body has ``I_zz = I_xx + I_yy``
and no ``xz``, ``yz`` products.

Everything else comes from the reference vehicle :meth:`MonospinnerParams.reference`: the
airframe drag ``K_d`` ("similar drag coefficients as the quadcopter in [84]", section 5.1; the
reference's ``K_d`` is identified from the thesis's hover rates and ``A_S^C``), the torque
ratio, thrust coefficient, propeller inertia, motor time constant, gravity, drag law, and the
maximum thrust (the reference hover thrust / 0.75: one motor and propeller for all designs).

Check against the thesis: with the electronics at the chosen ``(-0.32, -0.03) m`` this model
gives ``m = 0.173 kg`` (the CAD vehicle's 0.208 kg includes wires, screws and mounts the
model leaves out), ``r_P^B = (0.189, -0.040, 0) m`` (reference fit: ``(0.182, -0.035)``) and an
inertia of the shape of (4.55): ``I_xx < I_yy < I_zz`` with a positive ``I_xy``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omnispin.symbolic.monospinner import PARAMETER_LAYOUT
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError, scalar

__all__ = [
    "THESIS_CHOSEN_POSITION",
    "MassModel",
    "design_vehicle",
    "mass_properties",
    "parameter_vectors",
]

#: The thesis's chosen electronics position "in the coordinate system shown" (section 5.2),
#: drawn in the design frame D.
THESIS_CHOSEN_POSITION = (-0.32, -0.03)


@dataclass(frozen=True)
class MassModel:
    """Component masses and frame geometry of the simplified model (section 5.1).

    Attributes
    ----------
    battery_mass, electronics_mass, motor_mass
        Point masses [kg] (thesis: 0.06, 0.045, 0.04).
    rod_density
        Mass per length of the connecting rods [kg/m] (thesis: 0.06).
    arm_length
        Hub-to-tip length of the Y's arms [m] (0.15: about 30 cm across).
    battery_angle_deg
        Direction of the battery arm from the motor arm about ``+z`` [deg] (120: the Y).

    Examples
    --------
    The battery is an arm's length from the hub and, with the Y's 120 deg, ``sqrt(3) L``
    from the motor at the origin (two tips of an equilateral triangle):

    >>> import numpy as np
    >>> model = MassModel()
    >>> model.hub.tolist(), round(float(np.linalg.norm(model.battery - model.hub)), 6)
    ([-0.15, 0.0], 0.15)
    >>> bool(np.isclose(np.linalg.norm(model.battery), np.sqrt(3) * model.arm_length))
    True
    >>> MassModel(arm_length=0.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: mass_model.arm_length: must be > 0 (got 0)
    """

    battery_mass: float = 0.06
    electronics_mass: float = 0.045
    motor_mass: float = 0.04
    rod_density: float = 0.06
    arm_length: float = 0.15
    battery_angle_deg: float = 120.0

    def __post_init__(self) -> None:
        for name in ("battery_mass", "electronics_mass", "motor_mass", "arm_length"):
            scalar(getattr(self, name), f"mass_model.{name}", positive=True)
        scalar(self.rod_density, "mass_model.rod_density", nonnegative=True)
        scalar(self.battery_angle_deg, "mass_model.battery_angle_deg")

    @property
    def hub(self) -> np.ndarray:
        """Hub position in D [m]."""
        return np.array([-self.arm_length, 0.0])

    @property
    def battery(self) -> np.ndarray:
        """Battery position in D [m]."""
        a = np.deg2rad(self.battery_angle_deg)
        return self.hub + self.arm_length * np.array([np.cos(a), np.sin(a)])


def _rod_terms(
    start: np.ndarray, end: np.ndarray, density: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass (N,), centre (N, 2) and own planar inertia about its centre (N, 2, 2) of rods."""
    d = end - start
    length = np.linalg.norm(d, axis=-1)
    mass = density * length
    # thin rod about its centre: m l^2/12 (I - u u^T) in the plane, i.e. (m/12)(|d|^2 I - d d^T)
    own = (mass / 12.0)[:, None, None] * (
        (length**2)[:, None, None] * np.eye(2) - d[:, :, None] * d[:, None, :]
    )
    return mass, 0.5 * (start + end), own


def mass_properties(
    electronics: np.ndarray,
    model: MassModel = MassModel(),  # noqa: B008 (frozen dataclass)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, centre of mass (in D) and inertia (in B, about the centre of mass) of designs.

    Parameters
    ----------
    electronics
        Electronics positions ``(x_e, y_e)`` in the design frame D [m], shape (N, 2) or (2,).
    model
        Component masses and geometry.

    Returns
    -------
    mass : ndarray, shape (N,)
    centre : ndarray, shape (N, 2)
        Centre of mass in D [m]; ``r_P^B = -centre``.
    inertia : ndarray, shape (N, 3, 3)
        ``I_B^B`` [kg m^2].

    Examples
    --------
    At the thesis's chosen electronics position the model gives the values of the module
    docstring: 0.173 kg, ``r_P^B = (0.189, -0.040, 0) m`` and a planar inertia with
    ``I_xx < I_yy < I_zz = I_xx + I_yy`` and a positive ``I_xy``:

    >>> import numpy as np
    >>> mass, centre, inertia = mass_properties(np.array(THESIS_CHOSEN_POSITION))
    >>> round(float(mass[0]), 3), (-centre[0]).round(3).tolist()
    (0.173, [0.189, -0.04])
    >>> I = inertia[0]
    >>> bool(I[0, 0] < I[1, 1] < I[2, 2]), bool(np.isclose(I[2, 2], I[0, 0] + I[1, 1]))
    (True, True)
    >>> bool(I[0, 1] > 0), I[:2, 2].tolist()  # no xz, yz products
    (True, [0.0, 0.0])
    >>> [a.shape for a in mass_properties(np.zeros((5, 2)) + [-0.3, 0.1])]  # five designs
    [(5,), (5, 2), (5, 3, 3)]
    """
    e = np.atleast_2d(np.asarray(electronics, dtype=float))
    if e.shape[-1] != 2 or not np.all(np.isfinite(e)):
        raise ParameterError("electronics_position_m", "must be finite (x, y) pairs")
    n = e.shape[0]
    hub = np.broadcast_to(model.hub, (n, 2))
    points = [
        (np.full(n, model.motor_mass), np.zeros((n, 2)), np.zeros((n, 2, 2))),
        (np.full(n, model.battery_mass), np.broadcast_to(model.battery, (n, 2)), 0.0),
        (np.full(n, model.electronics_mass), e, 0.0),
        _rod_terms(hub, np.zeros((n, 2)), model.rod_density),
        _rod_terms(hub, np.broadcast_to(model.battery, (n, 2)), model.rod_density),
        _rod_terms(hub, e, model.rod_density),
    ]
    mass = sum(m for m, _, _ in points)
    centre = sum(m[:, None] * c for m, c, _ in points) / mass[:, None]
    planar = np.zeros((n, 2, 2))
    for m, c, own in points:
        r = c - centre
        # point mass about the centre of mass, in-plane block: m (|r|^2 I - r r^T)
        planar += own + m[:, None, None] * (
            np.einsum("ni,ni->n", r, r)[:, None, None] * np.eye(2) - r[:, :, None] * r[:, None, :]
        )
    inertia = np.zeros((n, 3, 3))
    inertia[:, :2, :2] = planar
    inertia[:, 2, 2] = planar[:, 0, 0] + planar[:, 1, 1]
    return mass, centre, inertia


def parameter_vectors(
    electronics: np.ndarray,
    model: MassModel = MassModel(),  # noqa: B008 (frozen dataclass)
    base: MonospinnerParams | None = None,
) -> np.ndarray:
    """Parameter vectors (N, 18) of designs.

    The layout is :data:`omnispin.symbolic.monospinner.PARAMETERS`. The non-geometric entries come
    from ``base`` (default: the reference vehicle).

    Examples
    --------
    Each row is the vector of :func:`design_vehicle` at that position; only the mass, the
    inertia and ``r_P`` differ from the reference vehicle's:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import PARAMETER_BLOCKS
    >>> points = np.array([THESIS_CHOSEN_POSITION, (-0.3, 0.1)])
    >>> P = parameter_vectors(points)
    >>> P.shape, [bool(np.array_equal(P[k], design_vehicle(points[k]).vector())) for k in (0, 1)]
    ((2, 18), [True, True])
    >>> rows = PARAMETER_BLOCKS.split(P)
    >>> reference = PARAMETER_BLOCKS.split(MonospinnerParams.reference().vector())
    >>> [name for name in rows if not np.all(rows[name] == reference[name])]
    ['mass', 'inertia', 'r_P']
    """
    base = MonospinnerParams.reference() if base is None else base
    mass, centre, inertia = mass_properties(electronics, model)
    p = np.tile(base.vector(), (mass.size, 1))
    values = {
        "mass": mass,
        "I_xx": inertia[:, 0, 0], "I_yy": inertia[:, 1, 1], "I_zz": inertia[:, 2, 2],
        "I_xy": inertia[:, 0, 1], "I_xz": inertia[:, 0, 2], "I_yz": inertia[:, 1, 2],
        "r_P_x": -centre[:, 0], "r_P_y": -centre[:, 1], "r_P_z": 0.0,
    }  # fmt: skip
    for name, value in values.items():
        p[:, PARAMETER_LAYOUT.index(name)] = value
    return p


def design_vehicle(
    electronics: tuple[float, float] | np.ndarray,
    model: MassModel = MassModel(),  # noqa: B008 (frozen dataclass)
    base: MonospinnerParams | None = None,
) -> MonospinnerParams:
    """Build the :class:`MonospinnerParams` of the design with the electronics at (x_e, y_e).

    Examples
    --------
    The thesis's chosen design: its geometry from :func:`mass_properties`, the rest from
    the reference vehicle; it hovers and its motor-augmented pair is controllable:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> vehicle = design_vehicle(THESIS_CHOSEN_POSITION)
    >>> vehicle.name, round(vehicle.mass, 3), vehicle.prop_position.round(3).tolist()
    ('design(-0.3200, -0.0300)', 0.173, [0.189, -0.04, 0.0])
    >>> reference = MonospinnerParams.reference()
    >>> bool(np.array_equal(vehicle.drag_coefficients, reference.drag_coefficients))
    True
    >>> analysis = analyze(vehicle)
    >>> analysis.hover.exists, analysis.controllability.augmented.controllable
    (True, True)
    """
    base = MonospinnerParams.reference() if base is None else base
    mass, centre, inertia = mass_properties(np.asarray(electronics, dtype=float), model)
    x, y = (float(v) for v in np.asarray(electronics, dtype=float).ravel())
    return base.replace(
        mass=float(mass[0]),
        inertia=inertia[0],
        prop_position=np.array([-centre[0, 0], -centre[0, 1], 0.0]),
        name=f"design({x:+.4f}, {y:+.4f})",
        provenance={
            "model": "simplified mechanical model (Part A section 5.1), "
            "omnispin.toolbox.monospinner.mass_model",
            "electronics_position_m": [x, y],
            "from_base": f"drag, rotor, motor and max thrust of {base.name}",
        },
    )
