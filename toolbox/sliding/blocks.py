"""Aerial sliding as blocks of the Omav's closed loop (:func:`omnispin.toolbox.omav.simulate`).

The simplified simulator of section 3.4 (:mod:`omnispin.toolbox.sliding.simulation`) is
where the policy is trained; the same contact model, impedance law and policy also plug into
the Omav's full loop (estimator, allocation, true actuator plant), so one loop serves every
capability:

* :class:`ContactDisturbance` -- the wall's contact wrench (7.2)-(7.3) on the end effector,
  the loop's disturbance ``w_dist`` (CasADi block ``(t, x, state, params) -> (w_dist,
  state_next)``);
* :class:`ImpedanceController` -- the variable impedance controller (7.6)-(7.8) with a gain
  policy (a :class:`~omnispin.toolbox.sliding.controllers.StudentPolicy`) or constant gains,
  the loop's controller (CasADi block ``(reference, estimate, state, params) -> (W_des,
  state_next)``);
* :func:`sliding_reference` -- the sliding task's reference as an Omav trajectory: the tip a
  penetration ``delta`` behind the nominal wall (7.10), the pole normal to it.
* :class:`FlightCodeImpedanceController` -- the same controller with its gain schedule in the
  generated flight C (:mod:`omnispin.solvers.sliding_codegen`), a Python block: software in
  the loop.

**Contact force in the Omav loop.** The Omav loop's measurement has no force-torque channel,
so the controller's friction and normal-force inputs come from a momentum observer: the
contact force in E is ``m (v_k - v_{k-1}) / dt + m g e_z - F_{k-1}^E`` from the estimated
velocity and the previous force command (the estimator's velocity integrates the
accelerometer, which feels the contact force), low-pass filtered like the sensor in the
simplified simulator. This is an estimate, noisier and later than the sensor; the impedance
law and the policy are the same Functions as in training.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers.sliding_codegen import CompiledGainSchedule
from omnispin.symbolic.contact import CONTACT, N_CONTACT, N_MAP, contact_wrench
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.impedance import (
    ADAPTED_GAINS,
    IMPEDANCE_MODEL,
    SCHEDULE_PARAMETERS,
    SCHEDULE_STATE,
    SCHEDULED_GAINS,
    adapted_stiffness,
    impedance_law,
    schedule_expressions,
)
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import N_STATES
from omnispin.symbolic.omav_loop import ESTIMATE, REFERENCE
from omnispin.symbolic.rotations import vee
from omnispin.toolbox.loop import BlockRunner, CasadiBlock
from omnispin.toolbox.omav.control import Estimate, Reference
from omnispin.toolbox.omav.trajectories import Trajectory as OmavTrajectory
from omnispin.toolbox.sliding.controllers import StudentPolicy, constant_action
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import (
    ENV,
    ENV_BLOCKS,
    NORMAL_AXIS,
    PITCH_AXIS,
    SLIDE_AXIS,
    Trajectory,
    env_vector,
    policy_measurements,
    schedule_parameters,
    tip_reference,
)

__all__ = [
    "CONTACT_PARAMETERS",
    "IMPEDANCE_PARAMETERS",
    "IMPEDANCE_STATE",
    "OBSERVER_STATE",
    "ContactDisturbance",
    "FlightCodeImpedanceController",
    "ImpedanceController",
    "sliding_reference",
]

#: Parameters of the contact disturbance block: the lever ``r_end - r_com`` in B, the surface
#: map and the contact model (layout :data:`omnispin.symbolic.contact.CONTACT`).
CONTACT_PARAMETERS = Layout(("lever", 3), ("map", N_MAP), ("contact", N_CONTACT))
#: Parameters of the impedance controller block: the gain schedule's
#: (:data:`~omnispin.symbolic.impedance.SCHEDULE_PARAMETERS`, at the loop's control period), the
#: constant stiffness, the controller's model, the sliding direction, the control period and
#: the constant action (without a policy).
IMPEDANCE_PARAMETERS = Layout(
    *((name, SCHEDULE_PARAMETERS.width(name)) for name in SCHEDULE_PARAMETERS.names),
    ("k", 6), "mass", ("inertia", 3), "gravity", "direction", "dt", ("action", 2),
)  # fmt: skip
#: The contact-force observer's state: the previous velocity estimate and force command, a
#: started flag.
OBSERVER_STATE = Layout(("v_prev", 3), ("force_prev", 3), "started")
#: State of the impedance controller block: the gain schedule's
#: (:data:`~omnispin.symbolic.impedance.SCHEDULE_STATE`: the input filters, the filtered
#: gains), then the observer's (:data:`OBSERVER_STATE`).
IMPEDANCE_STATE = Layout(
    *((name, SCHEDULE_STATE.width(name)) for name in SCHEDULE_STATE.names),
    *((name, OBSERVER_STATE.width(name)) for name in OBSERVER_STATE.names),
)  # fmt: skip

#: Entries of the sliding ENV vector that define the reference (one Function, many flights).
_REFERENCE_ENTRIES = (
    "tip_y0", "tip_z0", "direction", "speed", "approach_distance", "delta", "t_approach",
    "t_settle", "t_accel", "lever_nom_x", "lever_nom_y", "lever_nom_z",
)  # fmt: skip


def _reference_function() -> ca.Function:
    t = ca.SX.sym("t")
    theta = ca.SX.sym("theta", len(_REFERENCE_ENTRIES))
    e = {name: theta[i] for i, name in enumerate(_REFERENCE_ENTRIES)}
    tip, d1, d2 = tip_reference(t, e)
    lever = ca.vertcat(e["lever_nom_x"], e["lever_nom_y"], e["lever_nom_z"])
    zero = ca.SX.zeros(3)
    # dense outputs: the compiled batch records outputs by their nonzeros
    outputs = [ca.densify(v) for v in (tip - lever, d1, d2, ca.vec(ca.SX.eye(3)), zero, zero)]
    return ca.Function(
        "omav_trajectory_sliding", [t, theta], outputs,
        ["t", "theta"], ["p", "v", "a", "R", "omega", "omega_dot"],
    )  # fmt: skip


def sliding_reference(
    params: SlidingParams, trajectory: Trajectory | None = None, duration_s: float | None = None
) -> OmavTrajectory:
    """The sliding task (approach, contact, slide) as a reference of the Omav loop.

    The centre of mass follows the tip reference of the simplified simulator (the tip
    ``delta`` behind the nominal wall ``x = 0``, (7.10)) minus the nominal lever, with the body
    axes on the world's (the pole along the wall's normal).

    Examples
    --------
    >>> from omnispin.toolbox.sliding.blocks import sliding_reference
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sp = SlidingParams.reference()
    >>> ref = sliding_reference(sp)
    >>> start = ref.sample(0.0).position  # the tip 0.15 m in front of the wall
    >>> [round(float(v), 2) for v in start + sp.lever]
    [-0.15, 0.0, 1.0]
    """
    env = dict(zip(ENV, env_vector(params, trajectory or Trajectory()), strict=True))
    theta = np.array([env[name] for name in _REFERENCE_ENTRIES])
    duration = duration_s or (params.approach_time + params.settle_time + params.slide_time)
    return OmavTrajectory("sliding", float(duration), _reference_function(), theta)


def _contact_block_function() -> ca.Function:
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", N_STATES)
    state = ca.SX.sym("state", 0)
    params = ca.SX.sym("params", CONTACT_PARAMETERS.size)
    c = CONTACT_PARAMETERS.split(params)
    w = contact_wrench()(x, c["lever"], c["map"], c["contact"])[0]
    return ca.Function(
        "sliding_contact_disturbance", [t, x, state, params], [w, state],
        ["t", "x", "state", "params"], ["w_dist", "state_next"],
    )  # fmt: skip


class ContactDisturbance:
    """The contact wrench of a mapped wall on the pole's tip, as the Omav loop's disturbance.

    Parameters
    ----------
    params
        Sliding parameters (lever, contact stiffness and damping, stick regularisation).
    surface_map
        Map vector of the wall (:mod:`omnispin.toolbox.sliding.surfaces`).
    dt
        The loop's RK4 step [s] (bounds the stick regularisation of the friction law).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.contact import flat_map
    >>> from omnispin.toolbox.sliding.blocks import ContactDisturbance
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sp = SlidingParams.reference()
    >>> wall = ContactDisturbance(sp, flat_map(0.3), dt=0.002)
    >>> x = np.r_[np.array([0.001, 0.0, 1.0]) - sp.lever, np.zeros(3), 1.0, np.zeros(6)]
    >>> (np.round(wall(0.0, x), 3) + 0.0).tolist()  # pressed 1 mm in: 5 N back, r x f
    [-5.0, 0.0, 0.0, 0.0, -0.15, 0.0]
    """

    def __init__(self, params: SlidingParams, surface_map: np.ndarray, dt: float) -> None:
        env = dict(zip(ENV, env_vector(params), strict=True))
        env["contact_dt"] = dt
        contact = np.array([env[f"contact_{name}"] for name in CONTACT])
        self.block = CasadiBlock(
            _contact_block_function(),
            params=CONTACT_PARAMETERS.pack(
                lever=params.lever, map=np.asarray(surface_map, float), contact=contact
            ),
        )
        self.runner = BlockRunner(self.block)

    def casadi_block(self) -> CasadiBlock:
        """The disturbance as a CasADi block (no state)."""
        return self.block

    def reset(self) -> None:
        """Nothing to reset (stateless)."""

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        """Contact wrench ``(f^B, r x f^B)`` on the vehicle in state ``state``."""
        return self.runner(t, state)[0]


def _errors(ref: ca.SX, est: ca.SX) -> dict[str, ca.SX]:
    """Attitude, rates and the tracking errors of (7.8) from the loop's reference and estimate."""
    r, e = REFERENCE.split(ref), ESTIMATE.split(est)
    rot, rot_ref = ca.reshape(e["R"], 3, 3), ca.reshape(r["R"], 3, 3)
    err = ca.mtimes(rot_ref.T, rot)
    omega = e["omega"]
    return {
        "rot": rot, "omega": omega, "e_p": e["p"] - r["p"], "e_v": e["v"] - r["v"],
        "e_r": 0.5 * vee(err - err.T),
        "e_w": omega - ca.mtimes(ca.mtimes(rot.T, rot_ref), r["omega"]), "a_ref": r["a"],
        "v": e["v"],
    }  # fmt: skip


