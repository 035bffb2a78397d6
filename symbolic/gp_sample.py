"""Functions sampled from a GP posterior, and the Omav plant they make (thesis (6.11)-(6.12)).

The informative cost is computed from closed-loop simulations in which the unknown residual
``g`` is replaced by a sample ``g'`` of the Bayesian model (Part B2 section 3.2). A sample must
be a *function*: the same wrench command gives the same value wherever the trajectory passes
it, as a real residual would. Independent draws per time step are not: they are white noise.

A sample is represented in closed form by *pathwise conditioning* (Matheron's rule) of a
prior sample written with random Fourier features of the squared-exponential kernel (5.14)::

    g'_l(xi) = m_l + f_l(xi) + k_l(xi, X) v_l
    f_l(xi)  = sum_j w_lj cos(omega_lj . xi + b_lj)        (a prior sample, D features)
    v_l      = (K_l + s_l^2 I)^-1 (Z_l - m_l - f_l(X) - eps_l),   eps_l ~ N(0, s_l^2 I)

with ``omega_lj ~ N(0, diag(ell_l)^-2)``, ``b_lj ~ U(0, 2 pi)`` and ``w_lj ~ N(0, 2 sf_l^2 / D)``
(Bochner's theorem: ``E[f(a) f(b)] -> k(a, b)``). Its mean is the posterior mean (5.12)
exactly; its covariance is the posterior covariance up to the random-feature error of the
prior term, which shrinks as ``1/sqrt(D)``. The numbers of one sample (drawn by
:func:`omnispin.solvers.informative.draw_function_samples`) are the numeric parameters of the
CasADi Functions below, so one compiled loop flies any number of samples.

* :func:`sample_layout` -- the parameter layout of one sample;
* :func:`gp_function_sample` -- ``(xi[6], params) -> g'(xi)``;
* :func:`sampled_plant` -- the Omav plant block ``W = h*(u) + E g'(h(u))``: the nominal
  actuation (or the default mismatch draw, a switch in the parameters) plus the sampled
  residual of the modelled wrench components.

Examples
--------
>>> import numpy as np
>>> f = gp_function_sample(n_points=2, n_features=3, n_outputs=1)
>>> layout = sample_layout(2, 3, 1)
>>> p = np.zeros(layout.size)
>>> p[layout["mean"]] = 0.25
>>> float(f(np.ones(6), p))
0.25
"""

from __future__ import annotations

from functools import cache

import casadi as ca
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.omav import N_ACTUATORS, N_STATES, actuation_map
from omnispin.symbolic.omav_plant import MISMATCH_PARAMETERS, MISMATCH_STATE, mismatch_plant

__all__ = ["N_INPUTS", "gp_function_sample", "sample_layout", "sampled_plant",
           "sampled_plant_layout"]  # fmt: skip

#: Dimension of the GP input ``xi = W_cmd``.
N_INPUTS = 6


def sample_layout(n_points: int, n_features: int, n_outputs: int) -> Layout:
    """Parameters of one function sample of ``n_outputs`` GPs on ``n_points`` data.

    Entries (matrices row-major): ``X`` (``N x 6`` training inputs), ``mean`` (``m_l``),
    ``frequencies`` (``n_out x D x 6``), ``phases`` (``n_out x D``), ``weights``
    (``n_out x D``), ``inv_lengthscale2`` (``n_out x 6``), ``signal_variance`` (``n_out``) and
    ``v`` (``n_out x N``).

    Examples
    --------
    One output, two data points and one feature: 12 + 1 + 6 + 1 + 1 + 6 + 1 + 2 entries. With
    the data term ``v`` zero, the sample is the mean plus the prior feature
    ``w cos(omega . xi + b)``; here ``w = 2``, ``omega = 0`` and ``b = pi / 3``:

    >>> import numpy as np
    >>> layout = sample_layout(n_points=2, n_features=1, n_outputs=1)
    >>> layout.size, layout.width("frequencies"), layout.width("v")
    (30, 6, 2)
    >>> p = np.zeros(layout.size)
    >>> p[layout["mean"]], p[layout["weights"]], p[layout["phases"]] = 0.25, 2.0, np.pi / 3
    >>> round(float(gp_function_sample(2, 1, 1)(np.ones(6), p)), 12)  # 0.25 + 2 cos(pi / 3)
    1.25
    """
    n, d, m = int(n_points), int(n_features), int(n_outputs)
    return Layout(
        ("X", n * N_INPUTS), ("mean", m), ("frequencies", m * d * N_INPUTS), ("phases", m * d),
        ("weights", m * d), ("inv_lengthscale2", m * N_INPUTS), ("signal_variance", m),
        ("v", m * n),
    )  # fmt: skip


