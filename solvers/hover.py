"""Relaxed hover solutions of the Monospinner, (4.9)-(4.12), by multi-start Newton.

The hover conditions are four equations in the four unknowns ``(Omega, omega_BE^B)``. They are
solved with CasADi's Newton rootfinder from a fixed set of starting points in one mapped call;
every distinct converged root is reported, and the physical one is chosen by
:func:`select_physical`. Having no hover solution is a normal outcome in design space (the
hatched region of Fig. 4.6): :class:`HoverSolution` then has ``exists == False`` and a reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.monospinner import (
    HOVER_BLOCKS,
    HOVER_LAYOUT,
    N_PARAMETERS,
    PARAMETER_LAYOUT,
    hover_residual,
)

__all__ = [
    "CONVERGENCE_TOL",
    "DISTINCT_TOL",
    "START_SCALES",
    "HoverCandidate",
    "HoverSolution",
    "classify_roots",
    "multistart_function",
    "select_physical",
    "solve_hover",
    "solve_hover_batch",
    "start_directions",
    "starting_points",
]

_MASS, _GRAVITY, _KAPPA_F = (PARAMETER_LAYOUT.index(n) for n in ("mass", "gravity", "kappa_f"))
_OMEGA, _R_B = HOVER_LAYOUT.index("Omega"), HOVER_LAYOUT.index("r_B")
_RATES = HOVER_BLOCKS["omega"]

#: A root is converged when every residual is below this, relative to m||g|| (force) and
#: m||g|| * 1 m (torque).
CONVERGENCE_TOL = 1e-9
#: Two roots are the same when their body rates differ by less than this fraction of |omega|.
DISTINCT_TOL = 1e-6


@dataclass(frozen=True)
class HoverCandidate:
    """One converged root of the hover conditions.

    Examples
    --------
    The reference Monospinner's hover: the thrust is ``kappa_f (Omega - r_B)^2`` and the
    residual is below the convergence tolerance:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust).chosen
    >>> hover.physical, hover.within_thrust_limit, round(hover.thrust, 2)
    (True, True, 2.12)
    >>> w_p = hover.prop_speed - hover.omega_body[2]  # propeller speed relative to the air
    >>> bool(np.isclose(vehicle.thrust_coefficient * w_p**2, hover.thrust))
    True
    >>> hover.residual <= CONVERGENCE_TOL * vehicle.mass * vehicle.gravity
    True
    """

    prop_speed: float  #: Omega, propeller speed relative to the body [rad/s]
    omega_body: np.ndarray  #: omega_BE^B [rad/s]
    thrust: float  #: f_P [N]
    residual: float  #: max |residual| [N or N m]
    physical: bool  #: positive thrust, turning the right way, upward thrust component
    within_thrust_limit: bool  #: thrust <= the vehicle's maximum thrust


@dataclass(frozen=True)
class HoverSolution:
    """Outcome of the hover search: the chosen solution, if any, and every root found.

    Examples
    --------
    The reference Monospinner at twice its mass would need more than its maximum thrust:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> heavy = vehicle.replace(mass=2 * vehicle.mass)
    >>> hover = solve_hover(heavy.vector(), heavy.drag_law, heavy.max_thrust)
    >>> hover.exists, hover.reason
    (False, 'every physical root needs more than the maximum thrust 2.8267 N')
    >>> hover.thrust
    Traceback (most recent call last):
    ...
    ValueError: no hover solution: every physical root needs more than the maximum thrust 2.8267 N
    """

    exists: bool
    reason: str
    candidates: tuple[HoverCandidate, ...] = field(default_factory=tuple)
    chosen: HoverCandidate | None = None

    @property
    def omega_body(self) -> np.ndarray:
        """Hover body rates of the chosen solution."""
        return self._chosen().omega_body

    @property
    def thrust(self) -> float:
        """Hover thrust of the chosen solution."""
        return self._chosen().thrust

    @property
    def prop_speed(self) -> float:
        """Propeller speed relative to the body of the chosen solution."""
        return self._chosen().prop_speed

    def _chosen(self) -> HoverCandidate:
        if self.chosen is None:
            raise ValueError(f"no hover solution: {self.reason}")
        return self.chosen


def start_directions(n: int = 12) -> np.ndarray:
    """Unit vectors spread over the upper hemisphere (a Fibonacci lattice), shape (3, n).

    Examples
    --------
    >>> import numpy as np
    >>> d = start_directions()
    >>> d.shape, bool(np.allclose(np.linalg.norm(d, axis=0), 1.0))
    ((3, 12), True)
    >>> bool(np.all((d[2] > 0.1) & (d[2] < 1.0)))  # an upward component, never vertical
    True
    >>> start_directions(5).shape
    (3, 5)
    """
    k = np.arange(n) + 0.5
    z = 1.0 - 0.9 * k / n  # z in (0.1, 1): the thrust must have an upward component
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    rho = np.sqrt(1.0 - z**2)
    return np.vstack([rho * np.cos(phi), rho * np.sin(phi), z])


#: Multiples of the yaw-balance rate estimate used as starting magnitudes.
START_SCALES = (0.6, 1.0, 1.6)


@cache
def multistart_function(drag_law: str, n_starts: int) -> ca.Function:
    """Mapped Newton solve: ``(Z0 [4 x n], p) -> (Z [4 x n], RES [4 x n])``.

    Examples
    --------
    Three starts of the reference Monospinner converge to its hover, ``Omega = 664.14 rad/s``
    and ``omega_BE^B = (6.62, -2.01, 24.67) rad/s``, with residuals below the tolerance:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> newton = multistart_function(vehicle.drag_law, 3)
    >>> newton.size_in(0), newton is multistart_function(vehicle.drag_law, 3)  # cached
    ((4, 3), True)
    >>> z, res = (np.asarray(a) for a in newton(starting_points(p)[:, :3], p))
    >>> z[:, 0].round(2), bool(np.allclose(z, z[:, :1]))
    (array([664.14,   6.62,  -2.01,  24.67]), True)
    >>> bool(np.abs(res).max() <= CONVERGENCE_TOL * vehicle.mass * vehicle.gravity)
    True
    """
    residual = hover_residual(drag_law)
    newton = ca.rootfinder(
        "hover_newton",
        "fast_newton",
        residual,
        {"error_on_fail": False, "max_iter": 40, "abstol": 1e-13, "abstolStep": 1e-13},
    )
    z0 = ca.MX.sym("z0", HOVER_LAYOUT.size)
    p = ca.MX.sym("p", N_PARAMETERS)
    z = newton(z0, p)
    single = ca.Function("hover_single", [z0, p], [z, residual(z, p)])
    return single.map("hover_multistart", "serial", n_starts, [1], [])


def starting_points(p: np.ndarray) -> np.ndarray:
    """Starting points (4 x n) for the hover search of the vehicle with parameters ``p``.

    The body-rate magnitude is estimated from the yaw balance ``kappa m g = K_zz |omega|^2``
    (the propeller torque balanced by the drag about z) and combined with the directions of
    :func:`start_directions`; the propeller speed from ``f_P = m g``. One more start spins about
    the propeller axis at that magnitude: the hover of a vehicle whose thrust passes through
    the centre of mass (case 3 of section 3.2), whose basin the hemisphere's starts can all
    miss when another hover exists.

    Examples
    --------
    Three magnitudes of twelve directions and the spin about the propeller axis; every start's
    propeller speed relative to the air gives the thrust ``kappa_f w_P^2 = m g``:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> z0 = starting_points(vehicle.vector())  # rows (Omega, p_B, q_B, r_B)
    >>> z0.shape, z0[1:3, -1].tolist()
    ((4, 37), [0.0, 0.0])
    >>> w_p = z0[0] - z0[3]  # propeller speed relative to the air, Omega - r_B
    >>> bool(np.allclose(vehicle.thrust_coefficient * w_p**2, vehicle.mass * vehicle.gravity))
    True
    """
    names = ("mass", "kappa", "kappa_f", "gravity", "K_d_zz")
    mass, kappa, kappa_f, gravity, k_zz = (p[PARAMETER_LAYOUT.index(n)] for n in names)
    k_zz = max(k_zz, 1e-12)
    magnitude = np.sqrt(max(kappa, 1e-6) * mass * gravity / k_zz)
    dirs = start_directions()
    axis = np.array([[0.0], [0.0], [magnitude]])  # n_P^B = e_z
    rates = np.hstack([*(s * magnitude * dirs for s in START_SCALES), axis])
    w_p = np.sqrt(mass * gravity / kappa_f)
    return np.vstack([rates[2] + w_p, rates])  # (Omega, omega_BE^B), HOVER_UNKNOWNS


def classify_roots(
    z: np.ndarray, res: np.ndarray, p: np.ndarray, max_thrust: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised root tests of the selection rule (see :func:`select_physical`).

    Parameters
    ----------
    z, res
        Newton results and residuals, shape (4, ...) (any trailing shape).
    p
        Parameter vectors, shape (N_PARAMETERS,) or (N_PARAMETERS, ...) broadcasting against
        the trailing shape.
    max_thrust
        Maximum thrust [N] or ``None``.

    Returns
    -------
    converged, physical, within_limit, thrust : ndarray
        Masks (trailing shape) and the thrust of each root.

    Examples
    --------
    The Newton results of the reference Monospinner's starting points: the usable root of
    least thrust is the hover thrust (4.61), 2.12 N.

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> p = vehicle.vector()
    >>> z0 = starting_points(p)
    >>> z, res = (np.asarray(a) for a in multistart_function(vehicle.drag_law, z0.shape[1])(z0, p))
    >>> converged, physical, within, thrust = classify_roots(z, res, p, vehicle.max_thrust)
    >>> converged.shape, bool(converged.all())
    ((37,), True)
    >>> round(float(thrust[converged & physical & within].min()), 2)
    2.12
    """
    scale = p[_MASS] * p[_GRAVITY]  # m ||g||
    with np.errstate(invalid="ignore"):
        converged = np.all(np.isfinite(z), axis=0) & np.all(np.isfinite(res), axis=0)
        converged &= np.max(np.abs(res), axis=0) / scale <= CONVERGENCE_TOL
        r_B = z[_R_B]
        w_p = z[_OMEGA] - r_B
        thrust = p[_KAPPA_F] * w_p * np.abs(w_p)
        physical = (thrust > 0.0) & (r_B > 0.0)
        within = np.ones_like(converged) if max_thrust is None else thrust <= max_thrust
    return converged, physical, within, thrust