@cache
def _measurement_function() -> ca.Function:
    """The gain schedule's six measurements, unfiltered, with the contact-force observer.

    ``(reference, estimate, observer, params) -> measurement`` (layouts :data:`OBSERVER_STATE`,
    :data:`IMPEDANCE_PARAMETERS`, :data:`~omnispin.symbolic.impedance.SCHEDULE_MEASUREMENT`).
    The contact force in E is ``m (v_k - v_(k-1)) / dt + m g e_z - F_(k-1)^E`` (zero at the
    first call).
    """
    ref = ca.SX.sym("reference", REFERENCE.size)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    observer = ca.SX.sym("observer", OBSERVER_STATE.size)
    params = ca.SX.sym("params", IMPEDANCE_PARAMETERS.size)
    o, c, x = OBSERVER_STATE.split(observer), IMPEDANCE_PARAMETERS.split(params), _errors(ref, est)
    mass = c["mass"]
    observed = (mass * (x["v"] - o["v_prev"]) / c["dt"] + mass * ca.vertcat(0.0, 0.0, c["gravity"])
                - o["force_prev"])  # fmt: skip
    observed = ca.if_else(o["started"], observed, ca.SX.zeros(3))
    d = c["direction"]
    z = policy_measurements(x["omega"][PITCH_AXIS], x["e_r"], x["e_p"], x["v"],
                            -d * observed[SLIDE_AXIS], -observed[NORMAL_AXIS], d)  # fmt: skip
    return ca.Function(
        "sliding_schedule_measurement", [ref, est, observer, params], [z],
        ["reference", "estimate", "observer", "params"], ["measurement"],
    )  # fmt: skip


