"""Deviations of an informative trajectory from the task, parametrised by a DFT (6.15)-(6.16).

An informative state trajectory is the task trajectory plus a deviation,
``x_i^r[k] = x_t^r[k] + delta_x[k]`` (6.15), and the deviation is written as a discrete Fourier
synthesis of ``P`` frequencies (6.16), ``delta_x[k] = (1/P) sum_p Theta^T e_p e^{j ...}``, so the
search samples a few coefficients instead of every state. The thesis applies it to the Omav's
attitude "on the angular acceleration level, constraining to be below 2 Hz", with ``P = 2``
frequencies per body axis whose *locations and magnitudes* are both sampled: 12 coefficients
(Part B2 section 5). Here, per axis ``i`` (of the reference frame D)::

    delta_alpha_i(t) = (1/P) sum_p c_ip cos(2 pi f_ip t)                     (6.16)

the real part of the synthesis with real coefficients ``c_ip`` [rad/s^2] at frequencies
``f_ip`` [Hz], integrated twice from rest into the attitude deviation::

    delta_eta_i(t) = (1/P) sum_p c_ip (1 - cos(2 pi f_ip t)) / (2 pi f_ip)^2

so the informative trajectory starts exactly at the task's initial state (``x_i[0] =
x_i^r[0]`` of (6.5)) and the deviation rotation ``exp([delta_eta x])`` about the task's frame
has the angular acceleration ``delta_alpha`` to first order in the deviation (about a task at
rest this is the whole change of ``omega_dot``; a rotating task adds the coupling of its rate
with ``delta_eta_dot``). :func:`omnispin.toolbox.learning.informative.informative_trajectory`
composes the rotation and differentiates it exactly. The coefficient vector ``theta`` has the layout
:func:`deviation_layout`: the ``3 P`` frequencies, then the ``3 P`` magnitudes, axis by axis.

Examples
--------
>>> import casadi as ca
>>> import numpy as np
>>> t, theta = ca.SX.sym("t"), ca.SX.sym("theta", 12)
>>> angle, rate, acceleration = dft_deviation(t, theta, n_frequencies=2)
>>> f = ca.Function("f", [t, theta], [acceleration])
>>> coefficients = np.r_[[0.5, 1.0] * 3, [0.2, -0.4] * 3]
>>> np.round(np.asarray(f(0.0, coefficients)).ravel(), 3).tolist()
[-0.1, -0.1, -0.1]
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.layout import Layout

__all__ = ["N_AXES", "deviation_layout", "dft_deviation", "dft_deviation_numeric"]

#: The body axes a deviation acts on (x, y, z of the reference frame).
N_AXES = 3


def deviation_layout(n_frequencies: int = 2, n_axes: int = N_AXES) -> Layout:
    """``theta`` of (6.16): ``frequency`` (``n_axes x P`` [Hz]) then ``magnitude`` [rad/s^2].

    Raises
    ------
    ParameterError
        If ``n_frequencies`` (``P``) or ``n_axes`` is not an integer >= 1.

    Examples
    --------
    >>> layout = deviation_layout()
    >>> layout, layout.size
    (Layout(frequency:6, magnitude:6), 12)
    >>> deviation_layout(n_frequencies=0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: n_frequencies: must be an integer >= 1 (got 0)
    """
    for name, value in (("n_frequencies", n_frequencies), ("n_axes", n_axes)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ParameterError(name, f"must be an integer >= 1 (got {value!r})")
    size = int(n_axes) * int(n_frequencies)
    return Layout(("frequency", size), ("magnitude", size))


def dft_deviation(
    t: ca.SX, theta: ca.SX, n_frequencies: int = 2, n_axes: int = N_AXES
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Attitude deviation, its rate and its acceleration at time ``t`` (6.16), per axis.

    Parameters
    ----------
    t
        Time [s] (SX scalar).
    theta
        Coefficients in the layout :func:`deviation_layout` (frequencies must be > 0).
    n_frequencies, n_axes
        ``P`` and the number of axes.

    Returns
    -------
    angle, rate, acceleration
        ``(n_axes,)`` SX: ``delta_eta``, its derivative and ``delta_alpha``.

    Examples
    --------
    The deviation starts at rest, and each output is the time derivative of the one before:

    >>> import casadi as ca
    >>> import numpy as np
    >>> t, theta = ca.SX.sym("t"), ca.SX.sym("theta", 12)
    >>> angle, rate, acceleration = dft_deviation(t, theta)
    >>> f = ca.Function("f", [t, theta], [angle, rate, ca.jacobian(angle, t) - rate,
    ...                                   ca.jacobian(rate, t) - acceleration])
    >>> coefficients = np.r_[[0.5, 1.5] * 3, [0.2, -0.4] * 3]
    >>> [float(ca.norm_inf(v)) for v in f(0.0, coefficients)[:2]]
    [0.0, 0.0]
    >>> [float(ca.norm_inf(v)) < 1e-12 for v in f(0.7, coefficients)[2:]]
    [True, True]
    """
    p = int(n_frequencies)
    part = deviation_layout(p, n_axes).split(theta)
    angle, rate, acceleration = [], [], []
    for i in range(int(n_axes)):
        a_i = r_i = e_i = 0
        for k in range(p):
            f = part["frequency"][i * p + k]
            c = part["magnitude"][i * p + k] / p
            w = 2 * np.pi * f
            a_i += c * (1 - ca.cos(w * t)) / w**2
            r_i += c * ca.sin(w * t) / w
            e_i += c * ca.cos(w * t)
        angle.append(a_i)
        rate.append(r_i)
        acceleration.append(e_i)
    return ca.vertcat(*angle), ca.vertcat(*rate), ca.vertcat(*acceleration)


def dft_deviation_numeric(
    t: np.ndarray, theta: np.ndarray, n_frequencies: int = 2, n_axes: int = N_AXES
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`dft_deviation` evaluated with NumPy at times ``t``; arrays ``(len(t), n_axes)``.

    Examples
    --------
    >>> import casadi as ca
    >>> import numpy as np
    >>> coefficients = np.r_[[0.5, 1.5] * 3, [0.2, -0.4] * 3]
    >>> times = np.linspace(0.0, 2.0, 5)
    >>> angle, rate, acceleration = dft_deviation_numeric(times, coefficients)
    >>> angle.shape, acceleration[0].round(3).tolist()  # (1/P) sum_p c_ip at t = 0
    ((5, 3), [-0.1, -0.1, -0.1])
    >>> t, theta = ca.SX.sym("t"), ca.SX.sym("theta", 12)
    >>> f = ca.Function("f", [t, theta], [dft_deviation(t, theta)[0]])
    >>> bool(np.allclose(angle[3], np.asarray(f(times[3], coefficients)).ravel(), atol=1e-15))
    True
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    p = int(n_frequencies)
    part = deviation_layout(p, n_axes).split(np.asarray(theta, dtype=float))
    f = part["frequency"].reshape(n_axes, p)
    c = part["magnitude"].reshape(n_axes, p) / p
    w = 2 * np.pi * f
    phase = w[None] * t[:, None, None]
    angle = np.sum(c * (1 - np.cos(phase)) / w**2, axis=-1)
    rate = np.sum(c * np.sin(phase) / w, axis=-1)
    acceleration = np.sum(c * np.cos(phase), axis=-1)
    return angle, rate, acceleration
