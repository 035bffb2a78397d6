"""The three special cases of the reduced-state controllability analysis (Part A, 3.2, app. 10).

Under the simplifications of section 3.2 (propeller inertia negligible, thrust independent of
the body rates) the thesis proves:

* **Case 1**, planar vehicle ``I_B = diag(Theta_x, Theta_y, Theta_x + Theta_y)``, offset thrust
  ``r_P = (l, 0, 0)``, yaw-only drag (4.41): (A11, B1) is always stabilizable.
* **Case 2**, cylinder ``I_B = diag(Phi, Theta, Theta)``, ``K_d = diag(J, K, K)``,
  ``r_P = (l, 0, 0)``: not stabilizable, ``det(Ui) = 0``.
* **Case 3**, thrust through the centre of mass ``r_P = 0``: not stabilizable (uncontrollable
  modes at ``+-omega_bar i``).

This module builds vehicles of each case (for the numerical pipeline: hover solver, AD
linearization, PBH), their closed-form hover solutions, and the symbolic determinants of the
appendix computed with SymPy. The model's propeller spin acceleration is not modelled and its
thrust is the input, so with ``I_P = 0`` the toolbox's model *is* the simplified model (4.40).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp
from omnispin.toolbox.monospinner.params import MonospinnerParams

__all__ = [
    "RANGES",
    "ClosedFormHover",
    "case1_hover",
    "case1_symbolic",
    "case1_vehicle",
    "case2_hover",
    "case2_vehicle",
    "case3_hover",
    "case3_vehicle",
    "random_case_vehicle",
    "structural_ui_determinant",
]

#: Values that do not enter the simplified cases (the thrust coefficient only sets the
#: propeller speed when I_P = 0), taken from the reference vehicle's order of magnitude.
_THRUST_COEFFICIENT = 5e-6
_MOTOR_TIME_CONSTANT = 0.075


def case1_vehicle(
    theta_x: float, theta_y: float, arm: float, drag: float, kappa: float, mass: float
) -> MonospinnerParams:
    """Case 1: planar object, offset thrust ``r_P = (l, 0, 0)``, yaw-only drag (4.41).

    Examples
    --------
    A planar vehicle (``I_zz = Theta_x + Theta_y``) with yaw-only drag hovers at the closed
    form (4.82)-(4.84), and its reduced pair is stabilizable, as section 3.2 proves:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import analyze
    >>> vehicle = case1_vehicle(1e-3, 3e-3, arm=0.15, drag=1e-4, kappa=0.015, mass=0.2)
    >>> vehicle.inertia.diagonal().tolist(), vehicle.drag_law
    ([0.001, 0.003, 0.004], 'yaw')
    >>> analysis = analyze(vehicle)
    >>> bool(np.allclose(analysis.hover.omega_body, case1_hover(vehicle).omega_body))
    True
    >>> analysis.controllability.reduced.stabilizable
    True
    """
    return MonospinnerParams(
        mass=mass,
        inertia=np.diag([theta_x, theta_y, theta_x + theta_y]),
        prop_position=np.array([arm, 0.0, 0.0]),
        drag_coefficients=np.array([0.0, 0.0, drag]),
        torque_ratio=kappa,
        thrust_coefficient=_THRUST_COEFFICIENT,
        prop_inertia=0.0,
        motor_time_constant=_MOTOR_TIME_CONSTANT,
        drag_law="yaw",
        name="case-1",
    )


def case2_vehicle(
    phi: float, theta: float, drag_x: float, drag: float, arm: float, kappa: float, mass: float
) -> MonospinnerParams:
    """Case 2: ``I_B = diag(Phi, Theta, Theta)``, ``K_d = diag(J, K, K)``, ``r_P = (l, 0, 0)``.

    Examples
    --------
    The cylinder hovers (4.110)-(4.112), but its reduced pair is not stabilizable: the modes
    at ``+-|omega_bar| i`` are uncontrollable (``det(Ui) = 0``, app. 10.2):

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import analyze
    >>> vehicle = case2_vehicle(2e-3, 3e-3, drag_x=1e-4, drag=1e-4, arm=0.15, kappa=0.015,
    ...                         mass=0.2)
    >>> analysis = analyze(vehicle)
    >>> bool(np.allclose(analysis.hover.omega_body, case2_hover(vehicle).omega_body))
    True
    >>> reduced = analysis.controllability.reduced
    >>> modes = [mode.eigenvalue for mode in reduced.uncontrollable_modes]
    >>> reduced.stabilizable, round(abs(modes[0]), 3), round(analysis.linearization.omega_bar, 3)
    (False, 172.407, 172.407)
    """
    return MonospinnerParams(
        mass=mass,
        inertia=np.diag([phi, theta, theta]),
        prop_position=np.array([arm, 0.0, 0.0]),
        drag_coefficients=np.array([drag_x, drag, drag]),
        torque_ratio=kappa,
        thrust_coefficient=_THRUST_COEFFICIENT,
        prop_inertia=0.0,
        motor_time_constant=_MOTOR_TIME_CONSTANT,
        name="case-2",
    )


def case3_vehicle(
    inertia_diag: np.ndarray, drag: np.ndarray, kappa: float, mass: float
) -> MonospinnerParams:
    """Case 3: thrust through the centre of mass, ``r_P = 0``, diagonal inertia.

    Examples
    --------
    The thrust cannot tilt the vehicle; the modes at ``+-|omega_bar| i`` are uncontrollable:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import analyze
    >>> vehicle = case3_vehicle(np.array([2e-3, 3e-3, 4e-3]), np.full(3, 7e-5), 0.015, 0.2)
    >>> vehicle.prop_position.tolist()
    [0.0, 0.0, 0.0]
    >>> analysis = analyze(vehicle)
    >>> reduced = analysis.controllability.reduced
    >>> modes = [mode.eigenvalue for mode in reduced.uncontrollable_modes]
    >>> reduced.stabilizable, [(round(z.real, 9) + 0.0, round(z.imag, 3)) for z in modes[:2]]
    (False, [(0.0, 20.504), (0.0, -20.504)])
    >>> round(analysis.linearization.omega_bar, 3)
    20.504
    """
    return MonospinnerParams(
        mass=mass,
        inertia=np.diag(inertia_diag),
        prop_position=np.zeros(3),
        drag_coefficients=np.asarray(drag, dtype=float),
        torque_ratio=kappa,
        thrust_coefficient=_THRUST_COEFFICIENT,
        prop_inertia=0.0,
        motor_time_constant=_MOTOR_TIME_CONSTANT,
        name="case-3",
    )


@dataclass(frozen=True)
class ClosedFormHover:
    """A hover solution in closed form: body rates and thrust.

    Examples
    --------
    A case-3 vehicle of 0.2 kg with ``kappa = 0.02 m`` and ``K_zz = 1e-4 N m s^2`` hovers on
    its weight, spinning about its axis at ``sqrt(0.02 * 1.962 / 1e-4) = 19.81 rad/s``:

    >>> import numpy as np
    >>> vehicle = case3_vehicle(np.array([1e-3, 2e-3, 2.5e-3]), np.full(3, 1e-4), 0.02, 0.2)
    >>> hover = case3_hover(vehicle)
    >>> hover.omega_body.round(2).tolist(), round(hover.thrust, 3)
    ([0.0, 0.0, 19.81], 1.962)
    """

    omega_body: np.ndarray
    thrust: float


def case1_hover(params: MonospinnerParams) -> ClosedFormHover:
    """Closed-form hover of case 1 from (4.82)-(4.84) and (4.11).

    ``q = 0``, ``r^2 = kappa f / K``, ``p = l f / (Theta_y r)`` and
    ``f = m g sqrt(1 + (l K / (Theta_y kappa))^2)``. (The printed (4.85) lost the drag
    coefficient under its square roots.)

    Examples
    --------
    The closed form agrees with the numerical hover solver on a random case-1 vehicle:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> vehicle = random_case_vehicle(1, np.random.default_rng(0))
    >>> closed = case1_hover(vehicle)
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> bool(np.allclose(hover.omega_body, closed.omega_body, atol=1e-9))  # q = 0
    True
    >>> bool(np.isclose(hover.thrust, closed.thrust)), bool(closed.thrust > vehicle.mass * 9.81)
    (True, True)
    """
    m, g, kappa = params.mass, params.gravity, params.torque_ratio
    arm, drag, theta_y = params.prop_position[0], params.drag_coefficients[2], params.inertia[1, 1]
    thrust = m * g * np.sqrt(1.0 + (arm * drag / (theta_y * kappa)) ** 2)
    r = np.sqrt(kappa * thrust / drag)
    return ClosedFormHover(np.array([arm * thrust / (theta_y * r), 0.0, r]), float(thrust))


def case2_hover(params: MonospinnerParams) -> ClosedFormHover:
    """Closed-form hover of case 2 from (4.110)-(4.112) and (4.11).

    ``p = 0``, ``q = -l f / (K |omega|)``, ``r = kappa f / (K |omega|)``,
    ``|omega|^2 = f sqrt(l^2 + kappa^2) / K`` and ``f = m g sqrt(l^2 + kappa^2) / kappa``.

    Examples
    --------
    The closed form agrees with the numerical hover solver on a random case-2 vehicle:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> vehicle = random_case_vehicle(2, np.random.default_rng(0))
    >>> closed = case2_hover(vehicle)
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> bool(np.allclose(hover.omega_body, closed.omega_body, atol=1e-9))  # p = 0
    True
    >>> bool(np.isclose(hover.thrust, closed.thrust)), float(closed.omega_body[0])
    (True, 0.0)
    """
    m, g, kappa = params.mass, params.gravity, params.torque_ratio
    arm, drag = params.prop_position[0], params.drag_coefficients[1]
    thrust = m * g * np.hypot(arm, kappa) / kappa
    omega = np.sqrt(thrust * np.hypot(arm, kappa) / drag)
    return ClosedFormHover(
        np.array([0.0, -arm * thrust / (drag * omega), kappa * thrust / (drag * omega)]),
        float(thrust),
    )


def case3_hover(params: MonospinnerParams) -> ClosedFormHover:
    """Closed-form hover of case 3: ``omega = (0, 0, sqrt(kappa f / K_zz))``, ``f = m g``.

    Examples
    --------
    The closed form agrees with the numerical hover solver on a random case-3 vehicle:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> vehicle = random_case_vehicle(3, np.random.default_rng(0))
    >>> closed = case3_hover(vehicle)
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> bool(np.allclose(hover.omega_body, closed.omega_body, atol=1e-9))
    True
    >>> bool(np.isclose(hover.thrust, closed.thrust)), closed.thrust == vehicle.mass * 9.81
    (True, True)
    """
    thrust = params.mass * params.gravity
    r = np.sqrt(params.torque_ratio * thrust / params.drag_coefficients[2])
    return ClosedFormHover(np.array([0.0, 0.0, r]), float(thrust))


@lru_cache(maxsize=1)
def case1_symbolic() -> dict[str, sp.Expr]:
    """Symbolic U0, Ui and controllability-matrix determinants of case 1 (appendix 10.1).

    Built from the linearized Euler equation (4.86) with the hover relations (4.88), the
    C-frame rotation (4.93) and ``alpha = sqrt(1 - beta^2)``, then simplified by SymPy.
    Returns the determinants and the C-frame matrices.
    """
    beta, w, f, m, k, D = sp.symbols("beta omega f m k D", positive=True)
    alpha = sp.sqrt(1 - beta**2)
    p, r = alpha * w, beta * w
    A_SB = sp.Matrix([[0, -r, 0], [r, 0, p], [0, D * p, -2 * k * r]])  # (4.86)
    B_SB = sp.Matrix([0, -p * r / f, k * r**2 / f])  # (4.88)
    R_BC = sp.Matrix([[beta, 0, alpha], [0, 1, 0], [-alpha, 0, beta]])  # (4.93)
    A_SC = sp.simplify(R_BC.T * A_SB * R_BC)
    B_SC = sp.simplify(R_BC.T * B_SB)
    v_y = f * alpha / (w * m)  # (4.25) with n_P,x^C = -alpha
    U0 = sp.Matrix.vstack(
        sp.Matrix.hstack(sp.Matrix([v_y, 0, 0]), -A_SC.T),
        sp.Matrix.hstack(sp.Matrix([[beta / m]]), B_SC.T),
    )
    Ui = sp.Matrix.vstack(
        sp.Matrix.hstack(sp.Matrix([1, -sp.I, 0]), w * sp.I * sp.eye(3) - A_SC.T),
        sp.Matrix.hstack(sp.zeros(1, 1), B_SC.T),
    )
    ctrb = sp.Matrix.hstack(B_SB, A_SB * B_SB, A_SB * A_SB * B_SB)  # (4.102)
    return {
        "A_S_C": A_SC,
        "B_S_C": B_SC,
        "det_U0": sp.factor(sp.simplify(U0.det())),
        "det_Ui": sp.factor(sp.simplify(Ui.det())),
        "det_ctrb": sp.factor(sp.simplify(ctrb.det())),
        "symbols": (beta, w, f, m, k, D),
    }


def structural_ui_determinant(case: int) -> sp.Expr:
    """``det(Ui)`` of case 2 or 3 from the structure of A_S^C and B_S^C (app. 10.2, 10.3).

    Case 2: (4.120) with ``r_3 = 0`` has zero couplings between (p, q) and r, and (4.123) has
    ``B_S^C = (0, 0, b)``. Case 3: (4.128) with ``R^BC = I`` has the same structure. The
    remaining entries are left as free symbols, so a zero determinant holds for every vehicle
    of the case.

    Examples
    --------
    >>> structural_ui_determinant(2), structural_ui_determinant(3)
    (0, 0)
    >>> structural_ui_determinant(1)
    Traceback (most recent call last):
    ...
    ValueError: case must be 2 or 3
    """
    if case not in (2, 3):
        raise ValueError("case must be 2 or 3")
    a11, a12, a21, a22, a33, b, w = sp.symbols("a11 a12 a21 a22 a33 b omega")
    A_S = sp.Matrix([[a11, a12, 0], [a21, a22, 0], [0, 0, a33]])
    B_S = sp.Matrix([0, 0, b])
    Ui = sp.Matrix.vstack(
        sp.Matrix.hstack(sp.Matrix([1, -sp.I, 0]), w * sp.I * sp.eye(3) - A_S.T),
        sp.Matrix.hstack(sp.zeros(1, 1), B_S.T),
    )
    return sp.simplify(Ui.det())


#: Ranges of the random vehicles of :func:`random_case_vehicle` (SI units): a vehicle of the
#: Monospinner's size class, 0.1-0.5 kg, inertia 5e-4 to 5e-3 kg m^2, arm 2-20 cm.
RANGES = {
    "mass": (0.1, 0.5),
    "inertia": (5e-4, 5e-3),
    "arm": (0.02, 0.2),
    "drag": (2e-5, 2e-4),
    "kappa": (0.005, 0.03),
}


def random_case_vehicle(case: int, rng: np.random.Generator) -> MonospinnerParams:
    """A random vehicle of case 1, 2 or 3 with parameters uniform in :data:`RANGES`.

    Examples
    --------
    The generator fixes the vehicle; a case-2 vehicle has the structure of its case and, as
    section 3.2 proves, its reduced pair is not stabilizable:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import analyze
    >>> vehicle = random_case_vehicle(2, np.random.default_rng(7))
    >>> vehicle == random_case_vehicle(2, np.random.default_rng(7)), vehicle.name
    (True, 'case-2')
    >>> I = vehicle.inertia.diagonal()
    >>> bool(I[1] == I[2]), vehicle.prop_position[1:].tolist()  # diag(Phi, Theta, Theta)
    (True, [0.0, 0.0])
    >>> analyze(vehicle).controllability.reduced.stabilizable
    False
    >>> random_case_vehicle(4, np.random.default_rng(7))
    Traceback (most recent call last):
    ...
    ValueError: case must be 1, 2 or 3
    """

    def u(name: str) -> float:
        return float(rng.uniform(*RANGES[name]))

    if case == 1:
        return case1_vehicle(u("inertia"), u("inertia"), u("arm"), u("drag"), u("kappa"), u("mass"))
    if case == 2:
        theta = u("inertia")
        phi = float(rng.uniform(0.2, 2.0)) * theta  # triangle inequality: Phi <= 2 Theta
        return case2_vehicle(phi, theta, u("drag"), u("drag"), u("arm"), u("kappa"), u("mass"))
    if case == 3:
        while True:
            moments = np.array([u("inertia") for _ in range(3)])
            if 2.0 * moments.max() <= moments.sum():
                break
        drag = np.array([u("drag") for _ in range(3)])
        return case3_vehicle(moments, drag, u("kappa"), u("mass"))
    raise ValueError("case must be 1, 2 or 3")
