"""The Omav's wrench envelope: the largest wrench it produces along a direction.

The thesis's Omav "has a full actuation wrench envelope (that is, the ability of producing
force and torque in arbitrary directions)" and can "hover at arbitrary attitudes" (Part B1,
section 1). This module measures both for a vehicle's parameters. In the decomposed forces
``v`` of the allocation (each arm's vertical and lateral thrust component, ``W = A v``,
:func:`omnispin.symbolic.omav.decomposed_matrix`), the largest multiple ``s`` of a wrench
direction ``w_1`` on top of a base wrench ``w_0`` is the convex problem::

    max_{v, s}  s
    s.t.        A v = w_0 + s w_1
                v_2i^2 + v_2i+1^2 <= (2 f_max)^2          (arm thrust, both rotors at most f_max)
                v_i in the tilt sector [alpha_min, alpha_max]   (when the arms do not turn fully)

solved by ipopt through CasADi (one ``nlpsol`` built once; each problem here is convex, so a
local optimum is the global one). The idle thrust ``f_min`` (``T_i >= 2 f_min``) is not a
convex constraint when an arm may point anywhere (the set outside a disk), so it is handled as
the QP allocation handles it (:class:`~omnispin.solvers.allocation.QPAllocator`): by the
half-plane ``h_i . v_i >= 2 f_min`` along a heading ``h_i``, which lies inside the idle
bound and keeps the problem convex.

1. The problem above without the idle thrust: its optimum ``s_relaxed`` bounds the envelope
   from above.
2. While the maximiser has arms below the idle thrust, those arms get the half-plane along
   their heading in the last solution (along the tilt range's middle when at zero thrust)
   and the problem is solved again (at most six rounds, one arm at least per round).
3. From that solution, which keeps every bound, ipopt polishes with the exact idle bound
   ``|v_i|^2 >= (2 f_min)^2`` (not convex: a local improvement, kept only when it is one).
   The result ``s`` is achievable with every bound kept: a lower bound of the envelope.

The true largest wrench lies in ``[s, s_relaxed]`` (:class:`EnvelopePoint`); ``s`` is NaN
when no point keeping every bound was found (a vehicle whose arms tilt little cannot make a
sideways force with zero lift while its rotors idle). With arms that turn fully the gap is
small (0.01 N on the reference Omav, whose two idle arms are all it costs); with a tilt range
short of the full turn, stages 2 and 3 are a heuristic and the gap says how far it may be
from the optimum. The coaxial pair's differential thrust (its drag
torque ``kappa D_i n_i``) is not used, as in the allocation's decomposition: the envelope is
that of the equal-split allocation.

The tilt sector is convex only when it spans at most pi, or the full turn (then it is the
disk); other spans are refused with a :class:`~omnispin.symbolic.errors.ParameterError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import (
    N_ARMS,
    N_DECOMPOSED,
    N_PARAMETERS,
    PARAMETER,
    decomposed_matrix,
    parameter_vector,
)

__all__ = [
    "FULL_TURN_TOL",
    "EnvelopePoint",
    "envelope_solver",
    "max_wrench_along",
    "sphere_directions",
]

#: A tilt range counts as the full turn when it spans at least ``2 pi - FULL_TURN_TOL``.
FULL_TURN_TOL = 1e-9


@dataclass(frozen=True)
class EnvelopePoint:
    """The largest multiple of a wrench direction the vehicle produces (on a base wrench).

    Attributes
    ----------
    scale
        The largest ``s`` found with ``w_0 + s w_1`` achievable within every bound, idle
        thrust included [N or N m per unit of ``w_1``]; NaN when no such point was found
        (``success`` is False), e.g. when even the base wrench ``w_0`` is out of reach.
    relaxed_scale
        The convex problem's optimum without the idle thrust, an upper bound of the
        envelope (equal to ``scale`` when its maximiser kept the idle thrust).
    decomposed
        The maximiser's decomposed forces ``v`` (12), vertical and lateral per arm [N].
    arm_thrust
        ``T_i = |(v_2i, v_2i+1)|`` of the six arms [N].
    success
        Whether ipopt converged in every stage it ran.

    Examples
    --------
    The maximiser is an allocation: its arm thrusts are within ``2 f_max`` and its
    decomposed forces produce ``scale`` times the direction:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import decomposed_matrix
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> roll = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])  # a pure roll torque
    >>> point = max_wrench_along(omav, roll)
    >>> A = np.asarray(decomposed_matrix()(omav.vector()))
    >>> bool(np.allclose(A @ point.decomposed, point.scale * roll, atol=1e-6))
    True
    >>> bool(point.arm_thrust.max() <= 2 * omav.thrust_max + 1e-6), point.success
    (True, True)
    """

    scale: float
    relaxed_scale: float
    decomposed: np.ndarray
    arm_thrust: np.ndarray
    success: bool


@cache
def envelope_solver() -> ca.Function:
    """The envelope problem as a CasADi ``nlpsol`` (ipopt), built once.

    Decision variables ``(v, s)``; parameters ``(p, w_0, w_1, n_low, n_high, h)`` with the
    tilt sector's inward normals ``n_low``, ``n_high`` (2 each) and the idle headings ``h``
    (2 per arm). Constraints, in order: ``A v - w_0 - s w_1`` (6 equalities); ``|v_i|^2``
    (6, at most ``(2 f_max)^2``); ``n_low . v_i`` and ``n_high . v_i`` (6 each, at least 0
    for a sector, unbounded for the full turn); ``h_i . v_i`` (6, at least ``2 f_min`` for
    an arm held at idle, unbounded otherwise).

    Examples
    --------
    >>> envelope_solver().name(), envelope_solver().size_in("x0"), envelope_solver().size_in("p")
    ('omav_wrench_envelope', (13, 1), (44, 1))
    """
    v = ca.SX.sym("v", N_DECOMPOSED)
    s = ca.SX.sym("s")
    p = ca.SX.sym("p", N_PARAMETERS)
    w_0 = ca.SX.sym("w_0", 6)
    w_1 = ca.SX.sym("w_1", 6)
    n_low = ca.SX.sym("n_low", 2)
    n_high = ca.SX.sym("n_high", 2)
    headings = ca.SX.sym("h", N_DECOMPOSED)
    arms = [v[2 * i : 2 * i + 2] for i in range(N_ARMS)]
    constraints = ca.vertcat(
        ca.mtimes(decomposed_matrix()(p), v) - w_0 - s * w_1,
        *(ca.dot(arm, arm) for arm in arms),
        *(ca.dot(n_low, arm) for arm in arms),
        *(ca.dot(n_high, arm) for arm in arms),
        *(ca.dot(headings[2 * i : 2 * i + 2], arm) for i, arm in enumerate(arms)),
    )
    nlp = {
        "x": ca.vertcat(v, s),
        "p": ca.vertcat(p, w_0, w_1, n_low, n_high, headings),
        "f": -s,
        "g": constraints,
    }
    options = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-10,
        "ipopt.max_iter": 200,
    }
    return ca.nlpsol("omav_wrench_envelope", "ipopt", nlp, options)


def _sector_normals(tilt_min: float, tilt_max: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """Inward normals of the tilt sector in an arm's (vertical, lateral) plane.

    Returns ``(n_low, n_high, bounded)``; ``bounded`` is False for the full turn.
    """
    span = tilt_max - tilt_min
    if span >= 2.0 * math.pi - FULL_TURN_TOL:
        return np.zeros(2), np.zeros(2), False
    if span > math.pi:
        raise ParameterError(
            "actuators.tilt_max_rad",
            "the wrench envelope needs a tilt range of the full turn or of at most pi (a "
            f"convex set per arm); got a span of {span:.6g} rad",
        )
    # v_i = T (cos alpha, sin alpha): alpha >= tilt_min and alpha <= tilt_max.
    n_low = np.array([-math.sin(tilt_min), math.cos(tilt_min)])
    n_high = np.array([math.sin(tilt_max), -math.cos(tilt_max)])
    return n_low, n_high, True


def max_wrench_along(
    params: object, direction: np.ndarray, base: np.ndarray | None = None
) -> EnvelopePoint:
    """Largest multiple ``s`` of the wrench ``direction`` the vehicle adds to ``base``.

    Parameters
    ----------
    params
        The Omav (an :class:`~omnispin.toolbox.omav.OmavParams` or its parameter vector).
    direction
        The wrench direction ``w_1 = (F, M)`` (6); ``s`` is in its units, so a unit force
        direction with zero torque gives the largest pure force along it [N].
    base
        The wrench ``w_0`` that must be produced as well (default zero), e.g. the hover
        force when asking for the torque available in hover.

    Returns
    -------
    EnvelopePoint

    Examples
    --------
    Twelve 8 N rotors lift at most 96 N with zero torque. Sideways along x, with zero torque
    (the lateral thrusts' yaw torques must cancel), four arms push with ``cos 30 deg`` of
    their 16 N, ``32 sqrt(3) = 55.43`` N, while the two arms along x are idle: kept at their
    idle thrust, they cost 0.01 N:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> up = max_wrench_along(omav, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    >>> round(up.scale, 6), up.arm_thrust.round(6).tolist()
    (96.0, [16.0, 16.0, 16.0, 16.0, 16.0, 16.0])
    >>> side = max_wrench_along(omav, np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    >>> round(side.relaxed_scale, 4), round(32 * float(np.sqrt(3)), 4), round(side.scale, 2)
    (55.4256, 55.4256, 55.42)
    >>> bool(np.all(side.arm_thrust >= 2 * omav.thrust_min - 1e-6))  # to the solver tolerance
    True

    The torque about z available while hovering level:

    >>> weight = omav.mass * omav.gravity
    >>> yaw = max_wrench_along(omav, np.array([0, 0, 0, 0, 0, 1.0]), base=np.array(
    ...     [0, 0, weight, 0, 0, 0]))
    >>> yaw.success, bool(yaw.scale > 0)
    (True, True)
    """
    p = parameter_vector(params)
    w_1 = np.asarray(direction, dtype=float).reshape(6)
    w_0 = np.zeros(6) if base is None else np.asarray(base, dtype=float).reshape(6)
    if not np.all(np.isfinite(w_1)) or not np.any(w_1):
        raise ValueError("direction: must be six finite numbers, not all zero")
    if not np.all(np.isfinite(w_0)):
        raise ValueError("base: must be six finite numbers")
    named = {name: float(p[PARAMETER.index(name)]) for name in PARAMETER.names}
    n_low, n_high, bounded = _sector_normals(named["tilt_min"], named["tilt_max"])
    idle = 2.0 * named["thrust_min"]
    middle = 0.5 * (named["tilt_min"] + named["tilt_max"]) if bounded else 0.0
    solver = envelope_solver()
    sector = 0.0 if bounded else -np.inf
    lbg = np.r_[np.zeros(6), np.full(N_ARMS, -np.inf), np.full(2 * N_ARMS, sector),
                np.full(N_ARMS, -np.inf)]  # fmt: skip
    ubg = np.r_[np.zeros(6), np.full(N_ARMS, (2.0 * named["thrust_max"]) ** 2),
                np.full(3 * N_ARMS, np.inf)]  # fmt: skip
    headings = np.zeros((N_ARMS, 2))
    held = np.zeros(N_ARMS, dtype=bool)
    # Every round starts from the least-squares decomposition of the base wrench: from the
    # last round's maximiser (arms at zero thrust on active bounds) ipopt can stall.
    start = np.r_[np.linalg.pinv(np.asarray(decomposed_matrix()(p))) @ w_0, 0.0]
    x = start
    relaxed = math.nan
    for _ in range(N_ARMS + 1):  # the relaxed problem, then at most one round per arm
        lbg[-N_ARMS:] = np.where(held, idle, -np.inf)
        result = solver(x0=start, p=np.r_[p, w_0, w_1, n_low, n_high, headings.ravel()],
                        lbg=lbg, ubg=ubg)  # fmt: skip
        success = bool(solver.stats()["success"])
        if not success:
            break
        x = np.asarray(result["x"]).ravel()
        if not held.any():
            relaxed = float(x[-1])
        pairs = x[:N_DECOMPOSED].reshape(N_ARMS, 2)
        thrust = np.hypot(pairs[:, 0], pairs[:, 1])
        below = (thrust < idle * (1.0 - 1e-6)) & ~held
        if not below.any():
            break
        for i in np.flatnonzero(below):
            # The arm's tilt in the last solution, inside the tilt range; the range's middle
            # when its thrust is too small to have a direction (solver noise).
            tilt = math.atan2(pairs[i, 1], pairs[i, 0]) if thrust[i] > 1e-3 * idle else middle
            if bounded:
                tilt = min(max(tilt, named["tilt_min"]), named["tilt_max"])
            headings[i] = (math.cos(tilt), math.sin(tilt))
        held |= below
    if success and held.any():
        # Polish: the exact idle bound |v_i| >= 2 f_min instead of the half-planes, from their
        # (feasible) solution; kept only if ipopt converges to a larger multiple.
        exact = lbg.copy()
        exact[6 : 6 + N_ARMS] = idle**2
        exact[-N_ARMS:] = -np.inf
        result = solver(x0=x, p=np.r_[p, w_0, w_1, n_low, n_high, headings.ravel()],
                        lbg=exact, ubg=ubg)  # fmt: skip
        polished = np.asarray(result["x"]).ravel()
        if solver.stats()["success"] and polished[-1] > x[-1]:
            x = polished
    v = x[:N_DECOMPOSED]
    return EnvelopePoint(
        scale=float(x[-1]) if success else math.nan,
        relaxed_scale=relaxed,
        decomposed=v,
        arm_thrust=np.hypot(v[0::2], v[1::2]),
        success=success,
    )


def sphere_directions(resolution_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A latitude-longitude grid of unit vectors.

    Parameters
    ----------
    resolution_deg
        Grid spacing in elevation and azimuth [deg]; must divide 90 (at most 90).

    Returns
    -------
    elevation_deg, azimuth_deg, directions
        The grid's elevations (from -90 to 90) and azimuths (from 0 to 360, both ends, so a
        map closes), and the unit vectors, shape ``(n_elevation, n_azimuth, 3)``.

    Examples
    --------
    >>> elevation, azimuth, d = sphere_directions(30.0)
    >>> elevation.tolist(), azimuth.tolist()[:3], d.shape
    ([-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0], [0.0, 30.0, 60.0], (7, 13, 3))
    >>> bool(np.allclose(np.linalg.norm(d, axis=-1), 1.0)), d[-1, 0].round(12).tolist()
    (True, [0.0, 0.0, 1.0])
    """
    steps = 90.0 / resolution_deg if resolution_deg > 0 else 0.0
    if not (steps >= 1 and abs(steps - round(steps)) < 1e-9):
        raise ValueError(f"resolution_deg: must divide 90, at most 90 (got {resolution_deg})")
    n = round(steps)
    elevation = np.linspace(-90.0, 90.0, 2 * n + 1)
    azimuth = np.linspace(0.0, 360.0, 4 * n + 1)
    el, az = np.meshgrid(np.radians(elevation), np.radians(azimuth), indexing="ij")
    directions = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    return elevation, azimuth, directions