@cache
def _law_function() -> ca.Function:
    """The impedance law (7.8) with the adapted stiffness, and the observer's next state.

    ``(reference, estimate, k_adapted, params) -> (W_des, observer_next)``: ``k_adapted`` the
    stiffness of the adapted axes (the gain schedule's ``k``), the other axes at the constant
    stiffness of ``params``.
    """
    ref = ca.SX.sym("reference", REFERENCE.size)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    adapted = ca.SX.sym("k_adapted", ADAPTED_GAINS.size)
    params = ca.SX.sym("params", IMPEDANCE_PARAMETERS.size)
    c, x = IMPEDANCE_PARAMETERS.split(params), _errors(ref, est)
    k = adapted_stiffness(c["k"], adapted)  # (7.6)
    wrench, force_e = impedance_law(x["rot"], x["omega"], x["e_p"], x["e_v"], x["e_r"], x["e_w"],
                                    x["a_ref"], k, c["zeta"],
                                    IMPEDANCE_MODEL.vertcat(c))  # (7.8); fmt: skip
    observer_next = OBSERVER_STATE.vertcat({"v_prev": x["v"], "force_prev": force_e,
                                            "started": 1.0})  # fmt: skip
    return ca.Function("sliding_impedance_law", [ref, est, adapted, params],
                       [wrench, observer_next],
                       ["reference", "estimate", "k_adapted", "params"],
                       ["W_des", "observer_next"])  # fmt: skip