def select_physical(candidates: list[HoverCandidate]) -> HoverCandidate | None:
    """The documented selection rule for the hover solution.

    A candidate is *physical* if its thrust is positive (the propeller turns in its designed
    sense relative to the air, ``Omega > r_B``) and its thrust has an upward component
    (``n_P . omega > 0``, implied by (4.11) with positive thrust). Among the physical
    candidates within the thrust limit, the one with the smallest thrust is chosen: it leaves
    the largest control margin. Returns ``None`` when there is none.

    Examples
    --------
    The reference Monospinner's roots: two with negative thrust, one above the maximum
    thrust; the remaining one is the hover solution.

    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> [(c.physical, c.within_thrust_limit) for c in hover.candidates]
    [(False, True), (False, True), (True, True), (True, False)]
    >>> select_physical(list(hover.candidates)) is hover.chosen
    True
    >>> select_physical([]) is None
    True
    """
    usable = [c for c in candidates if c.physical and c.within_thrust_limit]
    return min(usable, key=lambda c: c.thrust) if usable else None


def solve_hover(
    p: np.ndarray, drag_law: str = "norm", max_thrust: float | None = None
) -> HoverSolution:
    """Find the relaxed hover solutions (4.11)-(4.12) of one vehicle.

    Parameters
    ----------
    p
        Parameter vector, layout :data:`omnispin.symbolic.monospinner.PARAMETERS`.
    drag_law
        Airframe drag law, see :data:`omnispin.symbolic.monospinner.DRAG_LAWS`.
    max_thrust
        Maximum propeller thrust [N]; ``None`` means unlimited.

    Returns
    -------
    HoverSolution
        All distinct converged roots and the one chosen by :func:`select_physical`.

    Examples
    --------
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> hover = solve_hover(vehicle.vector(), vehicle.drag_law, vehicle.max_thrust)
    >>> hover.exists, round(hover.thrust, 2)  # (4.61): 2.12 N
    (True, 2.12)
    >>> hover.omega_body.round(2)  # omega_BE^B (4.60): (6.62, -2.04, 24.69) rad/s
    array([ 6.62, -2.01, 24.67])
    >>> sum(c.physical for c in hover.candidates) >= 1
    True
    """
    p = np.asarray(p, dtype=float).ravel()
    z0 = starting_points(p)
    z, res = (np.asarray(a) for a in multistart_function(drag_law, z0.shape[1])(z0, p))
    converged, physical, within, thrust = classify_roots(z, res, p, max_thrust)
    candidates: list[HoverCandidate] = []
    for k in np.flatnonzero(converged):
        omega = z[_RATES, k]
        if any(
            np.linalg.norm(omega - c.omega_body) <= DISTINCT_TOL * np.linalg.norm(omega)
            for c in candidates
        ):
            continue
        candidates.append(
            HoverCandidate(
                prop_speed=float(z[_OMEGA, k]),
                omega_body=omega,
                thrust=float(thrust[k]),
                residual=float(np.max(np.abs(res[:, k]))),
                physical=bool(physical[k]),
                within_thrust_limit=bool(within[k]),
            )
        )
    candidates.sort(key=lambda c: c.thrust)
    chosen = select_physical(candidates)
    if chosen is not None:
        return HoverSolution(True, "ok", tuple(candidates), chosen)
    if not candidates:
        reason = "no root of the hover conditions (4.11)-(4.12) found"
    elif not any(c.physical for c in candidates):
        reason = "roots found, but none with positive upward thrust"
    else:
        reason = f"every physical root needs more than the maximum thrust {max_thrust:g} N"
    return HoverSolution(False, reason, tuple(candidates), None)


