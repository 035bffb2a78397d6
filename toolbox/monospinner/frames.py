"""Converters between the inertial state and the C/L-frame state (Part A, (4.13)-(4.32)).

The simulation flies the inertial state (:data:`omnispin.symbolic.monospinner.INERTIAL_STATES`:
position and velocity in E, the quaternion of B relative to E, body rates, thrust); the
controller and its equilibrium (4.27) live in the C- and L-frames
(:data:`omnispin.symbolic.monospinner.C_FRAME_STATES`). :func:`to_c_frame` and
:func:`from_c_frame` convert between them (a round trip is exact to rounding),
:func:`hover_state` is the hover equilibrium as an inertial state and
:func:`reduced_deviation` the deviation in the controller's order (4.58).

Examples
--------
>>> import numpy as np
>>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
>>> design = design_controller(MonospinnerParams.reference())
>>> x = hover_state(design)
>>> bool(np.allclose(reduced_deviation(to_c_frame(x, design), design), 0.0))
True
"""

from __future__ import annotations

import numpy as np
from omnispin.symbolic.monospinner import (
    C_FRAME_BLOCKS,
    C_FRAME_LAYOUT,
    INERTIAL_BLOCKS,
    N_INERTIAL,
    YAW_INDEX,
)
from omnispin.symbolic.monospinner_loop import c_frame_state
from omnispin.toolbox.monospinner.control import ControllerDesign
from scipy.spatial.transform import Rotation

__all__ = ["from_c_frame", "hover_state", "reduced_deviation", "to_c_frame"]


def _columns(value: np.ndarray | None, rows: int, n: int) -> np.ndarray:
    """``value`` as ``rows x n`` columns (zeros for ``None``)."""
    if value is None:
        return np.zeros((rows, n))
    return np.broadcast_to(np.asarray(value, dtype=float).reshape(rows, -1), (rows, n))


def to_c_frame(
    x: np.ndarray,
    design_or_R_CB: ControllerDesign | np.ndarray,
    psi_L: float | np.ndarray = 0.0,
    s_ref: np.ndarray | None = None,
) -> np.ndarray:
    """C/L-frame states (4.32) plus ``f_P`` of inertial states ``x`` (14 x N) -> (13 x N).

    ``psi_L`` is the L-frame yaw ``omega_bar t + psi_0`` (scalar or per column), ``s_ref``
    the reference position in E (3 or 3 x N, default the origin).

    Parameters
    ----------
    x
        Inertial states (14,) or (14, N), :data:`omnispin.symbolic.monospinner.INERTIAL_STATES`.
    design_or_R_CB
        A controller design, or the rotation ``R^CB`` (3, 3) of (4.13)-(4.14).
    psi_L
        L-frame yaw (4.16) [rad], scalar or (N,).
    s_ref
        Reference position in E [m], (3,) or (3, N); the origin by default.

    Returns
    -------
    numpy.ndarray
        C/L-frame states (13, N): ``s^C``, ``v^C``, roll, pitch, yaw of ``R^CL`` (4.17),
        ``omega_CE^C`` and ``f_P``.

    Examples
    --------
    At the hover equilibrium the C-frame state is (4.27):

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> y = to_c_frame(hover_state(design), design)
    >>> bool(np.allclose(y[:12, 0], design.lin.x_bar) and np.isclose(y[12, 0], design.f_bar))
    True
    """
    x = np.asarray(x, dtype=float).reshape(N_INERTIAL, -1)
    R_CB = (
        design_or_R_CB.lin.R_CB if isinstance(design_or_R_CB, ControllerDesign) else design_or_R_CB
    )
    n = x.shape[1]
    psi = _columns(psi_L, 1, n)
    f = c_frame_state().map(n)
    return np.asarray(f(x, np.tile(R_CB, (1, n)), psi, _columns(s_ref, 3, n)))


