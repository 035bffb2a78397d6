"""Trajectory-tracking NMPC of the Omav as a controller block of the closed loop.

:class:`NMPCController` is a controller of :mod:`omnispin.toolbox.loop`,
``controller(reference, estimate, dt) -> W_des``, for the Python loop of
:func:`omnispin.toolbox.omav.simulate`. It is built with the :class:`Trajectory` it tracks,
because the NMPC needs the reference over its horizon, not only the current sample: it counts
its calls since :meth:`NMPCController.reset` (which the loop calls when a flight starts), so the
time of call ``k`` is ``k dt``, the loop's own clock, and samples the trajectory at
``k dt + j h`` for the nodes ``j = 0..N``. The state estimate becomes the NMPC's state
``(p, v, q, omega)``. The solver (:mod:`omnispin.solvers.omav_nmpc`) is

* ``backend="c"`` -- the generated C real-time iteration
  (:mod:`omnispin.solvers.omav_nmpc_codegen`), the default and what a flight computer runs;
* ``backend="casadi"`` -- the same real-time iteration in CasADi's virtual machine;
* ``backend="ipopt"`` -- ipopt to convergence at every call (slow; a reference).

``solve_every`` > 1 solves only at every ``solve_every``-th call and holds the command in
between (a lower MPC rate). With ``gp_model`` the learned mismatch's mean is part of the
prediction model (GP-NMPC): the command is the wrench whose *produced* wrench
``W + mu(W)`` tracks the reference, so no separate compensator is needed.

:func:`own_model_sequence` flies the CasADi real-time iteration on its own prediction model:
the deterministic sequence on which ``omnispin omav nmpc-codegen`` checks the generated C.

Examples
--------
>>> from omnispin.toolbox.omav import NMPCController, OmavParams, simulate, trajectory
>>> from omnispin.toolbox.omav import tracking_errors
>>> omav, eight = OmavParams.reference(), trajectory("figure8")
>>> nmpc = NMPCController(omav, eight, backend="casadi")
>>> log = simulate(omav, eight, controller=nmpc, duration_s=0.2)
>>> max(tracking_errors(log)["attitude_rms_deg"]) < 0.5
True
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers.omav_nmpc import (
    NMPCProblem,
    NMPCSettings,
    NMPCSolver,
    ipopt_solver,
    nmpc_problem,
    rti_solver,
)
from omnispin.solvers.omav_nmpc_codegen import CompiledNMPC
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.omav import STATE
from omnispin.symbolic.omav_loop import ESTIMATE, REFERENCE
from omnispin.toolbox.omav.control import Estimate, Reference, matrix_to_quaternion
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.trajectories import Trajectory, trajectory

__all__ = ["BACKENDS", "START_OFFSET", "NMPCController", "estimate_state", "own_model_sequence"]

#: Offset of the first state from the reference's start: position [m], velocity [m/s].
START_OFFSET: dict[str, tuple[float, float, float]] = {
    "p": (0.1, -0.05, 0.08),
    "v": (0.2, 0.0, -0.1),
}

BACKENDS: tuple[str, ...] = ("c", "casadi", "ipopt")


def estimate_state(estimate: Estimate, previous_q: np.ndarray | None = None) -> np.ndarray:
    """The rigid-body state ``(p, v, q, omega)`` of an estimate.

    The quaternion's sign is chosen on the side of ``previous_q`` (the prediction it replaces),
    so the NMPC's warm start never sees the sign flip of the double cover.

    Examples
    --------
    Turned by almost 180 degrees about z the quaternion is nearly ``(0, 0, 0, 1)``; after a
    prediction on the other side of the double cover, the same attitude comes out negated:

    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from omnispin.symbolic.omav import STATE
    >>> turned = Rotation.from_rotvec([0.0, 0.0, 0.999 * np.pi]).as_matrix()
    >>> estimate = Estimate(np.array([1.0, 2.0, 3.0]), np.zeros(3), turned, np.zeros(3))
    >>> x = STATE.split(estimate_state(estimate))
    >>> x["p"].tolist(), x["q"].round(4).tolist()
    ([1.0, 2.0, 3.0], [0.0016, 0.0, 0.0, 1.0])
    >>> flipped = STATE.split(estimate_state(estimate, previous_q=np.array([0.0, 0.0, 0.0, -1.0])))
    >>> bool(np.array_equal(flipped["q"], -x["q"]))
    True
    """
    q = matrix_to_quaternion(estimate.rotation)
    if previous_q is not None and float(np.dot(q, previous_q)) < 0.0:
        q = -q
    return STATE.pack(p=estimate.position, v=estimate.velocity, q=q, omega=estimate.omega)


class NMPCController:
    """The NMPC of :mod:`omnispin.solvers.omav_nmpc` as a controller block (see the module).

    It replaces the geometric controller (5.4)-(5.7): its output is the desired wrench
    ``W_des^B``; with ``gp_model`` the prediction model is ``W + mu(W)``, the GP mean (5.12)
    added as in (5.10).

    Parameters
    ----------
    params
        The vehicle (the prediction model's parameters).
    trajectory
        The reference the loop flies; sampled over the horizon.
    settings
        Horizon, weights and bounds (:class:`NMPCSettings`).
    gp_model
        The learned mismatch added to the prediction model, or ``None``.
    backend
        ``"c"``, ``"casadi"`` or ``"ipopt"``.
    solve_every
        Solve at every ``solve_every``-th call and hold the command in between.

    Raises
    ------
    ParameterError
        If ``backend`` is not one of ``"c"``, ``"casadi"``, ``"ipopt"`` or ``solve_every`` is
        not an integer >= 1.

    Attributes
    ----------
    solve_times : list of float
        Wall-clock seconds of every solver call since :meth:`reset` (around the call).
    statuses : list of str
        The solver's status of every call: a name of
        :data:`~omnispin.solvers.omav_nmpc_codegen.NMPC_STATUS` for the real-time iteration
        (``"c"``: the C status; ``"casadi"``: the same names, from the Python real-time
        iteration, :class:`~omnispin.solvers.omav_nmpc.NMPCSolver`), ipopt's for ipopt.
    solver
        The solver: :class:`~omnispin.solvers.omav_nmpc_codegen.CompiledNMPC` or
        :class:`~omnispin.solvers.omav_nmpc.NMPCSolver`.

    Examples
    --------
    At rest on the start of the pitching trajectory (one second of hover), one real-time
    iteration in CasADi commands the hover wrench:

    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> omav, pitch = OmavParams.reference(), trajectory("pitch")
    >>> nmpc = NMPCController(omav, pitch, backend="casadi")
    >>> ref = pitch.sample(0.0)
    >>> wrench = nmpc(ref, Estimate(ref.position, ref.velocity, ref.rotation, ref.omega), 0.004)
    >>> (wrench.round(3) + 0.0).tolist(), nmpc.statuses
    ([0.0, 0.0, 39.24, 0.0, 0.0, 0.0], ['ok'])
    >>> nmpc.references(0.0).shape  # the horizon's N + 1 reference samples
    (16, 24)
    >>> NMPCController(omav, pitch, backend="gpu")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: backend: must be one of c, casadi, ipopt (got 'gpu')
    """

    def __init__(
        self,
        params: OmavParams,
        trajectory: Trajectory,
        settings: NMPCSettings | None = None,
        *,
        gp_model: GPModel | None = None,
        backend: str = "c",
        solve_every: int = 1,
    ) -> None:
        if backend not in BACKENDS:
            raise ParameterError("backend", f"must be one of {', '.join(BACKENDS)} "
                                 f"(got {backend!r})")  # fmt: skip
        if isinstance(solve_every, bool) or not isinstance(solve_every, int) or solve_every < 1:
            raise ParameterError("solve_every", f"must be an integer >= 1 (got {solve_every!r})")
        self.params = params
        self.trajectory = trajectory
        self.backend = backend
        self.solve_every = solve_every
        self.problem: NMPCProblem = nmpc_problem(params, settings, gp_model)
        self.settings = self.problem.settings
        n = self.settings.horizon_steps
        self._offsets = np.arange(n + 1) * self.settings.step_s
        self._samples = trajectory.loop_function().map(n + 1)
        if backend == "c":
            self.solver: Any = CompiledNMPC(self.problem)
        else:
            build = rti_solver if backend == "casadi" else ipopt_solver
            self.solver = NMPCSolver(self.problem, build(self.problem))
        self.reset()

    def reset(self) -> None:
        """Restart the clock and forget the warm start (called when a flight starts)."""
        self.steps = 0
        self.solve_times: list[float] = []
        self.statuses: list[str] = []
        self._wrench: np.ndarray | None = None
        self.solver.reset()

    def references(self, t: float) -> np.ndarray:
        """The reference samples at ``t + j h``, ``j = 0..N``: (N+1, 24), REFERENCE layout."""
        theta = ca.repmat(ca.DM(self.trajectory.theta), 1, self._offsets.size)
        out = self._samples(ca.DM(t + self._offsets).T, theta)
        return np.vstack([np.asarray(o) for o in out]).T

    def _previous_q(self) -> np.ndarray | None:
        """The quaternion of the warm start's first node (``None`` before the first solve)."""
        warm = self.solver.warm if self.backend == "c" else self.solver.w is not None
        if not warm:
            return None
        return self.solver.w[self.problem.variables["x0"]][STATE["q"]]

    def __call__(self, reference: Reference, estimate: Estimate | np.ndarray,
                 dt: float) -> np.ndarray:  # fmt: skip
        """The wrench command ``W_des^B`` for this control step (``dt``: the control period).

        ``reference`` is not used (the controller samples its own trajectory over the
        horizon); ``estimate`` is an :class:`Estimate` or its vector (layout
        :data:`~omnispin.symbolic.omav_loop.ESTIMATE`).
        """
        if not isinstance(estimate, Estimate):
            vector = np.asarray(estimate, dtype=float).ravel()
            if vector.size != ESTIMATE.size:
                raise ParameterError("estimate", f"must be an Estimate or its {ESTIMATE.size} "
                                     f"entries {ESTIMATE.names} (got {vector.size})")  # fmt: skip
            estimate = Estimate.from_vector(vector)
        t = self.steps * dt
        self.steps += 1
        if self._wrench is not None and (self.steps - 1) % self.solve_every:
            return self._wrench.copy()
        x0 = estimate_state(estimate, self._previous_q())
        refs = self.references(t)
        start = time.perf_counter()
        if self.backend == "c":
            status, wrench = self.solver.solve(x0, refs)
        else:
            solution = self.solver.solve(x0, refs)
            status, wrench = solution.status, solution.wrench
        self.solve_times.append(time.perf_counter() - start)
        self.statuses.append(status)
        self._wrench = np.asarray(wrench, dtype=float).copy()
        return self._wrench.copy()


def own_model_sequence(
    problem: NMPCProblem, reference: str | Trajectory, steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """The CasADi real-time iteration flying its own prediction model along a trajectory.

    From a state :data:`START_OFFSET` off the reference's start, each call's wrench command is
    held over one shooting interval ``h`` of the prediction model (``NMPCProblem.interval``)
    and the references are sampled at ``t_k + j h`` with ``t_k = k h``: a deterministic
    sequence of states and references to replay through the generated C
    (``omnispin omav nmpc-codegen``).

    Parameters
    ----------
    problem
        The NLP.
    reference
        The reference trajectory, or the name of one of
        :data:`~omnispin.toolbox.omav.trajectories.TRAJECTORIES`.
    steps
        Number of calls ``K``.

    Returns
    -------
    tuple
        States ``(K, 13)``, references ``(K, N+1, 24)``, wrench commands ``(K, 6)`` and the
        statuses of the ``K`` calls.

    Examples
    --------
    Twenty calls (0.8 s) of the default NMPC (15 intervals of 40 ms) on the figure-8: every
    state is the prediction model's step from the previous one under its command, each
    call's horizon starts one interval later, and the position error shrinks from the start
    offset of 0.137 m to under 2 cm:

    >>> import numpy as np
    >>> from omnispin.solvers.omav_nmpc import nmpc_problem
    >>> from omnispin.symbolic.omav import STATE
    >>> from omnispin.symbolic.omav_loop import REFERENCE
    >>> from omnispin.toolbox.omav import OmavParams
    >>> problem = nmpc_problem(OmavParams.reference())
    >>> states, refs, wrenches, statuses = own_model_sequence(problem, "figure8", 20)
    >>> states.shape, refs.shape, wrenches.shape, set(statuses)
    ((20, 13), (20, 16, 24), (20, 6), {'ok'})
    >>> steps = [np.asarray(problem.interval(x, w)).ravel() for x, w in zip(states, wrenches)]
    >>> bool(np.allclose(steps[:-1], states[1:])), bool(np.allclose(refs[1:, 0], refs[:-1, 1]))
    (True, True)
    >>> error = np.linalg.norm(states[:, STATE["p"]] - refs[:, 0, REFERENCE["p"]], axis=1)
    >>> round(float(error[0]), 3), bool(error[-1] < 0.02)
    (0.137, True)
    """
    if isinstance(reference, str):
        reference = trajectory(reference)
    h = problem.settings.step_s
    n = problem.settings.horizon_steps
    start = REFERENCE.split(reference.sample(0.0).vector())
    x = STATE.pack(p=start["p"] + np.array(START_OFFSET["p"]),
                   v=start["v"] + np.array(START_OFFSET["v"]),
                   q=matrix_to_quaternion(start["R"].reshape(3, 3, order="F")),
                   omega=start["omega"])  # fmt: skip
    solver = NMPCSolver(problem, rti_solver(problem))
    states, references, wrenches, statuses = [], [], [], []
    for k in range(steps):
        refs = np.array([reference.sample((k + j) * h).vector() for j in range(n + 1)])
        solution = solver.solve(x, refs)
        states.append(x)
        references.append(refs)
        wrenches.append(solution.wrench)
        statuses.append(solution.status)
        x = np.asarray(problem.interval(x, solution.wrench)).ravel()
    return np.array(states), np.array(references), np.array(wrenches), statuses
