"""Monospinner analysis: hover solution, linearization and controllability (Part A, sec. 2-3).

:func:`analyze` runs the whole chain for one vehicle: the relaxed hover solution (4.11)-(4.12),
the C-frame and equilibrium (4.13)-(4.27), the linearizations (4.33)-(4.36) and (4.43), the PBH
test on the full, reduced and motor-augmented pairs, and the equivalent tests U0, Ui, Us
(4.37)-(4.39). :func:`analysis_summary` turns the result into the JSON object of
``omnispin monospinner analyze --json`` (keys documented in ``docs/cli.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.solvers.hover import HoverSolution, solve_hover
from omnispin.symbolic.monospinner import STATE_LAYOUT, linearization
from omnispin.toolbox.controllability import (
    CLUSTER_TOL,
    RANK_RTOL,
    PBHResult,
    is_stable_eigenvalue,
    numerical_rank,
    pbh_test,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams

__all__ = [
    "THESIS_A_S",
    "THESIS_OMEGA_BODY",
    "THESIS_RADIUS",
    "THESIS_SPECTRUM",
    "THESIS_SPEED",
    "THESIS_THRUST",
    "Analysis",
    "Controllability",
    "Linearization",
    "UTests",
    "analysis_summary",
    "analyze",
    "controllability",
    "linearize",
    "u_tests",
]

#: The thesis's analysis of its reference vehicle (Part A, section 6), to compare with:
#: hover body rates (4.60) [rad/s], hover thrust (4.61) [N], radius (4.59) [m] and speed
#: (4.59), ``v_y^C`` by (4.25) [m/s] of the hover circle.
THESIS_OMEGA_BODY = np.array([6.62, -2.04, 24.69])
THESIS_THRUST = 2.12
THESIS_RADIUS = 0.0043
THESIS_SPEED = 0.11
#: Attitude-rate block ``A_S^C`` of (4.56) (rows 9-11, columns p, q, r).
THESIS_A_S = np.array([[-3.41, -16.64, 1.48], [19.89, 0.64, 10.94], [0.04, -6.78, -0.53]])
#: Spectrum of ``A_c`` listed after (4.58).
THESIS_SPECTRUM = np.array([25.6j, -25.6j, 0.0, -0.9 + 20.0j, -0.9 - 20.0j, -1.6, -13.3])


@dataclass(frozen=True)
class Linearization:
    """Equilibrium and linear models of one vehicle about its hover solution.

    Attributes
    ----------
    omega_bar
        |omega_bar_BE| [rad/s], the L-frame rate (4.16).
    f_bar
        Equilibrium thrust (4.11) [N].
    x_bar
        Twelve-state equilibrium (4.27), state order (4.32).
    R_CB
        Rotation from B to C coordinates (4.13)-(4.14).
    n_P_C
        Thrust direction in the C-frame; ``n_P_C[0] < 0`` and ``n_P_C[1] == 0``.
    A, B
        Twelve-state linearization (4.33)-(4.34).
    A11, B1
        Reduced system without yaw (4.36).
    A_c, B_c
        Reduced system with the motor state (4.43), state order (4.58).
    A_S, B_S
        Linearized Euler equation in the C-frame (blocks of (4.34)).

    Examples
    --------
    The C-frame rotation is orthonormal, the thrust direction has the sign pattern of
    (4.13)-(4.14), and the hover circle is the thesis's (4.59):

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> lin = linearize(vehicle, hover.omega_body)
    >>> bool(np.allclose(lin.R_CB @ lin.R_CB.T, np.eye(3)))
    True
    >>> bool(lin.n_P_C[0] < 0), float(lin.n_P_C[1]), bool(np.isclose(np.linalg.norm(lin.n_P_C), 1))
    (True, 0.0, True)
    >>> round(lin.radius * 1000, 1), round(lin.speed, 2)  # (4.59): 4.3 mm, 0.11 m/s
    (4.2, 0.11)
    """

    omega_bar: float
    f_bar: float
    x_bar: np.ndarray
    R_CB: np.ndarray
    n_P_C: np.ndarray
    A: np.ndarray
    B: np.ndarray
    A11: np.ndarray
    B1: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    A_S: np.ndarray
    B_S: np.ndarray

    @property
    def radius(self) -> float:
        """Radius of the circle of the centre of mass in hover, ``|s_bar_x^C|`` (4.26) [m]."""
        return abs(float(self.x_bar[STATE_LAYOUT.index("s_x")]))

    @property
    def speed(self) -> float:
        """Speed of the centre of mass in hover, ``|v_bar_y^C|`` (4.25) [m/s]."""
        return abs(float(self.x_bar[STATE_LAYOUT.index("v_y")]))


@dataclass(frozen=True)
class UTests:
    """The equivalent controllability tests (4.37)-(4.39) of the reduced system.

    Examples
    --------
    The reference vehicle's test matrices are 4 x 4 and of full rank, and ``Us`` is ranked at
    every eigenvalue of ``A_S``; a rank loss at a stable eigenvalue costs controllability but
    not stabilizability, one at an unstable eigenvalue costs both:

    >>> import dataclasses
    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> analysis = analyze(MonospinnerParams.reference())
    >>> tests = analysis.controllability.u_tests
    >>> tests.U0.shape, tests.Ui.shape, tests.U0_rank, tests.Ui_rank, tests.controllable
    ((4, 4), (4, 4), 4, 4, True)
    >>> eig = np.linalg.eigvals(analysis.linearization.A_S)
    >>> bool(np.allclose(np.sort_complex(eig), np.sort_complex([lam for lam, _ in tests.Us])))
    True
    >>> stable_loss = dataclasses.replace(tests, Us=((-1.5 + 0j, 2), *tests.Us[:2]))
    >>> stable_loss.controllable, stable_loss.stabilizable
    (False, True)
    >>> unstable_loss = dataclasses.replace(tests, Us=((1.5 + 0j, 2), *tests.Us[:2]))
    >>> unstable_loss.controllable, unstable_loss.stabilizable
    (False, False)
    """

    U0: np.ndarray
    Ui: np.ndarray
    U0_rank: int
    Ui_rank: int
    Us: tuple[tuple[complex, int], ...]  #: (eigenvalue of A_S, rank of Us(eigenvalue))

    @property
    def controllable(self) -> bool:
        """Whether every test matrix has full row rank (4 for U0, Ui; 3 for Us)."""
        return self.U0_rank == 4 and self.Ui_rank == 4 and all(r == 3 for _, r in self.Us)

    @property
    def stabilizable(self) -> bool:
        """U0, Ui full rank and Us(lambda) full rank for every unstable lambda of A_S."""
        return (
            self.U0_rank == 4
            and self.Ui_rank == 4
            and all(r == 3 or is_stable_eigenvalue(lam) for lam, r in self.Us)
        )


@dataclass(frozen=True)
class Controllability:
    """PBH verdicts on the three pairs and the U-tests.

    Examples
    --------
    The reference vehicle's twelve-state pair loses rank (11 of 12) only at the yaw mode at
    0, which the reduced pair drops; the U-tests agree with the reduced pair's PBH test:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> ctrl = analyze(MonospinnerParams.reference()).controllability
    >>> mode, = ctrl.full.uncontrollable_modes
    >>> mode.eigenvalue, mode.rank, mode.size
    (0j, 11, 12)
    >>> ctrl.reduced.controllable, ctrl.augmented.controllable, ctrl.u_tests.controllable
    (True, True, True)
    """

    full: PBHResult  #: (A, B), twelve states
    reduced: PBHResult  #: (A11, B1), yaw removed
    augmented: PBHResult  #: (A_c, B_c), with the motor state
    u_tests: UTests


@dataclass(frozen=True)
class Analysis:
    """Everything :func:`analyze` computes; ``linearization`` is ``None`` without hover.

    Attributes
    ----------
    params
        The analysed vehicle.
    hover
        The relaxed hover solution (4.11)-(4.12); ``hover.reason`` says why there is none.
    linearization
        Equilibrium (4.27) and linear models (4.33)-(4.43), or ``None`` without hover.
    controllability
        PBH tests of the three pairs and the U-tests (4.37)-(4.39), or ``None`` without hover.

    Examples
    --------
    The reference vehicle hovers at the thrust (4.61); with a thrust limit below its weight
    there is no hover solution, and so no linearization:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> vehicle = MonospinnerParams.reference()
    >>> analysis = analyze(vehicle)
    >>> analysis.params is vehicle, analysis.hover.exists, round(analysis.hover.thrust, 2)
    (True, True, 2.12)
    >>> weak = analyze(vehicle.replace(max_thrust=1.0))
    >>> weak.hover.exists, weak.linearization, weak.controllability
    (False, None, None)
    >>> weak.hover.reason
    'every physical root needs more than the maximum thrust 1 N'
    """

    params: MonospinnerParams
    hover: HoverSolution
    linearization: Linearization | None
    controllability: Controllability | None


def linearize(params: MonospinnerParams, omega_bar_B: np.ndarray) -> Linearization:
    """Evaluate the linearization Function at a hover solution's body rates.

    Examples
    --------
    The linear models of the reference vehicle have the sizes of (4.33), (4.36) and (4.43),
    the thrust of the hover solution, and the spectrum of ``A_c`` listed after (4.58):

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> lin = linearize(vehicle, hover.omega_body)
    >>> lin.A.shape, lin.A11.shape, lin.A_c.shape, lin.B_c.shape
    ((12, 12), (11, 11), (12, 12), (12, 1))
    >>> bool(np.isclose(lin.f_bar, hover.thrust)), round(lin.omega_bar, 1)
    (True, 25.6)
    >>> eig = np.linalg.eigvals(lin.A_c)
    >>> bool(all(np.abs(eig - z).min() < 0.1 for z in THESIS_SPECTRUM))
    True
    """
    out = linearization(params.drag_law)(p=params.vector(), omega_bar_B=omega_bar_B)
    arr = {k: np.array(v) for k, v in out.items()}
    return Linearization(
        omega_bar=float(np.linalg.norm(omega_bar_B)),
        f_bar=float(arr["f_bar"].item()),
        x_bar=arr["x_bar"].ravel(),
        R_CB=arr["R_CB"],
        n_P_C=arr["n_P_C"].ravel(),
        A=arr["A"],
        B=arr["B"],
        A11=arr["A11"],
        B1=arr["B1"],
        A_c=arr["A_c"],
        B_c=arr["B_c"],
        A_S=arr["A_S"],
        B_S=arr["B_S"],
    )


def u_tests(lin: Linearization, mass: float, rtol: float = RANK_RTOL) -> UTests:
    """Build and rank the test matrices U0 (4.37), Ui (4.38) and Us(lambda) (4.39).

    ``V0 = (v_bar_y^C, 0, 0)`` and ``Vi = (1, -i, 0)``.

    Examples
    --------
    The reference vehicle passes every test, as the PBH test of the reduced pair says; with
    a diagonal inertia and the thrust through the centre of mass (case 3 of section 3.2)
    ``Ui`` is singular, ``det(Ui) = 0``:

    >>> import numpy as np
    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> tests = u_tests(linearize(vehicle, hover.omega_body), vehicle.mass)
    >>> tests.U0_rank, tests.Ui_rank, [rank for _, rank in tests.Us], tests.controllable
    (4, 4, [3, 3, 3], True)
    >>> inertia = np.diag(np.diag(vehicle.inertia))
    >>> case3 = vehicle.replace(prop_position=np.zeros(3), inertia=inertia)
    >>> hover = solve_hover(case3.vector(), case3.drag_law, case3.max_thrust)
    >>> tests = u_tests(linearize(case3, hover.omega_body), case3.mass)
    >>> tests.Ui_rank, tests.stabilizable
    (3, False)
    """
    A_S, B_S = lin.A_S, lin.B_S.reshape(3, 1)
    V0 = np.array([[lin.x_bar[STATE_LAYOUT.index("v_y")]], [0.0], [0.0]])
    U0 = np.block([[V0, -A_S.T], [np.array([[lin.n_P_C[2] / mass]]), B_S.T]])
    Vi = np.array([[1.0], [-1.0j], [0.0]])
    Ui = np.block([[Vi, 1j * lin.omega_bar * np.eye(3) - A_S.T], [np.zeros((1, 1)), B_S.T]])
    Us = []
    for lam in np.linalg.eigvals(A_S):
        Us.append((complex(lam), numerical_rank(np.hstack([lam * np.eye(3) - A_S, B_S]), rtol)[0]))
    return UTests(
        U0=U0,
        Ui=Ui,
        U0_rank=numerical_rank(U0, rtol)[0],
        Ui_rank=numerical_rank(Ui, rtol)[0],
        Us=tuple(Us),
    )


def controllability(
    lin: Linearization, mass: float, rtol: float = RANK_RTOL, cluster_tol: float = CLUSTER_TOL
) -> Controllability:
    """PBH tests of (A, B), (A11, B1), (A_c, B_c) and the U-tests.

    Examples
    --------
    The twelve-state pair is not even stabilizable: its one uncontrollable mode is the yaw
    at 0, which the reduced pair (4.36) drops; the reduced and the motor-augmented pairs
    are controllable:

    >>> from omnispin.solvers.hover import solve_hover
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> ctrl = controllability(linearize(vehicle, hover.omega_body), vehicle.mass)
    >>> ctrl.full.stabilizable, [m.eigenvalue for m in ctrl.full.uncontrollable_modes]
    (False, [0j])
    >>> ctrl.reduced.controllable, ctrl.augmented.controllable, ctrl.u_tests.controllable
    (True, True, True)
    """
    return Controllability(
        full=pbh_test(lin.A, lin.B, rtol, cluster_tol),
        reduced=pbh_test(lin.A11, lin.B1, rtol, cluster_tol),
        augmented=pbh_test(lin.A_c, lin.B_c, rtol, cluster_tol),
        u_tests=u_tests(lin, mass, rtol),
    )


def analyze(params: MonospinnerParams) -> Analysis:
    """Hover solution, linearization and controllability of one vehicle.

    The relaxed hover solution (4.9)-(4.12) (:func:`omnispin.solvers.hover.solve_hover`); with
    one, the C-frame, equilibrium and linearizations (4.13)-(4.43) (:func:`linearize`) and the
    PBH and U-tests (4.37)-(4.39) (:func:`controllability`). Without one,
    ``linearization`` and ``controllability`` are ``None`` and ``hover.reason`` says why.

    Parameters
    ----------
    params
        The vehicle.

    Returns
    -------
    Analysis
        The hover solution, the linearization about it and the controllability verdicts.

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze
    >>> analysis = analyze(MonospinnerParams.reference())
    >>> analysis.hover.omega_body.round(2)  # (4.60): (6.62, -2.04, 24.69) rad/s
    array([ 6.62, -2.01, 24.67])
    >>> round(analysis.linearization.radius * 1000, 1)  # hover circle (4.59): 4.3 mm
    4.2
    >>> analysis.controllability.augmented.controllable, analysis.controllability.full.stabilizable
    (True, False)
    """
    hover = solve_hover(params.vector(), params.drag_law, params.max_thrust)
    if not hover.exists:
        return Analysis(params, hover, None, None)
    lin = linearize(params, hover.omega_body)
    return Analysis(params, hover, lin, controllability(lin, params.mass))


def _complex_pair(z: complex) -> list[float]:
    return [float(np.real(z)), float(np.imag(z))]


def _pbh_summary(result: PBHResult) -> dict[str, Any]:
    return {
        "controllable": result.controllable,
        "stabilizable": result.stabilizable,
        "modes": [
            {
                "eigenvalue": _complex_pair(m.eigenvalue),
                "multiplicity": m.multiplicity,
                "rank": m.rank,
                "size": m.size,
            }
            for m in result.modes
        ],
    }


def analysis_summary(analysis: Analysis) -> dict[str, Any]:
    """The JSON object printed by ``omnispin monospinner analyze --json``.

    Examples
    --------
    The summary is plain JSON; without a hover solution its analysis entries are ``None``:

    >>> import json
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> summary = analysis_summary(analyze(vehicle))
    >>> summary["vehicle"], summary["hover"]["exists"], summary["augmented_controllable"]
    ('monospinner-reference', True, True)
    >>> len(summary["eigenvalues"]), json.loads(json.dumps(summary)) == summary
    (12, True)
    >>> weak = analysis_summary(analyze(vehicle.replace(max_thrust=1.0)))
    >>> weak["hover"]["exists"], weak["hover"]["thrust"], weak["pbh"]
    (False, None, None)
    """
    hover = analysis.hover
    hover_part: dict[str, Any] = {
        "exists": hover.exists,
        "reason": hover.reason,
        "candidates": [
            {
                "omega_body": c.omega_body.tolist(),
                "prop_speed": c.prop_speed,
                "thrust": c.thrust,
                "physical": c.physical,
                "within_thrust_limit": bool(c.within_thrust_limit),
            }
            for c in hover.candidates
        ],
    }
    summary: dict[str, Any] = {"vehicle": analysis.params.name, "hover": hover_part}
    lin, ctrl = analysis.linearization, analysis.controllability
    if lin is None or ctrl is None:
        hover_part.update(omega_body=None, thrust=None, prop_speed=None, radius=None, speed=None)
        summary.update(
            eigenvalues=None,
            reduced_controllable=None,
            reduced_stabilizable=None,
            full_state_stabilizable=None,
            augmented_controllable=None,
            pbh=None,
            u_tests=None,
        )
        return summary
    hover_part.update(
        omega_body=hover.omega_body.tolist(),
        thrust=hover.thrust,
        prop_speed=hover.prop_speed,
        radius=lin.radius,
        speed=lin.speed,
        omega_bar=lin.omega_bar,
        n_P_C=lin.n_P_C.tolist(),
    )
    eig = sorted(np.linalg.eigvals(lin.A_c), key=lambda z: (-z.real, z.imag))
    u = ctrl.u_tests
    summary.update(
        eigenvalues=[_complex_pair(z) for z in eig],
        reduced_controllable=ctrl.reduced.controllable,
        reduced_stabilizable=ctrl.reduced.stabilizable,
        full_state_stabilizable=ctrl.full.stabilizable,
        augmented_controllable=ctrl.augmented.controllable,
        pbh={
            "full": _pbh_summary(ctrl.full),
            "reduced": _pbh_summary(ctrl.reduced),
            "augmented": _pbh_summary(ctrl.augmented),
        },
        u_tests={
            "U0_rank": u.U0_rank,
            "Ui_rank": u.Ui_rank,
            "Us": [{"eigenvalue": _complex_pair(lam), "rank": r} for lam, r in u.Us],
            "controllable": u.controllable,
            "stabilizable": u.stabilizable,
        },
    )
    return summary