def _impedance_block_function(policy: ca.Function | None) -> ca.Function:
    """The controller block (7.6)-(7.8) with the gain policy ``policy`` (or constant gains).

    The measurements (:func:`_measurement_function`), the gain schedule of section 3.6
    (:func:`~omnispin.symbolic.impedance.schedule_expressions`, as the flight code's) and the
    law (:func:`_law_function`).
    """
    ref = ca.SX.sym("reference", REFERENCE.size)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    state = ca.SX.sym("state", IMPEDANCE_STATE.size)
    params = ca.SX.sym("params", IMPEDANCE_PARAMETERS.size)
    s, c = IMPEDANCE_STATE.split(state), IMPEDANCE_PARAMETERS.split(params)
    observer = OBSERVER_STATE.vertcat(s)
    measurement = _measurement_function()(ref, est, observer, params)
    gains, schedule_next, _ = schedule_expressions(
        measurement, SCHEDULE_STATE.vertcat(s), SCHEDULE_PARAMETERS.vertcat(c),
        (lambda z: c["action"]) if policy is None else policy,
    )  # fmt: skip
    wrench, observer_next = _law_function()(ref, est, gains[SCHEDULED_GAINS["k"]], params)
    state_next = ca.vertcat(schedule_next, observer_next)
    name = "sliding_impedance" if policy is None else f"sliding_impedance_{policy.name()}"
    return ca.Function(
        name, [ref, est, state, params], [wrench, state_next],
        ["reference", "estimate", "state", "params"], ["W_des", "state_next"],
    )  # fmt: skip


class ImpedanceController:
    """The variable impedance controller (7.6)-(7.8) as the Omav loop's controller.

    Parameters
    ----------
    params
        Sliding parameters (gain ranges, constant gains, damping ratio, filters, the
        controller's model of the vehicle).
    policy
        The gain policy ``pi(z)``; ``None`` for constant gains ``gains``.
    gains
        Constant ``(k_t, k_a)`` [1/s^2] when there is no policy (default: the baseline, the
        constant normal and pitch gains of ``params``).
    trajectory
        The sliding line (its direction orients the measurements; default up from z = 1 m).
    training
        ``False`` (default) applies the deployment slew-rate limit of section 3.6.

    Raises
    ------
    ParameterError
        If a constant gain lies outside its gain range (``gains.k_t``, ``gains.k_a``).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.omav.control import Estimate
    >>> from omnispin.toolbox.sliding.blocks import ImpedanceController, sliding_reference
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sp = SlidingParams.reference()
    >>> ref = sliding_reference(sp).sample(0.0)
    >>> on_ref = Estimate(ref.position, ref.velocity, ref.rotation, ref.omega)
    >>> np.round(ImpedanceController(sp)(ref, on_ref, 0.005), 3).tolist()  # hover
    [0.0, 0.0, 44.145, 0.0, 0.0, 0.0]
    """

    def __init__(
        self,
        params: SlidingParams,
        policy: StudentPolicy | None = None,
        gains: tuple[float, float] | None = None,
        trajectory: Trajectory | None = None,
        training: bool = False,
    ) -> None:
        self.params, self.policy, self.training = params, policy, training
        self.trajectory = trajectory or Trajectory()
        vector = env_vector(params, self.trajectory, training)
        env = dict(zip(ENV, vector, strict=True))
        if gains is not None and np.size(gains) != 2:
            raise ParameterError("gains", f"must be the two stiffnesses (k_t, k_a) (got "
                                 f"{np.size(gains)} values)")  # fmt: skip
        k_t, k_a = gains or (params.translational_gains[0], params.angular_gains[1])
        self.action = constant_action(params, k_t, k_a)
        self._env, self._gains = env, ENV_BLOCKS.split(vector)["gains"]
        self._function = _impedance_block_function(None if policy is None else policy.casadi())
        self._runners: dict[float, BlockRunner] = {}
        self.reset()

    def parameters(self, dt: float) -> np.ndarray:
        """The block's parameters (:data:`IMPEDANCE_PARAMETERS`) for a control period ``dt``."""
        e, sp = self._env, self.params
        schedule = SCHEDULE_PARAMETERS.split(schedule_parameters(sp, self.training, dt))
        return IMPEDANCE_PARAMETERS.pack(
            schedule, k=self._gains, mass=sp.mass, inertia=np.diag(sp.inertia),
            gravity=e["model_gravity"], direction=e["direction"], dt=dt, action=self.action,
        )  # fmt: skip

    def initial_state(self) -> np.ndarray:
        """The block's state at the start (:data:`IMPEDANCE_STATE`).

        Filters and observer at zero, the filtered gains at the constant action or, with a
        policy, at the middle of each range (as the flight code's reset).
        """
        state0 = np.zeros(IMPEDANCE_STATE.size)
        state0[IMPEDANCE_STATE["action_f"]] = self.action if self.policy is None else 0.5
        return state0

    def casadi_block(self, dt: float) -> CasadiBlock:
        """The controller as a CasADi block for a control period of ``dt`` seconds."""
        return CasadiBlock(self._function, self.initial_state(), self.parameters(dt))

    def compiled(self) -> FlightCodeImpedanceController:
        """The controller with its gain schedule as generated, compiled flight C.

        Raises
        ------
        ParameterError
            Without a policy: constant gains have no schedule to generate.
        """
        if self.policy is None:
            raise ParameterError("policy", "must be given: constant gains have no gain "
                                 "schedule to generate")  # fmt: skip
        return FlightCodeImpedanceController(self.params, self.policy, self.trajectory,
                                             self.training)  # fmt: skip

    def reset(self) -> None:
        """Restore the filters and the observer."""
        self._runners.clear()

    def __call__(self, reference: Reference, estimate: Estimate, dt: float) -> np.ndarray:
        """Desired wrench ``W_des^B`` for the estimated state."""
        runner = self._runners.get(dt)
        if runner is None:
            runner = self._runners[dt] = BlockRunner(self.casadi_block(dt))
        (wrench,) = runner(reference.vector(), estimate.vector())
        return wrench

    @property
    def state(self) -> dict[str, Any]:
        """The block's state (filters, observer, gains) by name, of the latest period used."""
        if not self._runners:
            return IMPEDANCE_STATE.split(self.casadi_block(self.params.control_period).state0)
        return IMPEDANCE_STATE.split(next(reversed(self._runners.values())).state)


