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

**Contact force in the Omav loop.** The Omav loop's measurement has no force-torque channel,
so the controller's friction and normal-force inputs come from a momentum observer: the
contact force in E is ``m (v_k - v_{k-1}) / dt + m g e_z - F_{k-1}^E`` from the estimated
velocity and the previous force command (the estimator's velocity integrates the
accelerometer, which feels the contact force), low-pass filtered like the sensor in the
simplified simulator. This is an estimate, noisier and later than the sensor; the impedance
law and the policy are the same Functions as in training.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from omnispin.symbolic.contact import CONTACT, N_CONTACT, N_MAP, contact_wrench
from omnispin.symbolic.impedance import (
    IMPEDANCE_MODEL,
    filtered_action,
    impedance_law,
    low_pass,
    variable_stiffness,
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
    tip_reference,
)

__all__ = [
    "CONTACT_PARAMETERS",
    "IMPEDANCE_PARAMETERS",
    "IMPEDANCE_STATE",
    "ContactDisturbance",
    "ImpedanceController",
    "sliding_reference",
]

#: Parameters of the contact disturbance block: the lever ``r_end - r_com`` in B, the surface
#: map and the contact model (layout :data:`omnispin.symbolic.contact.CONTACT`).
CONTACT_PARAMETERS = Layout(("lever", 3), ("map", N_MAP), ("contact", N_CONTACT))
#: Parameters of the impedance controller block.
IMPEDANCE_PARAMETERS = Layout(
    "k_min_t", "k_max_t", "k_min_a", "k_max_a", ("k", 6), "zeta", "mass", ("inertia", 3),
    "gravity", "alpha_in", "alpha_out", "slew", "direction", "dt", ("action", 2),
)  # fmt: skip
#: State of the impedance controller block: input filters, the contact-force observer, the
#: filtered gains, the previous velocity estimate and force command, a started flag.
IMPEDANCE_STATE = Layout(
    "pitch_rate_f", ("force_f", 3), ("action_f", 2), ("v_prev", 3), ("force_prev", 3),
    "started",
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


def _impedance_block_function(policy: ca.Function | None) -> ca.Function:
    """The controller block (7.6)-(7.8) with the gain policy ``policy`` (or constant gains)."""
    ref = ca.SX.sym("reference", REFERENCE.size)
    est = ca.SX.sym("estimate", ESTIMATE.size)
    state = ca.SX.sym("state", IMPEDANCE_STATE.size)
    params = ca.SX.sym("params", IMPEDANCE_PARAMETERS.size)
    r, e = REFERENCE.split(ref), ESTIMATE.split(est)
    s, c = IMPEDANCE_STATE.split(state), IMPEDANCE_PARAMETERS.split(params)
    rot, rot_ref = ca.reshape(e["R"], 3, 3), ca.reshape(r["R"], 3, 3)
    model = IMPEDANCE_MODEL.vertcat(c)
    mass, gravity = c["mass"], c["gravity"]
    e_p, e_v = e["p"] - r["p"], e["v"] - r["v"]
    err = ca.mtimes(rot_ref.T, rot)
    e_r = 0.5 * vee(err - err.T)
    omega = e["omega"]
    e_w = omega - ca.mtimes(ca.mtimes(rot.T, rot_ref), r["omega"])
    # the measurements of section 4.1, filtered as the sensor's in the simplified simulator
    gz = ca.vertcat(0.0, 0.0, gravity)
    observed = mass * (e["v"] - s["v_prev"]) / c["dt"] + mass * gz - s["force_prev"]
    observed = ca.if_else(s["started"], observed, ca.SX.zeros(3))
    alpha = c["alpha_in"]
    force_f = low_pass(s["force_f"], observed, alpha)
    pitch_rate_f = low_pass(s["pitch_rate_f"], omega[PITCH_AXIS], alpha)
    d = c["direction"]
    z = policy_measurements(pitch_rate_f, e_r, e_p, e["v"], -d * force_f[SLIDE_AXIS],
                            -force_f[NORMAL_AXIS], d)  # fmt: skip
    a = c["action"] if policy is None else policy(z)
    a_f = filtered_action(a, s["action_f"], c["alpha_out"], c["slew"])  # section 3.6
    k = variable_stiffness(c["k"], a_f, ca.vertcat(c["k_min_t"], c["k_min_a"]),
                           ca.vertcat(c["k_max_t"], c["k_max_a"]))  # (7.6); fmt: skip
    wrench, force_e = impedance_law(rot, omega, e_p, e_v, e_r, e_w, r["a"], k, c["zeta"], model)
    state_next = IMPEDANCE_STATE.vertcat({
        "pitch_rate_f": pitch_rate_f, "force_f": force_f, "action_f": a_f, "v_prev": e["v"],
        "force_prev": force_e, "started": 1.0,
    })  # fmt: skip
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
        self.params, self.policy = params, policy
        vector = env_vector(params, trajectory or Trajectory(), training)
        env = dict(zip(ENV, vector, strict=True))
        k_t, k_a = gains or (params.translational_gains[0], params.angular_gains[1])
        self.action = constant_action(params, k_t, k_a)
        self._env, self._gains = env, ENV_BLOCKS.split(vector)["gains"]
        self._function = _impedance_block_function(None if policy is None else policy.casadi())
        self._runners: dict[float, BlockRunner] = {}
        self.reset()

    def casadi_block(self, dt: float) -> CasadiBlock:
        """The controller as a CasADi block for a control period of ``dt`` seconds."""
        e, sp = self._env, self.params
        values = IMPEDANCE_PARAMETERS.pack(
            k_min_t=e["k_min_t"], k_max_t=e["k_max_t"], k_min_a=e["k_min_a"],
            k_max_a=e["k_max_a"],
            k=self._gains,
            zeta=e["zeta"], mass=sp.mass, inertia=np.diag(sp.inertia), gravity=e["model_gravity"],
            alpha_in=dt / (sp.input_time_constant + dt),
            alpha_out=dt / (sp.output_time_constant + dt),
            slew=e["slew"] / sp.control_period * dt, direction=e["direction"], dt=dt,
            action=self.action,
        )  # fmt: skip
        state0 = np.zeros(IMPEDANCE_STATE.size)
        state0[IMPEDANCE_STATE["action_f"]] = self.action if self.policy is None else 0.5
        return CasadiBlock(self._function, state0, values)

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
