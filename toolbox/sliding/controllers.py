"""Gain-adaptation blocks of the variable impedance controller (thesis Part C sections 3.2-3.5).

Each block maps the policy's measurements ``z`` (and, for the teacher, the privileged
information) of a batch to the normalised gains ``a = pi(z)`` in [0, 1]^2 (normal
translational, pitch), which (7.6) turns into stiffness. Every block is a Python callable
``block(z, priv) -> a`` (arrays of shape (6, n), (6, n) -> (2, n)) with ``reset(n)``:

* :class:`ConstantGains` -- the baseline impedance controller (7.4) with constant gains;
* :class:`HandcraftedTeacher` -- the teacher with privileged information of section 3.5;
* :class:`ScheduledTeacher` -- a parametrised gain schedule on the same privileged
  information, whose parameters a policy search (:func:`omnispin.toolbox.sliding.learning.
  search_teacher`) fits to the reward (7.12): the "RL-trained" teacher of section 3.5;
* :class:`StudentPolicy` -- the learned policy ``pi*(z)`` (7.13), a NumPy evaluation of the
  network of :mod:`omnispin.symbolic.policy`, with its CasADi Function form
  (:meth:`StudentPolicy.casadi`) for the compiled simulator and C code.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
from omnispin.solvers.codegen import generate_c
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.policy import (
    HIDDEN,
    LEAKY_SLOPE,
    layer_shapes,
    n_weights,
    policy_function,
)
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import PRIVILEGED
from scipy.special import expit

__all__ = [
    "MU_PIVOT",
    "SCHEDULE",
    "ConstantGains",
    "HandcraftedTeacher",
    "ScheduledTeacher",
    "StudentPolicy",
    "constant_action",
    "forward",
    "normalised_gain",
    "scale_schedule",
    "unit_schedule",
    "unpack",
]


def normalised_gain(k: float, k_range: np.ndarray) -> float:
    """The action ``a`` with ``k = k_min + (k_max - k_min) a`` (inverse of (7.6)).

    Examples
    --------
    >>> import numpy as np
    >>> k_range = np.array([5.0, 20.0])
    >>> [round(normalised_gain(k, k_range), 4) for k in (5.0, 20.0, 10.0)]
    [0.0, 1.0, 0.3333]
    """
    return float((k - k_range[0]) / (k_range[1] - k_range[0]))


def constant_action(
    params: SlidingParams, k_t: float, k_a: float, field: str = "gains"
) -> np.ndarray:
    """The action ``[a_t, a_a]`` of constant gains, which must lie in the gain ranges (7.6).

    Parameters
    ----------
    params
        Sliding parameters (the gain ranges).
    k_t, k_a
        Translational (surface-normal) and pitch stiffness [1/s^2].
    field
        Name of the argument in the error.

    Raises
    ------
    ParameterError
        If a gain lies outside its range: the loop clips the action to [0, 1], so such a gain
        would not be the one flown.

    Examples
    --------
    The reference ranges are 5-20 for ``k_t`` and 25-100 for ``k_a``:

    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> sliding = SlidingParams.reference()
    >>> constant_action(sliding, k_t=20.0, k_a=25.0).tolist()
    [1.0, 0.0]
    >>> constant_action(sliding, k_t=100.0, k_a=50.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: gains.k_t: must lie in the gain range [5, 20] (got 100)
    """
    for name, k, limits in (("k_t", k_t, params.translational_gain_range),
                            ("k_a", k_a, params.angular_gain_range)):  # fmt: skip
        if not (np.isfinite(k) and limits[0] <= k <= limits[1]):
            raise ParameterError(f"{field}.{name}", f"must lie in the gain range "
                                 f"[{limits[0]:g}, {limits[1]:g}] (got {k:g})")  # fmt: skip
    return np.array([normalised_gain(k_t, params.translational_gain_range),
                     normalised_gain(k_a, params.angular_gain_range)])  # fmt: skip


class ConstantGains:
    """The baseline: constant translational and pitch stiffness [1/s^2].

    Raises
    ------
    ParameterError
        If ``k_t`` or ``k_a`` lies outside its gain range (``ConstantGains.k_t``, ``.k_a``).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.controllers import ConstantGains
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> block = ConstantGains(SlidingParams.reference(), k_t=10.0, k_a=50.0)
    >>> np.round(block(np.zeros((6, 2)), np.zeros((6, 2))), 4).tolist()
    [[0.3333, 0.3333], [0.3333, 0.3333]]
    """

    def __init__(self, params: SlidingParams, k_t: float, k_a: float) -> None:
        self.k_t, self.k_a = k_t, k_a
        self.action = constant_action(params, k_t, k_a, field="ConstantGains")

    def reset(self, n: int = 1) -> None:
        """Nothing to reset (stateless)."""

    def __call__(self, z: np.ndarray, priv: np.ndarray | None = None) -> np.ndarray:
        """The constant action for every instance."""
        n = np.shape(z)[1]
        return np.repeat(self.action[:, None], n, axis=1)


class HandcraftedTeacher:
    """The handcrafted teacher ``pi_t(z_gt)`` of section 3.5, on privileged information.

    Rules (the thesis: "upon a rough surface, the handcrafted policy decreases the
    translational stiffness gain to reduce the normal force and therefore the torque
    disturbance, while the angular stiffness gain is also increased"):

    * in contact, with the true friction coefficient ``mu`` at C scaled to
      ``s = clip((mu - mu_low) / (mu_high - mu_low), 0, 1)``: translational gain
      ``a_t = a_t_max (1 - s)``, pitch gain ``a_a = a_a_min + (1 - a_a_min) s``;
    * at a geometric discontinuity (the local normal tilted from the nominal one by more than
      ``edge_angle``, the tip blocked by a step): the lowest translational gain (a small normal
      force lets the tip ride over the edge) and the highest pitch gain (against the torque of
      the blocking force);
    * for ``release_time`` after the tip leaves the surface: compliant in pitch,
      ``a_a = a_release``, so the stored pitch error does not swing back through a stiff
      loop;
    * in free flight before the first contact: the middle gains.

    Examples
    --------
    Three instances in contact: on a slippery surface, on a rough one, and blocked by an edge
    (the normal tilted by 0.3 rad):

    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> from omnispin.toolbox.sliding.simulation import PRIVILEGED
    >>> teacher = HandcraftedTeacher(SlidingParams.reference())
    >>> priv = np.zeros((len(PRIVILEGED), 3))
    >>> priv[PRIVILEGED.index("mu")] = [0.1, 0.5, 0.1]
    >>> priv[PRIVILEGED.index("n_x")] = [-1.0, -1.0, -np.cos(0.3)]
    >>> priv[PRIVILEGED.index("normal_force")] = 2.0
    >>> np.round(teacher(np.zeros((6, 3)), priv), 3).tolist()  # rows: a_t, a_a
    [[0.6, 0.0, 0.0], [0.35, 1.0, 1.0]]

    The tips leave the surface: compliant in pitch, then after ``release_time`` (200 steps of
    5 ms) the middle gains of free flight:

    >>> priv[PRIVILEGED.index("normal_force")] = 0.0
    >>> priv[PRIVILEGED.index("penetration")] = -0.05
    >>> np.round(teacher(np.zeros((6, 3)), priv), 3).tolist()
    [[0.6, 0.0, 0.6], [0.1, 0.1, 0.1]]
    >>> for _ in range(200):
    ...     action = teacher(np.zeros((6, 3)), priv)
    >>> action.tolist()
    [[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]]
    """

    def __init__(
        self,
        params: SlidingParams,
        mu_low: float = 0.1,
        mu_high: float = 0.5,
        a_t_max: float = 0.6,
        a_a_min: float = 0.35,
        edge_angle: float = 0.15,
        a_release: float = 0.1,
        release_time: float = 1.0,
        contact_gap: float = 0.003,
    ) -> None:
        self.dt = params.control_period
        self.mu_low, self.mu_high = mu_low, mu_high
        self.a_t_max, self.a_a_min = a_t_max, a_a_min
        self.edge_angle, self.a_release, self.release_time = edge_angle, a_release, release_time
        self.contact_gap = contact_gap
        self.reset(1)

    def reset(self, n: int = 1) -> None:
        """Forget the contact history of ``n`` instances."""
        self.touched = np.zeros(n, dtype=bool)
        self.since_contact = np.full(n, np.inf)
        self.last_s = np.zeros(n)

    def __call__(self, z: np.ndarray, priv: np.ndarray) -> np.ndarray:
        """Teacher action (2, n) from the privileged information (:data:`PRIVILEGED`)."""
        n = priv.shape[1]
        if self.touched.size != n:
            self.reset(n)
        p = {name: priv[i] for i, name in enumerate(PRIVILEGED)}
        contact = (p["penetration"] > -self.contact_gap) & (p["normal_force"] > 0.0)
        s = np.clip((p["mu"] - self.mu_low) / (self.mu_high - self.mu_low), 0.0, 1.0)
        self.last_s = np.where(contact, s, self.last_s)
        self.touched |= contact
        self.since_contact = np.where(contact, 0.0, self.since_contact + self.dt)
        edge = np.arccos(np.clip(-p["n_x"], -1.0, 1.0)) > self.edge_angle
        a_t = self.a_t_max * (1.0 - self.last_s)
        a_a = self.a_a_min + (1.0 - self.a_a_min) * self.last_s
        blocked = contact & edge
        a_t = np.where(blocked, 0.0, a_t)
        a_a = np.where(blocked, 1.0, a_a)
        released = self.touched & ~contact & (self.since_contact < self.release_time)
        a_a = np.where(released, self.a_release, a_a)
        free = ~self.touched | (~contact & ~released)
        a_t = np.where(free, 0.5, a_t)
        a_a = np.where(free, 0.5, a_a)
        return np.vstack([a_t, a_a])


#: Parameters of :class:`ScheduledTeacher` with their search ranges ``(low, high)``.
SCHEDULE: dict[str, tuple[float, float]] = {
    "t_contact": (0.0, 1.0),  #: translational gain in contact at mu = MU_PIVOT
    "t_mu": (-4.0, 4.0),  #: its slope in the friction coefficient
    "a_contact": (0.0, 1.0),  #: pitch gain in contact at mu = MU_PIVOT
    "a_mu": (-4.0, 4.0),  #: its slope in the friction coefficient
    "t_edge": (0.0, 1.0),  #: translational gain while a step blocks the tip
    "a_edge": (0.0, 1.0),  #: pitch gain while a step blocks the tip
    "release_time": (0.0, 2.0),  #: how long the release gains hold [s]
    "t_release": (0.0, 1.0),  #: translational gain after the tip leaves the surface or an edge
    "a_release": (0.0, 1.0),  #: pitch gain after the tip leaves the surface or an edge
    "t_free": (0.0, 1.0),  #: translational gain in free flight
    "a_free": (0.0, 1.0),  #: pitch gain in free flight
}
#: Friction coefficient about which :class:`ScheduledTeacher`'s contact gains are linear.
MU_PIVOT = 0.35


class ScheduledTeacher:
    """A teacher ``pi_t(z_gt)`` (section 3.5) as a gain schedule with parameters.

    The schedule (normalised gains, clipped to [0, 1]) on the privileged information
    (:data:`~omnispin.toolbox.sliding.simulation.PRIVILEGED`: friction coefficient at C,
    local normal, penetration, normal force) and the contact history:

    * in contact: ``a_t = t_contact + t_mu (mu - MU_PIVOT)``,
      ``a_a = a_contact + a_mu (mu - MU_PIVOT)``;
    * in contact at a geometric discontinuity (local normal tilted from the nominal one by
      more than ``edge_angle``): ``(t_edge, a_edge)``;
    * for ``release_time`` after a release (the tip leaves the surface, or leaves the edge
      that blocked it), unless blocked again: ``(t_release, a_release)``;
    * otherwise (free flight): ``(t_free, a_free)``.

    Parameters
    ----------
    params
        Sliding parameters (the control period).
    theta
        Schedule parameters (layout :data:`SCHEDULE`), one vector for every instance or one
        column per instance (``len(SCHEDULE)`` x n), as a policy search evaluates a population
        in one batch.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.toolbox.sliding.controllers import SCHEDULE, ScheduledTeacher
    >>> from omnispin.toolbox.sliding.params import SlidingParams
    >>> from omnispin.toolbox.sliding.simulation import PRIVILEGED
    >>> theta = dict.fromkeys(SCHEDULE, 0.5) | {"t_mu": -2.0, "a_mu": 2.0}
    >>> teacher = ScheduledTeacher(SlidingParams.reference(), list(theta.values()))
    >>> priv = np.zeros((len(PRIVILEGED), 2))
    >>> priv[PRIVILEGED.index("mu")] = [0.35, 0.45]
    >>> priv[PRIVILEGED.index("n_x")] = -1.0
    >>> priv[PRIVILEGED.index("normal_force")] = 2.0
    >>> np.round(teacher(np.zeros((6, 2)), priv), 3).tolist()
    [[0.5, 0.3], [0.5, 0.7]]
    """

    def __init__(
        self, params: SlidingParams, theta: np.ndarray, edge_angle: float = 0.15,
        contact_gap: float = 0.003,
    ) -> None:
        self.dt = params.control_period
        theta = np.asarray(theta, dtype=float)
        if theta.shape[0] != len(SCHEDULE):
            raise ValueError(f"theta needs {len(SCHEDULE)} rows (layout SCHEDULE)")
        self.theta = theta.reshape(len(SCHEDULE), -1)
        self.edge_angle, self.contact_gap = edge_angle, contact_gap
        self.reset(self.theta.shape[1])

    @classmethod
    def from_unit(cls, params: SlidingParams, unit: np.ndarray, **kwargs: float
                  ) -> ScheduledTeacher:
        """The teacher of a point of the unit box (each parameter scaled to its range)."""
        return cls(params, scale_schedule(unit), **kwargs)

    def reset(self, n: int = 1) -> None:
        """Forget the contact history of ``n`` instances."""
        self.touched = np.zeros(n, dtype=bool)
        self.in_contact = np.zeros(n, dtype=bool)
        self.on_edge = np.zeros(n, dtype=bool)
        self.since_release = np.full(n, np.inf)

    def as_dict(self) -> dict[str, float]:
        """The parameters by name (of the first instance)."""
        return {name: float(self.theta[i, 0]) for i, name in enumerate(SCHEDULE)}

    def __call__(self, z: np.ndarray, priv: np.ndarray) -> np.ndarray:
        """Teacher action (2, n) from the privileged information."""
        n = priv.shape[1]
        if self.touched.size != n:
            self.reset(n)
        th = {name: np.broadcast_to(self.theta[i], (n,)) for i, name in enumerate(SCHEDULE)}
        p = {name: priv[i] for i, name in enumerate(PRIVILEGED)}
        contact = (p["penetration"] > -self.contact_gap) & (p["normal_force"] > 0.0)
        self.touched |= contact
        edge = contact & (np.arccos(np.clip(-p["n_x"], -1.0, 1.0)) > self.edge_angle)
        # a release: the tip leaves the surface, or the edge that blocked it
        event = (self.in_contact & ~contact) | (self.on_edge & ~edge)
        self.since_release = np.where(event, 0.0, self.since_release + self.dt)
        self.in_contact, self.on_edge = contact, edge
        released = self.touched & ~edge & (self.since_release < th["release_time"])
        a_t = np.where(contact, th["t_contact"] + th["t_mu"] * (p["mu"] - MU_PIVOT), th["t_free"])
        a_a = np.where(contact, th["a_contact"] + th["a_mu"] * (p["mu"] - MU_PIVOT), th["a_free"])
        a_t = np.where(edge, th["t_edge"], np.where(released, th["t_release"], a_t))
        a_a = np.where(edge, th["a_edge"], np.where(released, th["a_release"], a_a))
        return np.clip(np.vstack([a_t, a_a]), 0.0, 1.0)


def scale_schedule(unit: np.ndarray) -> np.ndarray:
    """Schedule parameters (:data:`SCHEDULE`) from points of the unit box (rows: parameters).

    Examples
    --------
    The centre of the unit box is the centre of every range; columns are instances:

    >>> import numpy as np
    >>> theta = scale_schedule(np.full(len(SCHEDULE), 0.5))
    >>> dict(zip(SCHEDULE, theta.tolist()))["release_time"]  # range (0, 2) s
    1.0
    >>> scale_schedule(np.zeros((len(SCHEDULE), 4))).shape
    (11, 4)
    """
    unit = np.asarray(unit, dtype=float)
    low = np.array([r[0] for r in SCHEDULE.values()])
    high = np.array([r[1] for r in SCHEDULE.values()])
    shape = (-1,) + (1,) * (unit.ndim - 1)
    return low.reshape(shape) + (high - low).reshape(shape) * unit


def unit_schedule(theta: np.ndarray) -> np.ndarray:
    """Inverse of :func:`scale_schedule`.

    Examples
    --------
    >>> import numpy as np
    >>> unit = np.random.default_rng(0).uniform(size=(len(SCHEDULE), 3))
    >>> bool(np.allclose(unit_schedule(scale_schedule(unit)), unit))
    True
    """
    theta = np.asarray(theta, dtype=float)
    low = np.array([r[0] for r in SCHEDULE.values()])
    high = np.array([r[1] for r in SCHEDULE.values()])
    shape = (-1,) + (1,) * (theta.ndim - 1)
    return (theta - low.reshape(shape)) / (high - low).reshape(shape)


class StudentPolicy:
    """The learned policy ``pi*(z)`` (7.13): the network of :mod:`omnispin.symbolic.policy`.

    Parameters
    ----------
    theta
        Flat weight vector (layout of :func:`omnispin.symbolic.policy.layer_shapes`).
    z_mean, z_scale
        Input normalisation ``(z - z_mean) / z_scale``.

    Examples
    --------
    With zero weights the sigmoid output is 0.5 everywhere; the CasADi form (the one exported
    to C) computes what NumPy does:

    >>> import numpy as np
    >>> from omnispin.symbolic.policy import HIDDEN, n_weights
    >>> size = n_weights((6, *HIDDEN, 2))
    >>> StudentPolicy(np.zeros(size), np.zeros(6), np.ones(6))(np.ones((6, 2))).tolist()
    [[0.5, 0.5], [0.5, 0.5]]
    >>> rng = np.random.default_rng(0)
    >>> policy = StudentPolicy(0.3 * rng.standard_normal(size), np.zeros(6), np.ones(6))
    >>> z = rng.standard_normal((6, 4))
    >>> bool(np.allclose(np.asarray(policy.casadi()(z)), policy(z)))
    True
    >>> StudentPolicy(np.zeros(10), np.zeros(6), np.ones(6))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: theta: must have ... weights for the layer widths ...
    """

    def __init__(
        self, theta: np.ndarray, z_mean: np.ndarray, z_scale: np.ndarray,
        hidden: tuple[int, ...] = HIDDEN,
    ) -> None:
        self.theta = np.asarray(theta, dtype=float).ravel()
        self.z_mean = np.asarray(z_mean, dtype=float).ravel()
        self.z_scale = np.asarray(z_scale, dtype=float).ravel()
        self.hidden = tuple(hidden)
        self.sizes = (self.z_mean.size, *self.hidden, 2)
        if self.z_scale.size != self.z_mean.size:
            raise ParameterError("z_scale", f"must have as many entries as z_mean "
                                 f"({self.z_mean.size}, got {self.z_scale.size})")  # fmt: skip
        if self.theta.size != n_weights(self.sizes):
            raise ParameterError("theta", f"must have {n_weights(self.sizes)} weights for the "
                                 f"layer widths {self.sizes} (got {self.theta.size})")  # fmt: skip
        self.layers = unpack(self.theta, self.sizes)

    def reset(self, n: int = 1) -> None:
        """Nothing to reset (the filters are part of the loop state)."""

    def __call__(self, z: np.ndarray, priv: np.ndarray | None = None) -> np.ndarray:
        """Policy output (2, n) for measurements ``z`` (6, n)."""
        return forward(self.layers, (np.asarray(z) - self.z_mean[:, None]) / self.z_scale[:, None])

    def casadi(self, name: str = "sliding_policy") -> ca.Function:
        """The policy as a CasADi Function ``z -> pi`` (weights as constants), for C export."""
        return policy_function(
            self.theta, self.z_mean, self.z_scale, hidden=self.hidden, name=name
        )

    def export_c(self, directory: str | Path, name: str = "sliding_policy") -> list[Path]:
        """Write the policy as C99 (``NAME.c``, ``NAME.h``; CasADi's code generator).

        The generated functions share CasADi's generic signature, whose work-vector and
        memory arguments this Function does not use; a pragma at the top of ``NAME.c``
        silences exactly that warning (``-Wunused-parameter``), so the file builds with
        ``gcc -std=c99 -Wall -Wextra -Werror``. No malloc, no loops, no CasADi runtime.
        """
        return generate_c(self.casadi(name), directory)

    def save(self, path: str | Path) -> None:
        """Write the weights and the normalisation as JSON."""
        Path(path).write_text(
            json.dumps(
                {
                    "hidden": list(self.hidden),
                    "leaky_slope": LEAKY_SLOPE,
                    "z_mean": self.z_mean.tolist(),
                    "z_scale": self.z_scale.tolist(),
                    "theta": self.theta.tolist(),
                }
            )
        )

    @classmethod
    def load(cls, path: str | Path) -> StudentPolicy:
        """Read a policy written by :meth:`save`.

        Raises
        ------
        ParameterError
            If the file is not such a policy (not JSON, or without ``theta``, ``z_mean``,
            ``z_scale`` and ``hidden``), or its ``leaky_slope`` is not the network's
            (:data:`omnispin.symbolic.policy.LEAKY_SLOPE`): its weights belong to another
            activation.
        """
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ParameterError(str(path), f"must be a policy file of StudentPolicy.save "
                                 f"(not JSON: {exc})") from None  # fmt: skip
        keys = ("theta", "z_mean", "z_scale", "hidden")
        if not isinstance(data, dict) or any(key not in data for key in keys):
            raise ParameterError(str(path), f"must be a policy file of StudentPolicy.save "
                                 f"with the keys {', '.join(keys)}")  # fmt: skip
        slope = data.get("leaky_slope", LEAKY_SLOPE)
        if slope != LEAKY_SLOPE:
            raise ParameterError(f"{path}: leaky_slope",
                                 f"must be {LEAKY_SLOPE}, the network's (got {slope})")  # fmt: skip
        return cls(data["theta"], data["z_mean"], data["z_scale"], tuple(data["hidden"]))


def unpack(theta: np.ndarray, sizes: tuple[int, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Weight matrices and biases of each layer from the flat ``theta`` (column-major).

    Examples
    --------
    The layout of :mod:`omnispin.symbolic.policy`: per layer the weight matrix column by
    column, then the bias:

    >>> import numpy as np
    >>> layers = unpack(np.arange(13.0), (2, 3, 1))  # 2 inputs, 3 hidden, 1 output
    >>> [(w.shape, b.shape) for w, b in layers]
    [((3, 2), (3,)), ((1, 3), (1,))]
    >>> layers[0][0].tolist(), layers[0][1].tolist()
    ([[0.0, 3.0], [1.0, 4.0], [2.0, 5.0]], [6.0, 7.0, 8.0])
    >>> layers[1][0].tolist(), layers[1][1].tolist()
    ([[9.0, 10.0, 11.0]], [12.0])
    """
    layers, k = [], 0
    for o, i in layer_shapes(sizes):
        w = theta[k : k + o * i].reshape((o, i), order="F")
        k += o * i
        layers.append((w, theta[k : k + o]))
        k += o
    return layers


def forward(layers: list[tuple[np.ndarray, np.ndarray]], zn: np.ndarray) -> np.ndarray:
    """The network on normalised inputs ``zn`` (n_in, n): leaky ReLU, sigmoid output.

    Examples
    --------
    One hidden unit of unit weight: ``expit(z)`` for ``z > 0``, ``expit(0.01 z)`` below
    (the leaky slope); and the CasADi Function of the same weights computes the same:

    >>> import numpy as np
    >>> from scipy.special import expit
    >>> from omnispin.symbolic.policy import n_weights, policy_function
    >>> layers = unpack(np.array([1.0, 0.0, 1.0, 0.0]), (1, 1, 1))
    >>> forward(layers, np.array([[2.0, -2.0]])).round(6).tolist()
    [[0.880797, 0.495]]
    >>> round(float(expit(2.0)), 6), round(float(expit(-0.02)), 6)
    (0.880797, 0.495)
    >>> rng = np.random.default_rng(0)
    >>> theta, zn = rng.standard_normal(n_weights((6, 8, 2))), rng.standard_normal((6, 5))
    >>> pi = policy_function(theta, np.zeros(6), np.ones(6), hidden=(8,))
    >>> bool(np.allclose(np.asarray(pi(zn)), forward(unpack(theta, (6, 8, 2)), zn)))
    True
    """
    a = zn
    for j, (w, b) in enumerate(layers):
        a = w @ a + b[:, None]
        a = np.maximum(a, LEAKY_SLOPE * a) if j < len(layers) - 1 else expit(a)
    return a