def _sample_expression(xi: ca.SX, params: ca.SX, n: int, d: int, m: int) -> ca.SX:
    part = sample_layout(n, d, m).split(params)
    XT = ca.reshape(part["X"], N_INPUTS, n)
    out = []
    for l in range(m):  # noqa: E741 (the output index of the thesis)
        omega = ca.reshape(part["frequencies"][l * d * N_INPUTS : (l + 1) * d * N_INPUTS],
                           N_INPUTS, d)  # fmt: skip
        phase = part["phases"][l * d : (l + 1) * d]
        weight = part["weights"][l * d : (l + 1) * d]
        prior = ca.dot(weight, ca.cos(ca.mtimes(omega.T, xi) + phase))
        inv_ls2 = part["inv_lengthscale2"][l * N_INPUTS : (l + 1) * N_INPUTS]
        diff = ca.repmat(xi, 1, n) - XT
        k = part["signal_variance"][l] * ca.exp(-0.5 * ca.mtimes(inv_ls2.T, diff * diff))
        update = ca.mtimes(k, part["v"][l * n : (l + 1) * n])
        out.append(part["mean"][l] + prior + update)
    return ca.vertcat(*out)


@cache
def gp_function_sample(n_points: int, n_features: int, n_outputs: int) -> ca.Function:
    """``gp_function_sample(xi[6], params) -> g'(xi)[n_out]``, one posterior function sample.

    ``params`` has the layout :func:`sample_layout`; an SX Function, about
    ``n_out (15 D + 20 N)`` operations.

    Examples
    --------
    One datum at ``X = (0, 0, 40, 0, 0, 0)`` (a hover wrench) with the data term ``v = 0.5``,
    ``sf^2 = 2``, unit length scales and no prior features (zero weights): at the datum the
    sample is ``m + sf^2 v``, one length scale away ``m + sf^2 exp(-1/2) v``, far away the
    mean:

    >>> import numpy as np
    >>> layout = sample_layout(n_points=1, n_features=2, n_outputs=1)
    >>> p = np.zeros(layout.size)
    >>> p[layout["X"]] = [0.0, 0.0, 40.0, 0.0, 0.0, 0.0]
    >>> p[layout["mean"]], p[layout["signal_variance"]], p[layout["v"]] = 0.1, 2.0, 0.5
    >>> p[layout["inv_lengthscale2"]] = 1.0
    >>> g = gp_function_sample(n_points=1, n_features=2, n_outputs=1)
    >>> values = [float(g([0, 0, f_z, 0, 0, 0], p)) for f_z in (40.0, 41.0, 50.0)]
    >>> [round(value, 6) for value in values]
    [1.1, 0.706531, 0.1]
    >>> bool(np.isclose(values[1], 0.1 + 2.0 * np.exp(-0.5) * 0.5))
    True
    """
    xi = ca.SX.sym("xi", N_INPUTS)
    params = ca.SX.sym("params", sample_layout(n_points, n_features, n_outputs).size)
    g = _sample_expression(xi, params, int(n_points), int(n_features), int(n_outputs))
    return ca.Function("gp_function_sample", [xi, params], [g], ["xi", "params"], ["g"])


def sampled_plant_layout(n_points: int, n_features: int, n_outputs: int) -> Layout:
    """Parameters of :func:`sampled_plant`: the default mismatch draw, the switch, the sample.

    Examples
    --------
    With ``true_plant = 0`` and a sample that is its mean alone, 0.5 N on the vertical force
    (output 2 of the wrench), the plant is the nominal actuation plus that residual:

    >>> import numpy as np
    >>> from omnispin.solvers.allocation import actuation
    >>> from omnispin.symbolic.omav_plant import MISMATCH_PARAMETERS, MISMATCH_STATE
    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> layout = sampled_plant_layout(n_points=2, n_features=3, n_outputs=1)
    >>> layout.names, layout.width("sample") == sample_layout(2, 3, 1).size
    (('mismatch', 'true_plant', 'sample'), True)
    >>> p = layout.split(np.zeros(layout.size))
    >>> p["mismatch"][MISMATCH_PARAMETERS["vehicle"]] = omav.vector()
    >>> p["sample"][sample_layout(2, 3, 1)["mean"]] = 0.5
    >>> u = np.r_[np.full(12, 3.0), np.zeros(6)]  # 3 N per rotor, zero tilt: h(u) = 36 N e_z
    >>> plant = sampled_plant(2, 3, output_index=(2,))
    >>> W, _ = plant(u, np.zeros(13), 0.001, np.zeros(MISMATCH_STATE.size), layout.pack(p))
    >>> bool(np.allclose(np.asarray(W).ravel(), actuation(u, omav) + [0, 0, 0.5, 0, 0, 0]))
    True
    """
    return Layout(
        ("mismatch", MISMATCH_PARAMETERS.size),
        "true_plant",
        ("sample", sample_layout(n_points, n_features, n_outputs).size),
    )


