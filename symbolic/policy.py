"""The gain-adaptation policy network as CasADi Functions (thesis Part C section 3.3).

A fully connected network with three hidden layers of 32 units, leaky-ReLU activations and a
sigmoid output layer, so ``0 < pi(z) < 1`` as (7.6) requires. The weights are one flat vector
``theta`` (layout: for each layer its weight matrix, column-major, then its bias), so the same
Function serves training (its gradient with respect to ``theta`` by CasADi AD), the closed-loop
simulation and C code generation (:func:`policy_function` bakes trained weights in).

The network sees normalised inputs ``(z - z_mean) / z_scale``; the normalisation is part of the
deployed policy (:func:`policy_function`).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

__all__ = [
    "HIDDEN",
    "LEAKY_SLOPE",
    "layer_shapes",
    "n_weights",
    "network",
    "network_batch",
    "policy_function",
]

#: Hidden layers of section 3.3: three of 32 units.
HIDDEN: tuple[int, ...] = (32, 32, 32)
#: Slope of the leaky ReLU for negative inputs (PyTorch's default).
LEAKY_SLOPE = 0.01


def layer_shapes(sizes: Sequence[int]) -> list[tuple[int, int]]:
    """``(out, in)`` of each layer's weight matrix for layer widths ``sizes``.

    Examples
    --------
    >>> layer_shapes((6, *HIDDEN, 2))
    [(32, 6), (32, 32), (32, 32), (2, 32)]
    """
    return [(sizes[i + 1], sizes[i]) for i in range(len(sizes) - 1)]


def n_weights(sizes: Sequence[int]) -> int:
    """Length of ``theta`` for layer widths ``sizes`` (weights and biases).

    Examples
    --------
    >>> n_weights((2, 3, 1)), (3 * 2 + 3) + (1 * 3 + 1)
    (13, 13)
    >>> n_weights((6, *HIDDEN, 2))
    2402
    """
    return sum(o * i + o for o, i in layer_shapes(sizes))


def _forward(z, theta, sizes: Sequence[int], slope: float):
    """Network output for inputs ``z`` (``sizes[0]`` x n) and weights ``theta``."""
    a = z
    k = 0
    shapes = layer_shapes(sizes)
    for layer, (o, i) in enumerate(shapes):
        w = ca.reshape(theta[k : k + o * i], o, i)
        k += o * i
        b = theta[k : k + o]
        k += o
        a = ca.mtimes(w, a) + ca.repmat(b, 1, a.shape[1])
        if layer < len(shapes) - 1:
            a = ca.fmax(a, slope * a)  # leaky ReLU (slope < 1)
        else:
            a = 1.0 / (1.0 + ca.exp(-a))  # sigmoid: 0 < pi < 1
    return a


def network(
    n_inputs: int = 6, n_outputs: int = 2, hidden: Sequence[int] = HIDDEN,
    slope: float = LEAKY_SLOPE,
) -> ca.Function:
    """The policy ``pi(z_normalised; theta)`` for one sample (SX).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.policy import n_weights, network
    >>> f = network()
    >>> n_weights((6, 32, 32, 32, 2))
    2402
    >>> float(f(np.zeros(6), np.zeros(2402))[0])  # all-zero weights: sigmoid(0)
    0.5
    """
    sizes = (n_inputs, *hidden, n_outputs)
    z = ca.SX.sym("z", n_inputs)
    theta = ca.SX.sym("theta", n_weights(sizes))
    return ca.Function(
        "policy_network", [z, theta], [_forward(z, theta, sizes, slope)], ["z", "theta"], ["pi"]
    )


def network_batch(
    n_samples: int, n_inputs: int = 6, n_outputs: int = 2, hidden: Sequence[int] = HIDDEN,
    slope: float = LEAKY_SLOPE,
) -> ca.Function:
    """The policy on a matrix of ``n_samples`` inputs at once (MX, dense matrix products).

    Inputs ``Z`` (``n_inputs`` x ``n_samples``, normalised) and ``theta``; output ``P``
    (``n_outputs`` x ``n_samples``). Its reverse-mode gradient with respect to ``theta`` is
    the AD baseline that ``omnispin bench sliding`` (``student_gradient``) times against the
    NumPy backpropagation the training uses.

    Examples
    --------
    Each column is the single-sample :func:`network` on that column:

    >>> import numpy as np
    >>> theta = np.random.default_rng(0).normal(scale=0.3, size=n_weights((6, *HIDDEN, 2)))
    >>> Z = np.random.default_rng(1).normal(size=(6, 4))
    >>> P = np.asarray(network_batch(4)(Z, theta))
    >>> P.shape, bool(np.allclose(P[:, 2], np.asarray(network()(Z[:, 2], theta)).ravel()))
    ((2, 4), True)
    """
    sizes = (n_inputs, *hidden, n_outputs)
    z = ca.MX.sym("Z", n_inputs, n_samples)
    theta = ca.MX.sym("theta", n_weights(sizes))
    return ca.Function(
        "policy_network_batch", [z, theta], [_forward(z, theta, sizes, slope)],
        ["Z", "theta"], ["P"],
    )


def policy_function(
    theta: np.ndarray,
    z_mean: np.ndarray,
    z_scale: np.ndarray,
    n_outputs: int = 2,
    hidden: Sequence[int] = HIDDEN,
    slope: float = LEAKY_SLOPE,
    name: str = "sliding_policy",
) -> ca.Function:
    """The deployed policy ``pi(z)`` with trained weights and normalisation as constants.

    Input the raw measurement vector ``z``; output ``pi`` in (0, 1)^n_outputs. This is the
    Function exported to C.

    Examples
    --------
    The deployed policy is :func:`network` on the normalised measurement:

    >>> import numpy as np
    >>> theta = np.random.default_rng(0).normal(scale=0.3, size=n_weights((6, *HIDDEN, 2)))
    >>> z_mean, z_scale = np.array([0, 0, 0.1, 0.2, 1, 5]), np.array([1, 0.1, 0.1, 0.2, 2, 5])
    >>> pi = policy_function(theta, z_mean, z_scale)
    >>> z = np.array([0.3, -0.05, 0.15, 0.2, 2.0, 10.0])
    >>> expected = np.asarray(network()((z - z_mean) / z_scale, theta))
    >>> bool(np.allclose(np.asarray(pi(z)), expected, rtol=0, atol=1e-15))
    True
    >>> policy_function(theta[:10], z_mean, z_scale)
    Traceback (most recent call last):
    ...
    ValueError: theta has 10 entries, the network needs 2402
    """
    z_mean = np.asarray(z_mean, dtype=float).ravel()
    z_scale = np.asarray(z_scale, dtype=float).ravel()
    n_inputs = z_mean.size
    sizes = (n_inputs, *hidden, n_outputs)
    theta = np.asarray(theta, dtype=float).ravel()
    if theta.size != n_weights(sizes):
        raise ValueError(f"theta has {theta.size} entries, the network needs {n_weights(sizes)}")
    z = ca.SX.sym("z", n_inputs)
    zn = (z - ca.DM(z_mean)) / ca.DM(z_scale)
    out = _forward(zn, ca.DM(theta), sizes, slope)
    return ca.Function(name, [z], [out], ["z"], ["pi"])