def from_c_frame(
    y: np.ndarray,
    R_CB: np.ndarray,
    psi_L: float | np.ndarray = 0.0,
    s_ref: np.ndarray | None = None,
) -> np.ndarray:
    """Inverse of :func:`to_c_frame`: C/L-frame states (13 x N) -> inertial states (14 x N).

    ``R^CL = R_x(phi) R_y(theta) R_z(psi)`` (4.17), ``R^CE = R^CL R_z(psi_L)``,
    ``R^EB = (R^CE)^T R^CB``; positions and velocities are rotated back with ``R^EC``, body
    rates with ``R^BC``.

    Parameters
    ----------
    y
        C/L-frame states (13,) or (13, N), as :func:`to_c_frame` returns.
    R_CB
        Rotation from B to C coordinates (3, 3), (4.13)-(4.14).
    psi_L
        L-frame yaw (4.16) [rad], scalar or (N,).
    s_ref
        Reference position in E [m], (3,) or (3, N); the origin by default.

    Returns
    -------
    numpy.ndarray
        Inertial states (14, N); the quaternion with a non-negative scalar part.

    Examples
    --------
    A round trip through :func:`to_c_frame` returns a C/L-frame state off the equilibrium:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> y = to_c_frame(hover_state(design), design)
    >>> y[:3, 0] += [0.1, 0.2, -0.3]  # position
    >>> y[6:9, 0] += [0.1, -0.2, 0.5]  # roll, pitch, yaw of R^CL
    >>> x = from_c_frame(y, design.lin.R_CB, psi_L=0.3)
    >>> x.shape, bool(np.allclose(to_c_frame(x, design, psi_L=0.3), y))
    ((14, 1), True)
    """
    y = np.asarray(y, dtype=float).reshape(C_FRAME_LAYOUT.size, -1)
    n = y.shape[1]
    c = C_FRAME_BLOCKS.split(y.T)
    psi_L = np.broadcast_to(np.asarray(psi_L, dtype=float).ravel(), (n,))
    # Passive elementary rotations (4.18)-(4.20) equal the transposed active ones.
    euler = np.column_stack([c["psi"], c["theta"], c["phi"]])
    R_LC = Rotation.from_euler("ZYX", euler).as_matrix()
    R_EL = Rotation.from_euler("Z", psi_L[:, None]).as_matrix()
    R_EC = R_EL @ R_LC
    R_EB = R_EC @ R_CB
    quat = Rotation.from_matrix(R_EB).as_quat()[:, [3, 0, 1, 2]]  # (x, y, z, w) -> (w, x, y, z)
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    out = np.empty((n, N_INERTIAL))
    out[:, INERTIAL_BLOCKS["s"]] = np.einsum("nij,nj->ni", R_EC, c["s"]) + _columns(s_ref, 3, n).T
    out[:, INERTIAL_BLOCKS["v"]] = np.einsum("nij,nj->ni", R_EC, c["v"])
    out[:, INERTIAL_BLOCKS["q"]] = quat
    out[:, INERTIAL_BLOCKS["omega"]] = c["omega"] @ R_CB
    out[:, INERTIAL_BLOCKS["f_P"]] = c["f_P"]
    return out.T


def hover_state(
    design: ControllerDesign, psi_L: float = 0.0, s_ref: np.ndarray | None = None
) -> np.ndarray:
    """Inertial state (14,) of the hover equilibrium (4.27) at the L-frame yaw ``psi_L``.

    Parameters
    ----------
    design
        The design whose equilibrium (``lin.x_bar``, ``f_bar``, ``lin.R_CB``) is used.
    psi_L
        L-frame yaw (4.16) [rad].
    s_ref
        Reference position in E [m]; the origin by default.

    Returns
    -------
    numpy.ndarray
        The inertial state (14,), thrust ``f_bar`` (4.11).

    Examples
    --------
    The hover state spins at ``omega_bar`` (4.16) and moves at the speed (4.25) on a circle
    of radius (4.26) about the reference position:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> x = hover_state(design, psi_L=1.0, s_ref=np.array([0.0, 0.0, 1.0]))
    >>> s, v, omega, f_P = (x[INERTIAL_BLOCKS[k]] for k in ("s", "v", "omega", "f_P"))
    >>> norms = [np.linalg.norm(s - [0.0, 0.0, 1.0]), np.linalg.norm(v), np.linalg.norm(omega)]
    >>> bool(np.allclose(norms, [design.lin.radius, design.lin.speed, design.lin.omega_bar]))
    True
    >>> bool(np.isclose(f_P[0], design.f_bar)), x.shape
    (True, (14,))
    """
    y = np.append(design.lin.x_bar, design.f_bar)
    y[C_FRAME_LAYOUT.index("psi")] = 0.0
    return from_c_frame(y, design.lin.R_CB, psi_L, s_ref)[:, 0]


def reduced_deviation(y: np.ndarray, design: ControllerDesign) -> np.ndarray:
    """Deviation from the equilibrium in the controller's state order (4.58) (yaw dropped).

    Parameters
    ----------
    y
        C/L-frame states (13,) or (13, N), as :func:`to_c_frame` returns.
    design
        The design whose equilibrium (4.27) and ``f_bar`` (4.11) are subtracted.

    Returns
    -------
    numpy.ndarray
        Deviations (12, N), state order (4.58).

    Examples
    --------
    Hovering 1 m above the origin, with the reference at the origin, is a pure deviation of
    ``s_z`` (the C-frame's z-axis is vertical in hover):

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.control import STATE_NAMES
    >>> design = design_controller(MonospinnerParams.reference())
    >>> x = hover_state(design, s_ref=np.array([0.0, 0.0, 1.0]))
    >>> dev = reduced_deviation(to_c_frame(x, design), design)
    >>> dev.shape, bool(np.allclose(dev[:, 0], np.eye(12)[STATE_NAMES.index("s_z")]))
    ((12, 1), True)
    """
    y = np.asarray(y, dtype=float).reshape(C_FRAME_LAYOUT.size, -1)
    x_bar = np.append(design.lin.x_bar, design.f_bar)
    return np.delete(y - x_bar[:, None], YAW_INDEX, axis=0)