def solve_hover_batch(
    p: np.ndarray, drag_law: str = "norm", max_thrust: float | None = None
) -> tuple[list[np.ndarray | None], list[str]]:
    """Hover body rates of many vehicles, chosen exactly as :func:`solve_hover` chooses them.

    The same starting points and Newton solves run for all vehicles in one mapped CasADi call,
    and :func:`classify_roots` with the rule of :func:`select_physical` picks each vehicle's
    root. Vehicles without one are passed to :func:`solve_hover` for its diagnosis.

    Parameters
    ----------
    p
        Parameter vectors, shape (N, N_PARAMETERS), an array or anything NumPy converts to one.
    drag_law, max_thrust
        As for :func:`solve_hover`.

    Returns
    -------
    roots : list
        ``omega_BE^B`` (3,) of each vehicle's hover solution, or ``None``.
    reasons : list of str
        ``"ok"`` or :class:`HoverSolution`'s reason.

    Raises
    ------
    ParameterError
        If ``p`` is not of shape (N, N_PARAMETERS).

    Examples
    --------
    The reference Monospinner and the same vehicle at twice its mass, in one call:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> vehicle = MonospinnerParams.reference()
    >>> heavy = vehicle.replace(mass=2 * vehicle.mass)
    >>> p = np.vstack([vehicle.vector(), heavy.vector()])
    >>> roots, reasons = solve_hover_batch(p, vehicle.drag_law, vehicle.max_thrust)
    >>> roots[0].round(2), roots[1]  # the first as solve_hover's: (6.62, -2.01, 24.67) rad/s
    (array([ 6.62, -2.01, 24.67]), None)
    >>> reasons
    ['ok', 'every physical root needs more than the maximum thrust 2.8267 N']
    >>> solve_hover_batch(vehicle.vector())
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: p: must have shape (N, 18) (got (18,))
    """
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != N_PARAMETERS:
        raise ParameterError("p", f"must have shape (N, {N_PARAMETERS}) (got {p.shape})")
    n = p.shape[0]
    z0 = np.hstack([starting_points(pk) for pk in p])
    n_starts = z0.shape[1] // n
    solve = _mapped_multistart(drag_law, n_starts, n)
    z, res = (np.asarray(a).reshape(HOVER_LAYOUT.size, n, n_starts) for a in solve(z0, p.T))
    converged, physical, within, thrust = classify_roots(z, res, p.T[:, :, None], max_thrust)
    usable = converged & physical & within
    roots: list[np.ndarray | None] = []
    reasons: list[str] = []
    for k in range(n):
        if usable[k].any():
            best = np.argmin(np.where(usable[k], thrust[k], np.inf))
            roots.append(z[_RATES, k, best].copy())
            reasons.append("ok")
        else:
            sol = solve_hover(p[k], drag_law, max_thrust)
            roots.append(sol.omega_body if sol.exists else None)
            reasons.append(sol.reason)
    return roots, reasons


@cache
def _mapped_multistart(drag_law: str, n_starts: int, n_vehicles: int) -> ca.Function:
    """:func:`multistart_function` mapped over vehicles (built once per grid size)."""
    return multistart_function(drag_law, n_starts).map(n_vehicles)