@cache
def sampled_plant(n_points: int, n_features: int, output_index: tuple[int, ...]) -> ca.Function:
    """The Omav plant ``W = h*(u) + E g'(h(u))`` of (6.11)-(6.12) as a loop block.

    ``(u, x, dt, state, params) -> (W, state_next)`` (the plant convention of
    :mod:`omnispin.symbolic.omav_plant`), with ``params`` in the layout
    :func:`sampled_plant_layout`:

    * ``true_plant = 0``: ``h*`` is the nominal actuation ``h(u)`` (5.2), the first-principles
      model the simulations of the informative search fly with a sampled residual;
    * ``true_plant = 1``: ``h*`` is :func:`omnispin.symbolic.omav_plant.mismatch_plant` with
      the draw in ``mismatch`` (set the sample's ``mean``, ``weights`` and ``v`` to zero for
      the true plant alone).

    The residual's input is ``h(u)``, the wrench the allocated command produces by the
    model; it equals ``W_cmd`` whenever the allocation is exact (the plant does not see
    ``W_cmd`` itself, and it is what ``u`` commands when a bound is active). ``E`` places the
    ``n_out`` sampled components at ``output_index`` in the wrench. The mismatch plant's state
    (actuator positions) is advanced in both modes.

    Examples
    --------
    With ``true_plant = 1`` and the sample zero, it is the mismatch plant of the default
    draw (same wrench, same next state); a sample whose mean is 0.2 N m, placed on ``M_z``
    (output index 5), adds just that:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav_plant import mismatch_plant
    >>> from omnispin.toolbox.omav import DefaultMismatch, OmavParams
    >>> draw = DefaultMismatch(OmavParams.reference()).casadi_block()
    >>> layout = sampled_plant_layout(n_points=1, n_features=2, n_outputs=1)
    >>> params = layout.pack(mismatch=draw.params, true_plant=1.0, sample=0.0)
    >>> plant = sampled_plant(n_points=1, n_features=2, output_index=(5,))
    >>> u, x = np.r_[np.full(12, 3.27), np.zeros(6)], np.zeros(N_STATES)
    >>> W, state = plant(u, x, 0.004, draw.state0, params)
    >>> W_true, state_true = mismatch_plant()(u, x, 0.004, draw.state0, draw.params)
    >>> bool(np.allclose(np.asarray(W), np.asarray(W_true)))
    True
    >>> bool(np.allclose(np.asarray(state), np.asarray(state_true)))
    True
    >>> parts = layout.split(params)
    >>> parts["sample"][sample_layout(1, 2, 1)["mean"]] = 0.2
    >>> W_sampled, _ = plant(u, x, 0.004, draw.state0, layout.pack(parts))
    >>> (np.asarray(W_sampled - W).ravel().round(9) + 0.0).tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.2]
    """
    index = tuple(int(i) for i in output_index)
    n, d, m = int(n_points), int(n_features), len(index)
    layout = sampled_plant_layout(n, d, m)
    u = ca.SX.sym("u", N_ACTUATORS)
    x = ca.SX.sym("x", N_STATES)
    dt = ca.SX.sym("dt")
    state = ca.SX.sym("state", MISMATCH_STATE.size)
    params = ca.SX.sym("params", layout.size)
    part = layout.split(params)
    vehicle = MISMATCH_PARAMETERS.split(part["mismatch"])["vehicle"]
    nominal = actuation_map()(u, vehicle)
    true_wrench, state_next = mismatch_plant()(u, x, dt, state, part["mismatch"])
    residual = _sample_expression(nominal, part["sample"], n, d, m)
    placed = ca.SX.zeros(N_INPUTS)
    for j, i in enumerate(index):
        placed[i] = residual[j]
    switch = part["true_plant"]
    wrench = switch * true_wrench + (1 - switch) * nominal + placed
    return ca.Function(
        "omav_sampled_plant", [u, x, dt, state, params], [wrench, state_next],
        ["u", "x", "dt", "state", "params"], ["W", "state_next"],
    )  # fmt: skip