class FlightCodeImpedanceController:
    """The impedance controller with its gain schedule running as the generated flight C.

    Software in the loop: every control period the block's measurements (the contact-force
    observer of :class:`ImpedanceController`) go into the compiled ``omnispin_sliding_step``
    (:class:`~omnispin.solvers.sliding_codegen.CompiledGainSchedule`: the C that
    ``omnispin omav sliding-codegen`` writes, built with the flight warnings as errors), and the
    impedance law (7.8) uses the stiffness it returns. A Python block only: the compiled batch
    flies the CasADi form of the same schedule, :class:`ImpedanceController`.

    Parameters
    ----------
    params
        Sliding parameters, as for :class:`ImpedanceController`.
    policy
        The trained gain policy.
    trajectory, training
        As for :class:`ImpedanceController`.

    Attributes
    ----------
    statuses : list of str
        The C's status name of every call since the last :meth:`reset`.
    """

    def __init__(
        self,
        params: SlidingParams,
        policy: StudentPolicy,
        trajectory: Trajectory | None = None,
        training: bool = False,
    ) -> None:
        self.policy = policy
        self.block = ImpedanceController(params, policy, trajectory=trajectory, training=training)
        self._schedules: dict[float, tuple[CompiledGainSchedule, np.ndarray]] = {}
        self._dt: float | None = None
        self.reset()

    def reset(self) -> None:
        """Reset the C's state (filters, filtered gains) and the observer."""
        self._observer = np.zeros(OBSERVER_STATE.size)
        self.statuses: list[str] = []
        for schedule, _ in self._schedules.values():
            schedule.reset()

    def _schedule(self, dt: float) -> tuple[CompiledGainSchedule, np.ndarray]:
        if dt not in self._schedules:
            values = self.block.parameters(dt)
            schedule = CompiledGainSchedule(
                self.policy.casadi(), SCHEDULE_PARAMETERS.pack(IMPEDANCE_PARAMETERS.split(values))
            )
            self._schedules[dt] = (schedule, values)
        self._dt = dt
        return self._schedules[dt]

    def __call__(self, reference: Reference, estimate: Estimate, dt: float) -> np.ndarray:
        """Desired wrench ``W_des^B`` for the estimated state, the gains from the C."""
        schedule, values = self._schedule(dt)
        ref, est = reference.vector(), estimate.vector()
        measurement = _measurement_function()(ref, est, self._observer, values)
        status, gains = schedule.step(np.asarray(measurement).ravel())
        self.statuses.append(status)
        wrench, observer = _law_function()(ref, est, gains[SCHEDULED_GAINS["k"]], values)
        self._observer = np.asarray(observer).ravel()
        return np.asarray(wrench).ravel()

    @property
    def state(self) -> dict[str, Any]:
        """The C's state and the observer's by name (:data:`IMPEDANCE_STATE`)."""
        if self._dt is None:
            return IMPEDANCE_STATE.split(self.block.initial_state())
        schedule = self._schedules[self._dt][0].state
        return IMPEDANCE_STATE.split(np.r_[schedule, self._observer])
