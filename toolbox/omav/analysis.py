"""Omav analysis: hover, linearisation, controllability and the wrench envelope.

The Omav's counterpart of :mod:`omnispin.toolbox.monospinner.analysis`. The Monospinner's
question is whether one moving part suffices to hover and to be controllable; the Omav's is
what its eighteen actuators buy (Part B1, section 1): "a full actuation wrench envelope (that
is, the ability of producing force and torque in arbitrary directions)" and hover "at
arbitrary attitudes". :func:`analyze` answers both for one vehicle:

* the **hover solution** at an attitude (level by default, :func:`hover_attitude` for a roll
  and a pitch): the hover wrench :func:`hover_wrench` allocated by the QP allocation (5.8)
  (:class:`~omnispin.solvers.allocation.QPAllocator`: least rotor effort within the thrust
  bounds);
* the **linearisation** of the rigid body (5.1) about it
  (:func:`omnispin.symbolic.omav.hover_linearization`), with the body wrench and with the 18
  actuators as input, the rank and singular values of the actuation map's Jacobian
  ``H = dh/du`` (5.2), and the PBH test of both pairs
  (:func:`omnispin.toolbox.controllability.pbh_test`);
* the **force envelope**: the largest force with zero torque along every body direction of a
  latitude-longitude grid (:func:`omnispin.solvers.wrench_envelope.max_wrench_along`); hover
  at an attitude needs the weight along the body-frame direction of ``e_z``, so the vehicle
  hovers at every attitude iff the smallest force of the envelope exceeds its weight;
* the **torque available in hover**: the largest torque about each body axis, both signs,
  while the hover force is produced.

:func:`trajectory_demand` asks the same of a reference trajectory: the wrench that flies it
exactly (:meth:`~omnispin.toolbox.omav.trajectories.Trajectory.feedforward_wrench`), how far
inside the envelope it stays (the largest multiple of it within the bounds), and what the
allocation (5.8) of it asks of the rotors and of the tilt servos, against their limits.

:func:`allocation_reach` asks how much of the envelope an allocator delivers: along random
force and torque directions, the largest fraction of the envelope it still allocates exactly.

:func:`analysis_summary` is the JSON object of ``omnispin omav analyze --json`` (keys in
``docs/cli.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.solvers.allocation import AllocationResult, PinvAllocator, QPAllocator, decomposed
from omnispin.solvers.wrench_envelope import EnvelopePoint, max_wrench_along, sphere_directions
from omnispin.symbolic.omav import ACTUATORS, ERROR_STATE, N_ACTUATORS, hover_linearization
from omnispin.symbolic.rotations import euler_ypr_matrix
from omnispin.toolbox.controllability import PBHResult, numerical_rank, pbh_test
from omnispin.toolbox.omav.control import matrix_to_quaternion
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.trajectories import Trajectory

__all__ = [
    "LEVEL",
    "hover_attitude",
    "ForceEnvelope",
    "OmavAnalysis",
    "OmavLinearization",
    "TrajectoryDemand",
    "allocation_reach",
    "analysis_summary",
    "analyze",
    "force_envelope",
    "hover_allocation",
    "hover_wrench",
    "linearize",
    "torque_in_hover",
    "trajectory_demand",
    "trajectory_summary",
]

#: The level attitude, the unit quaternion (w, x, y, z) of no rotation.
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def hover_attitude(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """The unit quaternion of a roll and a pitch, as the Omav's trajectories define them.

    ``R = R_ypr(roll, pitch, 0)^T`` (:func:`omnispin.symbolic.rotations.euler_ypr_matrix`,
    yaw zero: the hover wrench does not depend on the yaw).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> q = hover_attitude(np.radians(90.0), 0.0)  # on its side: the body y-axis up
    >>> hover_wrench(OmavParams.reference(), q)[:3].round(6) + 0.0
    array([ 0.  , 39.24,  0.  ])
    """
    rot = np.asarray(euler_ypr_matrix(float(roll_rad), float(pitch_rad), 0.0)).T
    return matrix_to_quaternion(rot)


def hover_wrench(params: OmavParams, q_bar: np.ndarray = LEVEL) -> np.ndarray:
    """The body wrench that holds the vehicle still at the attitude ``q_bar``.

    ``(m ||g|| R(q_bar)^T e_z, 0)``: the weight, carried along the body-frame direction of
    the inertial vertical.

    Examples
    --------
    Rolled by a quarter turn, the vehicle carries its weight along its body y-axis:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> rolled = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]
    >>> hover_wrench(OmavParams.reference(), rolled).round(6) + 0.0
    array([ 0.  , 39.24,  0.  ,  0.  ,  0.  ,  0.  ])
    """
    q = np.asarray(q_bar, dtype=float)
    return np.asarray(hover_linearization()(q, np.zeros(N_ACTUATORS), params.vector())[0]).ravel()


def hover_allocation(params: OmavParams, q_bar: np.ndarray = LEVEL) -> AllocationResult:
    """The hover solution at the attitude ``q_bar``: the hover wrench allocated by the QP (5.8).

    The least rotor effort within the thrust bounds (:class:`QPAllocator`); its ``status`` is
    ``"exact"`` when the vehicle can hover there.

    Examples
    --------
    Level, each of the twelve rotors carries a twelfth of the weight, the arms untilted:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> hover = hover_allocation(OmavParams.reference())
    >>> hover.status, hover.u[:12].round(3).tolist()[:3], bool(np.allclose(hover.u[12:], 0.0))
    ('exact', [3.27, 3.27, 3.27], True)
    """
    return QPAllocator(params)(hover_wrench(params, q_bar))


@dataclass(frozen=True)
class OmavLinearization:
    """The rigid body linearised about hover (state :data:`~omnispin.symbolic.omav.ERROR_STATE`).

    Attributes
    ----------
    q_bar
        The hover attitude.
    u_bar
        The hover solution's actuator command.
    W_bar
        The hover wrench [N, N m].
    A, B
        ``x_dot = A x + B dW``: the body wrench deviation as input (12 x 12, 12 x 6).
    H
        ``dh/du`` at ``u_bar`` (6 x 18), the actuation map's Jacobian (5.2).
    B_u
        ``B H``: the actuator deviation as input (12 x 18).

    Examples
    --------
    A body torque about z reaches the yaw rate through ``1 / I_zz`` and nothing else:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import ERROR_STATE
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> lin = linearize(omav, hover_allocation(omav).u)
    >>> column = lin.B[:, 5]  # M_z
    >>> round(float(column[ERROR_STATE["omega"]][2] * omav.inertia[2, 2]), 9)
    1.0
    >>> int(np.count_nonzero(np.abs(column) > 1e-12))
    1
    """

    q_bar: np.ndarray
    u_bar: np.ndarray
    W_bar: np.ndarray
    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    B_u: np.ndarray


def linearize(
    params: OmavParams, u_bar: np.ndarray, q_bar: np.ndarray = LEVEL
) -> OmavLinearization:
    """Linearise the rigid body (5.1) about hover at ``q_bar`` with the command ``u_bar``.

    Examples
    --------
    Every pole of hover is at zero: a body rate integrates into an attitude deviation, which
    tilts the hover force into an acceleration, which integrates into velocity and position,
    so ``A`` is nilpotent with the chain ``omega -> phi -> v -> p`` of length four
    (``A^4 = 0``, ``A^3 != 0``):

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> lin = linearize(omav, hover_allocation(omav).u)
    >>> A3 = np.linalg.matrix_power(lin.A, 3)
    >>> bool(np.allclose(A3 @ lin.A, 0.0)), bool(np.any(np.abs(A3) > 1e-9))
    (True, True)
    """
    out = hover_linearization()(
        q_bar=np.asarray(q_bar, dtype=float), u_bar=np.asarray(u_bar, dtype=float),
        p=params.vector(),
    )  # fmt: skip
    values = {name: np.asarray(value) for name, value in out.items()}
    return OmavLinearization(
        q_bar=np.asarray(q_bar, dtype=float),
        u_bar=np.asarray(u_bar, dtype=float),
        W_bar=values["W_bar"].ravel(),
        A=values["A"],
        B=values["B"],
        H=values["H"],
        B_u=values["B_u"],
    )


@dataclass(frozen=True)
class ForceEnvelope:
    """The largest force with zero torque along each body direction of a grid.

    Attributes
    ----------
    elevation_deg, azimuth_deg
        The grid (:func:`omnispin.solvers.wrench_envelope.sphere_directions`).
    directions
        Unit vectors in the body frame, shape ``(n_elevation, n_azimuth, 3)``.
    force_N
        The largest force found along each direction with every actuator bound kept [N]
        (:attr:`~omnispin.solvers.wrench_envelope.EnvelopePoint.scale`); NaN where none
        was found.
    relaxed_N
        The convex bound without the idle thrust [N]: the true envelope lies between
        ``force_N`` and ``relaxed_N``.
    weight_N
        ``m ||g||``.
    failures
        Number of distinct directions for which no force keeping every bound was found
        (:attr:`~omnispin.solvers.wrench_envelope.EnvelopePoint.scale` is NaN): none exists
        (arms that tilt little cannot push sideways with zero lift while their rotors
        idle), or the idle-thrust stages missed it (see ``relaxed_N``).

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> envelope = force_envelope(OmavParams.reference(), resolution_deg=45.0)
    >>> envelope.force_N.shape, envelope.failures
    ((5, 9), 0)
    >>> bool((envelope.force_N <= envelope.relaxed_N + 1e-6).all())  # the bound holds
    True
    """

    elevation_deg: np.ndarray
    azimuth_deg: np.ndarray
    directions: np.ndarray
    force_N: np.ndarray
    relaxed_N: np.ndarray
    weight_N: float
    failures: int

    @property
    def thrust_to_weight(self) -> np.ndarray:
        """``force_N / weight_N``: above 1 the vehicle hovers with that body axis up."""
        return self.force_N / self.weight_N

    def _extreme(self, pick: Any) -> tuple[float, np.ndarray]:
        flat = self.force_N.ravel()
        if np.all(np.isnan(flat)):
            return math.nan, self.directions.reshape(-1, 3)[0]
        i = int(pick(flat))
        return float(flat[i]), self.directions.reshape(-1, 3)[i]

    @property
    def minimum(self) -> tuple[float, np.ndarray]:
        """The smallest force of the grid [N] and its direction."""
        return self._extreme(np.nanargmin)

    @property
    def maximum(self) -> tuple[float, np.ndarray]:
        """The largest force of the grid [N] and its direction."""
        return self._extreme(np.nanargmax)

    @property
    def hover_fraction(self) -> float:
        """Fraction of the sphere's area whose direction can carry the weight.

        Each grid point stands for its share of its ring of latitude (the ring's area between
        the midpoints to its neighbours, the poles for their caps); the closing azimuth of 360
        degrees is not counted twice.
        """
        elevation = np.radians(self.elevation_deg)
        half = 0.5 * (elevation[1] - elevation[0])
        ring_area = np.sin(np.minimum(elevation + half, np.pi / 2)) - np.sin(
            np.maximum(elevation - half, -np.pi / 2)
        )
        carried = (self.force_N[:, :-1] >= self.weight_N).mean(axis=1)
        return float(np.sum(ring_area * carried) / np.sum(ring_area))

    @property
    def hovers_at_any_attitude(self) -> bool:
        """Whether every direction of the grid can carry the weight (NaN: it cannot)."""
        return bool(np.all(self.force_N >= self.weight_N))


def force_envelope(params: OmavParams, resolution_deg: float = 10.0) -> ForceEnvelope:
    """The largest force with zero torque along every direction of a grid (Part B1, sec. 1).

    Each distinct grid direction is one envelope problem
    (:func:`omnispin.solvers.wrench_envelope.max_wrench_along`); the poles and the closing
    azimuth are solved once.

    Examples
    --------
    The reference Omav lifts 96 N straight up or down and carries its 39 N weight along every
    body direction:

    >>> from omnispin.toolbox.omav import OmavParams
    >>> envelope = force_envelope(OmavParams.reference(), resolution_deg=30.0)
    >>> round(envelope.maximum[0], 3), envelope.hovers_at_any_attitude
    (96.0, True)
    """
    elevation, azimuth, directions = sphere_directions(resolution_deg)
    force = np.full(directions.shape[:2], np.nan)
    relaxed = np.full(directions.shape[:2], np.nan)
    failures = 0
    for i in range(len(elevation)):
        polar = i in (0, len(elevation) - 1)
        for j in range(len(azimuth) - 1):
            if polar and j > 0:
                force[i, j], relaxed[i, j] = force[i, 0], relaxed[i, 0]
                continue
            point = max_wrench_along(params, np.r_[directions[i, j], np.zeros(3)])
            force[i, j] = point.scale
            relaxed[i, j] = point.relaxed_scale
            failures += not point.success
        force[i, -1], relaxed[i, -1] = force[i, 0], relaxed[i, 0]
    return ForceEnvelope(
        elevation_deg=elevation,
        azimuth_deg=azimuth,
        directions=directions,
        force_N=force,
        relaxed_N=relaxed,
        weight_N=float(params.mass * params.gravity),
        failures=failures,
    )


def torque_in_hover(
    params: OmavParams, q_bar: np.ndarray = LEVEL
) -> dict[str, dict[str, EnvelopePoint]]:
    """The largest torque about each body axis, both signs, while hovering at ``q_bar``.

    Returns ``{"x": {"negative": point, "positive": point}, "y": ..., "z": ...}``; each
    point's ``scale`` is the torque's magnitude [N m].

    Examples
    --------
    The hexagon is symmetric under the half turn about the body x-axis, so the roll torque
    in hover is the same both ways:

    >>> from omnispin.toolbox.omav import OmavParams
    >>> roll = torque_in_hover(OmavParams.reference())["x"]
    >>> abs(roll["positive"].scale - roll["negative"].scale) < 1e-6
    True
    """
    base = hover_wrench(params, q_bar)
    out: dict[str, dict[str, EnvelopePoint]] = {}
    for k, axis in enumerate("xyz"):
        out[axis] = {}
        for name, sign in (("negative", -1.0), ("positive", 1.0)):
            direction = np.zeros(6)
            direction[3 + k] = sign
            out[axis][name] = max_wrench_along(params, direction, base=base)
    return out


def allocation_reach(
    params: OmavParams,
    allocator: Callable[[], Callable[[np.ndarray], AllocationResult]],
    n_directions: int = 20,
    seed: int = 0,
    bisections: int = 12,
) -> dict[str, np.ndarray]:
    """How much of the envelope an allocator delivers exactly, along random directions.

    For each of ``n_directions`` directions uniform on the sphere, the force direction (on no
    base wrench) and the torque direction on the hover wrench: the largest fraction of the
    envelope's ``scale`` (:func:`~omnispin.solvers.wrench_envelope.max_wrench_along`) at which
    a fresh allocator still returns ``"exact"``, found by bisection over ``[0, 1.05]``
    (``bisections`` halvings: a resolution of ``1.05 / 2**bisections``). An allocator that
    delivers the whole envelope gives fractions near 1 (the envelope's ``scale`` is a lower
    bound of the largest wrench, so they may exceed 1 slightly).

    Parameters
    ----------
    params
        The vehicle.
    allocator
        Builds a fresh allocator (no previous command), e.g. ``lambda: QPAllocator(params)``.
    n_directions, seed
        The number of random directions and their seed.
    bisections
        Halvings of the bisection.

    Returns
    -------
    dict
        ``"force"`` and ``"torque"``: the fractions, one per direction (NaN where the
        envelope has no point).

    Examples
    --------
    The pseudo-inverse allocation clips rather than redistributes: it reaches less of the
    envelope along a force direction than the QP, which is limited by its 24-gon (0.86 %):

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import PinvAllocator
    >>> omav = OmavParams.reference()
    >>> qp = allocation_reach(omav, lambda: QPAllocator(omav), n_directions=2)
    >>> pinv = allocation_reach(omav, lambda: PinvAllocator(omav), n_directions=2)
    >>> bool(np.all(qp["force"] > 0.98)), bool(np.all(pinv["force"] < qp["force"]))
    (True, True)
    """
    directions = np.random.default_rng(seed).normal(size=(int(n_directions), 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    weight = hover_wrench(params)
    out: dict[str, np.ndarray] = {}
    for kind in ("force", "torque"):
        fractions = []
        for d in directions:
            w = np.r_[d, np.zeros(3)] if kind == "force" else np.r_[np.zeros(3), d]
            base = np.zeros(6) if kind == "force" else weight
            scale = max_wrench_along(params, w, base=base).scale
            if not math.isfinite(scale):  # no envelope point along it: nothing to reach
                fractions.append(math.nan)
                continue
            lo, hi = 0.0, 1.05
            for _ in range(int(bisections)):
                mid = 0.5 * (lo + hi)
                if allocator()(base + mid * scale * w).status == "exact":
                    lo = mid
                else:
                    hi = mid
            fractions.append(lo)
        out[kind] = np.array(fractions)
    return out


@dataclass(frozen=True)
class OmavAnalysis:
    """Everything :func:`analyze` found for one vehicle.

    Attributes
    ----------
    params
        The vehicle.
    q_bar
        The hover attitude analysed.
    hover
        The hover solution there (:func:`hover_allocation`).
    linearization
        About that hover; None when the vehicle cannot hover there.
    wrench_pbh, actuator_pbh
        PBH tests of ``(A, B)`` and ``(A, B_u)``; None without hover.
    actuation_rank
        Numerical rank of ``H`` (6 when every wrench deviation is reachable); None without
        hover.
    actuation_singular_values
        Singular values of ``H``, largest first; None without hover.
    decomposed_condition_number
        Condition number of the decomposed allocation matrix ``A`` (5.8).
    envelope
        The force envelope.
    torque
        :func:`torque_in_hover` at ``q_bar``.

    Examples
    --------
    Hovering at 45 degrees of roll, the vehicle is still controllable through its actuators
    and has torque left about every axis:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams
    >>> q = hover_attitude(np.radians(45.0), 0.0)
    >>> analysis = analyze(OmavParams.reference(), resolution_deg=45.0, q_bar=q)
    >>> analysis.hover.status, analysis.actuator_pbh.controllable
    ('exact', True)
    >>> all(p.scale > 1.0 for points in analysis.torque.values() for p in points.values())
    True
    """

    params: OmavParams
    q_bar: np.ndarray
    hover: AllocationResult
    linearization: OmavLinearization | None
    wrench_pbh: PBHResult | None
    actuator_pbh: PBHResult | None
    actuation_rank: int | None
    actuation_singular_values: np.ndarray | None
    decomposed_condition_number: float
    envelope: ForceEnvelope
    torque: dict[str, dict[str, EnvelopePoint]]


def analyze(
    params: OmavParams, resolution_deg: float = 10.0, q_bar: np.ndarray = LEVEL
) -> OmavAnalysis:
    """Hover, linearisation, controllability and wrench envelope of one Omav.

    Parameters
    ----------
    params
        The vehicle.
    resolution_deg
        Grid spacing of the force envelope [deg]; must divide 90.
    q_bar
        The hover attitude of the hover solution, the linearisation and the torque in hover
        (default level; :func:`hover_attitude`). The force envelope does not depend on it.

    Returns
    -------
    OmavAnalysis

    Examples
    --------
    The reference Omav is controllable through its wrench and through its actuators, whose
    Jacobian has full rank, and it hovers at any attitude:

    >>> from omnispin.toolbox.omav import OmavParams
    >>> analysis = analyze(OmavParams.reference(), resolution_deg=30.0)
    >>> analysis.hover.status, analysis.actuation_rank
    ('exact', 6)
    >>> analysis.wrench_pbh.controllable, analysis.actuator_pbh.controllable
    (True, True)
    >>> analysis.envelope.hovers_at_any_attitude
    True
    """
    q_bar = np.asarray(q_bar, dtype=float)
    if q_bar.shape != (4,) or not np.isclose(np.linalg.norm(q_bar), 1.0, atol=1e-9):
        raise ValueError(f"q_bar: must be a unit quaternion (w, x, y, z) (got {q_bar})")
    hover = hover_allocation(params, q_bar)
    condition = float(np.linalg.cond(decomposed(params)))
    envelope = force_envelope(params, resolution_deg)
    torque = torque_in_hover(params, q_bar)
    if hover.status != "exact":
        return OmavAnalysis(params, q_bar, hover, None, None, None, None, None, condition,
                            envelope, torque)  # fmt: skip
    lin = linearize(params, hover.u, q_bar)
    rank, _ = numerical_rank(lin.H)
    return OmavAnalysis(
        params=params,
        q_bar=q_bar,
        hover=hover,
        linearization=lin,
        wrench_pbh=pbh_test(lin.A, lin.B),
        actuator_pbh=pbh_test(lin.A, lin.B_u),
        actuation_rank=rank,
        actuation_singular_values=np.linalg.svd(lin.H, compute_uv=False),
        decomposed_condition_number=condition,
        envelope=envelope,
        torque=torque,
    )


@dataclass(frozen=True)
class TrajectoryDemand:
    """What a reference trajectory asks of the vehicle's actuators, flown exactly.

    Attributes
    ----------
    name
        The trajectory's name.
    t
        Sample times [s] at the allocation rate.
    wrench
        The feedforward wrench at ``t`` (``(n, 6)`` [N, N m]).
    u
        Its pseudo-inverse allocation (5.8) (``(n, 18)``: rotor thrusts [N], tilts [rad]).
    statuses
        The allocation's status at each sample (``exact`` within every bound).
    tilt_rate
        The servos' rates the allocated tilts change at (``(n, 6)`` [rad/s]).
    margin_t, margin
        Times [s] (every ``margin_every``-th sample) and the largest multiple of the wrench
        there within every actuator bound
        (:func:`~omnispin.solvers.wrench_envelope.max_wrench_along`; above 1 the wrench is
        inside the envelope).
    params
        The vehicle.

    Examples
    --------
    The attitude figure-8 turns in place: its allocation's rotor thrusts sum to at least the
    weight at every sample (tilted arms spend some of it sideways):

    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> omav = OmavParams.reference()
    >>> demand = trajectory_demand(omav, trajectory("attitude8"), margin_every=100)
    >>> demand.u.shape[1], bool((demand.u[:, :12].sum(axis=1) >= 39.24 - 1e-9).all())
    (18, True)
    """

    name: str
    t: np.ndarray
    wrench: np.ndarray
    u: np.ndarray
    statuses: tuple[str, ...]
    tilt_rate: np.ndarray
    margin_t: np.ndarray
    margin: np.ndarray
    params: OmavParams

    @property
    def within_bounds(self) -> bool:
        """Every wrench inside the envelope, every allocation exact, every servo within its rate."""
        return bool(
            np.all(self.margin >= 1.0)
            and all(status == "exact" for status in self.statuses)
            and np.max(np.abs(self.tilt_rate)) <= self.params.tilt_rate_max
        )


def trajectory_demand(
    params: OmavParams, reference: Trajectory, rate_hz: float = 250.0, margin_every: int = 10
) -> TrajectoryDemand:
    """The feedforward wrench of a trajectory, its margin to the envelope and its allocation.

    The wrench that flies ``reference`` exactly
    (:meth:`~omnispin.toolbox.omav.trajectories.Trajectory.feedforward_wrench`), sampled at
    ``rate_hz`` (the controller's rate); allocated by the pseudo-inverse (5.8) without the
    servo rate limit, so that the tilt rates it asks are seen, not clipped; the servo rates by
    central differences of the unwrapped tilts; the wrench margin on every ``margin_every``-th
    sample (one convex problem each).

    Examples
    --------
    The pitching trajectory (60 degrees, Part B1 section 6) stays well inside the reference
    Omav's envelope and its servos' rate:

    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> omav = OmavParams.reference()
    >>> demand = trajectory_demand(omav, trajectory("pitch"), margin_every=25)
    >>> demand.within_bounds, bool(demand.margin.min() > 1.5)
    (True, True)
    >>> bool(abs(demand.tilt_rate).max() < omav.tilt_rate_max)
    True
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: must be > 0 (got {rate_hz})")
    if not (isinstance(margin_every, int) and margin_every >= 1):
        raise ValueError(f"margin_every: must be an integer >= 1 (got {margin_every!r})")
    t = np.arange(int(round(reference.duration_s * rate_hz)) + 1) / rate_hz
    wrench = reference.feedforward_wrench(params, t)
    allocator = PinvAllocator(params)
    results = [allocator(w) for w in wrench]
    u = np.array([r.u for r in results])
    tilts = np.unwrap(u[:, ACTUATORS["alpha"]], axis=0)
    tilt_rate = np.gradient(tilts, t, axis=0)
    picked = np.arange(0, t.size, margin_every)
    margin = np.array([max_wrench_along(params, wrench[k]).scale for k in picked])
    return TrajectoryDemand(
        name=reference.name,
        t=t,
        wrench=wrench,
        u=u,
        statuses=tuple(r.status for r in results),
        tilt_rate=tilt_rate,
        margin_t=t[picked],
        margin=margin,
        params=params,
    )


def trajectory_summary(demand: TrajectoryDemand) -> dict[str, Any]:
    """The ``trajectory`` object of ``omnispin omav analyze --trajectory NAME --json``.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> demand = trajectory_demand(OmavParams.reference(), trajectory("pitch"), margin_every=50)
    >>> summary = trajectory_summary(demand)
    >>> summary["name"], summary["within_bounds"], summary["allocation_statuses"]
    ('pitch', True, {'exact': 1730})
    """
    thrust = demand.u[:, ACTUATORS["f"]]
    rates = np.abs(demand.tilt_rate).max(axis=1)
    k = int(np.nanargmin(demand.margin))
    counts: dict[str, int] = {}
    for status in demand.statuses:
        counts[status] = counts.get(status, 0) + 1
    return {
        "name": demand.name,
        "duration_s": float(demand.t[-1]),
        "rate_hz": float(1.0 / (demand.t[1] - demand.t[0])),
        "wrench_margin_min": _finite(demand.margin[k]),
        "wrench_margin_at_s": float(demand.margin_t[k]),
        "rotor_thrust_max_N": float(thrust.max()),
        "rotor_thrust_min_N": float(thrust.min()),
        "tilt_rate_max_rad_s": float(rates.max()),
        "tilt_rate_max_at_s": float(demand.t[int(np.argmax(rates))]),
        "tilt_rate_limit_rad_s": float(demand.params.tilt_rate_max),
        "allocation_statuses": counts,
        "within_bounds": demand.within_bounds,
    }


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def analysis_summary(
    analysis: OmavAnalysis, demand: TrajectoryDemand | None = None
) -> dict[str, Any]:
    """The JSON object printed by ``omnispin omav analyze --json`` (keys in ``docs/cli.md``).

    ``demand`` (:func:`trajectory_demand`) fills its ``trajectory`` entry, None without.

    Examples
    --------
    >>> import json
    >>> from omnispin.toolbox.omav import OmavParams
    >>> summary = analysis_summary(analyze(OmavParams.reference(), resolution_deg=30.0))
    >>> summary["vehicle"], summary["hover"]["status"], summary["actuation_rank"]
    ('omav-reference', 'exact', 6)
    >>> json.loads(json.dumps(summary)) == summary
    True
    """
    hover = analysis.hover
    envelope = analysis.envelope
    weakest, weakest_direction = envelope.minimum
    strongest, strongest_direction = envelope.maximum
    lin = analysis.linearization
    return {
        "vehicle": analysis.params.name,
        "weight_N": envelope.weight_N,
        "hover": {
            "attitude_quaternion": analysis.q_bar.tolist(),
            "status": hover.status,
            "rotor_thrusts_N": hover.u[ACTUATORS["f"]].tolist(),
            "tilt_deg": np.degrees(hover.u[ACTUATORS["alpha"]]).tolist(),
            "wrench": hover.wrench_achieved.tolist(),
        },
        "state": list(ERROR_STATE.names),
        "wrench_controllable": None if lin is None else analysis.wrench_pbh.controllable,
        "actuator_controllable": None if lin is None else analysis.actuator_pbh.controllable,
        "actuation_rank": analysis.actuation_rank,
        "actuation_singular_values": (
            None if lin is None else analysis.actuation_singular_values.tolist()
        ),
        "decomposed_condition_number": analysis.decomposed_condition_number,
        "force_envelope": {
            "resolution_deg": float(envelope.elevation_deg[1] - envelope.elevation_deg[0]),
            "min_N": _finite(weakest),
            "min_direction": weakest_direction.tolist(),
            "max_N": _finite(strongest),
            "max_direction": strongest_direction.tolist(),
            "min_thrust_to_weight": _finite(weakest / envelope.weight_N),
            "hover_at_any_attitude": envelope.hovers_at_any_attitude,
            "hover_fraction": envelope.hover_fraction,
            "max_relaxation_gap_N": _finite(np.nanmax(envelope.relaxed_N - envelope.force_N)),
            "unresolved_directions": envelope.failures,
        },
        "torque_in_hover_N_m": {
            axis: {sign: _finite(point.scale) for sign, point in points.items()}
            for axis, points in analysis.torque.items()
        },
        "trajectory": None if demand is None else trajectory_summary(demand),
    }
