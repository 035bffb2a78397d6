"""Single-point contact of a rigid end effector with a mapped surface (thesis Part C (7.2)-(7.3)).

The surface is a wall whose nominal plane is ``x^E = 0``; the vehicle flies on the side
``x^E < 0`` and its pole end effector points along ``+x^E``. The real surface lies at
``x^E = -h(y, z)``: the height map ``h`` (positive towards the vehicle) is the sum of

* **patches** concatenated along ``z^E`` (the sliding direction of the thesis's vertical
  trajectories): patch ``i`` spans ``[b_i, b_{i+1})`` with its own height ``h_i`` and friction
  coefficient ``mu_i``; between patches the height changes by a smoothstep of width
  ``step_width`` (the profile a ball tip sees at a sharp step) and the friction coefficient
  jumps;
* a **rock-like terrain**: a sum of plane waves ``a_j sin(k_yj y + k_zj z + phi_j)`` and of
  Gaussian bumps ``a_j exp(-|(y, z) - c_j|^2 / (2 s_j^2))``, both procedurally generated
  (:mod:`omnispin.toolbox.sliding.surfaces`).

**Normal force: penalty spring-damper (Hunt-Crossley), not a complementarity formulation.**
With the penetration ``pen`` of the contact point C along the local normal,
``F_perp = max(0, k pen + d pen pen_dot)`` for ``pen > 0``. Reasons: (1) the simulator is one
fixed-step explicit CasADi Function mapped over a batch of instances and compiled; a
complementarity (LCP) contact needs an inner solve per instance and step with data-dependent
iteration counts, which such a Function cannot hold; (2) the physical tip (a ping-pong ball on
a pole, with the force-torque sensor in the load path) is itself compliant, so a stiffness is
a model of it, not only a numerical device; (3) the Hunt-Crossley damping ``d pen pen_dot``
vanishes at first contact and at separation, so there is no impact force jump and no
unphysical pulling force when the tip leaves (a linear damper pulls).

**Friction: Coulomb (7.3) with a bounded stick regularisation.** With the slip velocity
``v_t`` (tip velocity tangential to the surface),
``F_par = -mu(p_C) F_perp v_t / max(|v_t|, v_eps)``: exactly ``mu F_perp`` opposing the slip
whenever ``|v_t| >= v_eps``, viscous below (sticking). The tip's viscous coefficient
``mu F_perp / v_eps`` acts on a point 0.6 m from the centre of mass, a stiff mode for an
explicit integrator; ``v_eps = max(v_eps_min, mu F_perp G dt / beta)`` bounds it so that one
integration step ``dt`` never overshoots (``G`` is the inverse effective mass of the vehicle
at the tip, ``beta`` a safety factor). At the thesis's sliding speed of 0.2 m/s this ``v_eps``
stays below the slip speed, so sliding is Coulomb friction exactly.

Every Function takes the map vector (layout :data:`MAP`) and the contact parameters (layout
:data:`CONTACT`) as inputs, so one Function serves every surface and every randomised
instance.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np
from omnispin.symbolic.omav import N_STATES, STATE
from omnispin.symbolic.rotations import quaternion_to_rotation

__all__ = [
    "CONTACT",
    "MAP",
    "N_BUMPS",
    "N_PATCHES",
    "N_WAVES",
    "PLANE",
    "contact_force",
    "contact_wrench",
    "flat_map",
    "index",
    "plane_contact_wrench",
    "surface",
    "tangent_plane",
]

#: Number of surface patches along ``z^E`` (``N_PATCHES - 1`` boundaries).
N_PATCHES = 16
#: Number of plane waves of the rock-like terrain.
N_WAVES = 12
#: Number of Gaussian bumps of the rock-like terrain.
N_BUMPS = 10

#: Layout of the surface-map vector.
MAP: tuple[str, ...] = (
    *(f"boundary_{i}" for i in range(1, N_PATCHES)),  # b_i [m], increasing
    *(f"height_{i}" for i in range(N_PATCHES)),  # h_i [m], towards the vehicle
    *(f"mu_{i}" for i in range(N_PATCHES)),  # friction coefficient of patch i
    "step_width",  # width of the smoothstep between patch heights [m]
    *(f"wave_{j}_{k}" for j in range(N_WAVES) for k in ("amp", "ky", "kz", "phase")),
    *(f"bump_{j}_{k}" for j in range(N_BUMPS) for k in ("amp", "y", "z", "sigma")),
)
N_MAP = len(MAP)

#: Layout of the contact-parameter vector.
CONTACT: tuple[str, ...] = (
    "stiffness",  # k [N/m]
    "damping",  # Hunt-Crossley d [N s/m^2]
    "v_eps_min",  # smallest stick regularisation speed [m/s]
    "inverse_mass_tip",  # G, inverse effective mass of the vehicle at the tip [1/kg]
    "dt",  # integration step the regularisation is bounded for [s]
    "beta",  # safety factor of that bound
)
N_CONTACT = len(CONTACT)


def index(layout: tuple[str, ...], name: str) -> int:
    """Position of ``name`` in a layout tuple.

    Examples
    --------
    >>> index(MAP, "height_0") == N_PATCHES - 1, index(CONTACT, "dt")
    (True, 4)
    >>> index(CONTACT, "mass")
    Traceback (most recent call last):
    ...
    ValueError: ...not in tuple
    """
    return layout.index(name)


def flat_map(mu: float, step_width: float = 0.02) -> np.ndarray:
    """Map vector of a flat wall with one friction coefficient ``mu`` everywhere.

    Unused boundaries lie far beyond any trajectory (1e6 m), unused waves and bumps have zero
    amplitude (and unit width, so the map is finite everywhere).

    Examples
    --------
    The tangent plane anywhere on it: no height, no slope, the one friction coefficient.

    >>> import numpy as np
    >>> m = flat_map(0.4)
    >>> m.shape == (len(MAP),), float(m[index(MAP, "mu_7")]), float(m[index(MAP, "step_width")])
    (True, 0.4, 0.02)
    >>> np.asarray(tangent_plane()([0.3, 1.2], m)).ravel().round(12).tolist()  # PLANE
    [0.3, 1.2, 0.0, 0.0, 0.0, 0.4]
    """
    m = np.zeros(N_MAP)
    m[0 : N_PATCHES - 1] = 1e6
    m[index(MAP, "mu_0") : index(MAP, "mu_0") + N_PATCHES] = mu
    m[index(MAP, "step_width")] = step_width
    b0 = index(MAP, "bump_0_sigma")
    m[b0 : b0 + 4 * N_BUMPS : 4] = 1.0
    return m


def _smoothstep(u: ca.SX) -> ca.SX:
    u = ca.fmin(ca.fmax(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def _height_and_mu(y: ca.SX, z: ca.SX, m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Height ``h(y, z)`` [m] and friction coefficient ``mu(y, z)`` of the map ``m``."""
    nb = N_PATCHES - 1
    bounds = m[0:nb]
    heights = m[nb : nb + N_PATCHES]
    mus = m[nb + N_PATCHES : nb + 2 * N_PATCHES]
    width = m[index(MAP, "step_width")]
    h = heights[0]
    mu = mus[0]
    for i in range(nb):
        h += (heights[i + 1] - heights[i]) * _smoothstep((z - bounds[i]) / width + 0.5)
        mu += (mus[i + 1] - mus[i]) * ca.if_else(z >= bounds[i], 1.0, 0.0)
    w0 = index(MAP, "wave_0_amp")
    for j in range(N_WAVES):
        amp, ky, kz, ph = (m[w0 + 4 * j + k] for k in range(4))
        h += amp * ca.sin(ky * y + kz * z + ph)
    b0 = index(MAP, "bump_0_amp")
    for j in range(N_BUMPS):
        amp, cy, cz, sig = (m[b0 + 4 * j + k] for k in range(4))
        h += amp * ca.exp(-((y - cy) ** 2 + (z - cz) ** 2) / (2.0 * sig**2))
    return h, mu


@cache
def surface() -> ca.Function:
    """The surface map at a wall point: height, outward unit normal and friction coefficient.

    Inputs ``yz`` (2, the point's ``y^E, z^E`` [m]) and ``map`` (layout :data:`MAP`); outputs
    ``h`` [m] (the surface is at ``x^E = -h``), ``n`` (3, outward unit normal in E, towards the
    vehicle; ``(-1, 0, 0)`` on the flat wall) and ``mu`` (7.3). The normal comes from the
    height map's gradient by CasADi AD.

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.contact import flat_map, surface
    >>> h, n, mu = surface()([0.0, 0.5], flat_map(0.3))
    >>> float(h), float(n[0]), float(mu)
    (0.0, -1.0, 0.3)
    """
    yz = ca.SX.sym("yz", 2)
    m = ca.SX.sym("map", N_MAP)
    h, mu = _height_and_mu(yz[0], yz[1], m)
    grad = ca.gradient(h, yz)
    n = -ca.vertcat(1.0, grad) / ca.sqrt(1.0 + ca.sumsqr(grad))
    return ca.Function("sliding_surface", [yz, m], [h, n, mu], ["yz", "map"], ["h", "n", "mu"])


#: Layout of a tangent-plane description of the surface near a point: the anchor ``(y0, z0)``,
#: the height there, the height map's gradient and the friction coefficient.
PLANE: tuple[str, ...] = ("y0", "z0", "h0", "h_y", "h_z", "mu")


@cache
def tangent_plane() -> ca.Function:
    """The surface's tangent plane at a wall point ``yz`` (layout :data:`PLANE`).

    Examples
    --------
    A 5 mm step up at ``z = 1`` m onto a patch of friction 0.6: halfway up the smoothstep of
    2 cm the height is 2.5 mm and the slope ``1.5 * 0.005 / 0.02 = 0.375``; past it, flat:

    >>> import numpy as np
    >>> m = flat_map(0.3)
    >>> for name, value in (("boundary_1", 1.0), ("height_1", 0.005), ("mu_1", 0.6)):
    ...     m[index(MAP, name)] = value
    >>> np.asarray(tangent_plane()([0.2, 1.0], m)).ravel().round(9).tolist()
    [0.2, 1.0, 0.0025, 0.0, 0.375, 0.6]
    >>> np.asarray(tangent_plane()([0.2, 0.5], m)).ravel().round(9).tolist()
    [0.2, 0.5, 0.0, 0.0, 0.0, 0.3]
    >>> np.asarray(tangent_plane()([0.2, 1.5], m)).ravel().round(9).tolist()
    [0.2, 1.5, 0.005, 0.0, 0.0, 0.6]
    """
    yz = ca.SX.sym("yz", 2)
    m = ca.SX.sym("map", N_MAP)
    h, mu = _height_and_mu(yz[0], yz[1], m)
    grad = ca.gradient(h, yz)
    return ca.Function(
        "sliding_tangent_plane", [yz, m], [ca.vertcat(yz, h, grad, mu)], ["yz", "map"], ["plane"]
    )


def _plane_force(p_c, v_c, plane, c):
    """Contact force of the point ``p_C`` on the plane ``plane`` (see the module docstring)."""
    k, d, v_eps_min, g_tip, dt, beta = (c[i] for i in range(N_CONTACT))
    y0, z0, h0, h_y, h_z, mu = (plane[i] for i in range(len(PLANE)))
    h = h0 + h_y * (p_c[1] - y0) + h_z * (p_c[2] - z0)
    norm = ca.sqrt(1.0 + h_y**2 + h_z**2)
    n = -ca.vertcat(1.0, h_y, h_z) / norm
    # Signed distance to the surface along its normal: x + h(y, z) > 0 inside the solid.
    pen = (p_c[0] + h) / norm
    pen_dot = -ca.dot(v_c, n)
    f_perp = ca.if_else(pen > 0.0, ca.fmax(0.0, k * pen + d * pen * pen_dot), 0.0)
    v_t = v_c - ca.dot(v_c, n) * n
    speed = ca.sqrt(ca.sumsqr(v_t) + 1e-30)
    v_eps = ca.fmax(v_eps_min, mu * f_perp * g_tip * dt / beta)
    f_par = -mu * f_perp * v_t / ca.fmax(speed, v_eps)
    return f_perp * n + f_par, f_perp, f_par, pen, n, mu


@cache
def contact_force() -> ca.Function:
    """Contact force on the end effector at C, in E: (7.2) with the normal-force model above.

    Inputs ``p_C`` (3, contact point in E [m]), ``v_C`` (3, its velocity in E [m/s]), ``map``
    and ``c`` (layout :data:`CONTACT`). Outputs ``f`` (3, total force on the vehicle in E [N]),
    ``F_perp`` (scalar normal force, >= 0), ``f_par`` (3, friction force in E), ``pen``
    (penetration along the normal [m], negative when the tip is off the surface), ``n``
    (outward unit normal) and ``mu`` (friction coefficient at C).

    Examples
    --------
    The contact parameters of the shipped sliding task (``env_vector`` of
    :mod:`omnispin.toolbox.sliding.simulation`, ``G`` rounded). Pressing 1 mm into a flat
    wall while sliding up at 0.2 m/s, the spring pushes back with ``k pen = 5`` N along the
    normal and friction is ``mu F_perp = 2`` N against the slip:

    >>> import numpy as np
    >>> shipped = dict(stiffness=5000.0, damping=30000.0, v_eps_min=0.01,
    ...                inverse_mass_tip=2.87, dt=0.001, beta=0.5)
    >>> c = [shipped[name] for name in CONTACT]
    >>> wall = flat_map(0.4)
    >>> f, f_perp, f_par, pen, n, mu = contact_force()([0.001, 0, 1.0], [0, 0, 0.2], wall, c)
    >>> (np.asarray(f).ravel().round(9) + 0.0).tolist(), round(float(f_perp), 9)
    ([-5.0, 0.0, -2.0], 5.0)

    Pressing in at 1 cm/s adds the Hunt-Crossley term ``d pen pen_dot = 0.3`` N; slipping
    obliquely, friction is still ``mu F_perp`` and opposes the slip velocity:

    >>> v = np.array([0.01, 0.1, -0.2])
    >>> f, f_perp, f_par, pen, n, mu = contact_force()([0.001, 0, 1.0], v, wall, c)
    >>> f_par, slip = np.asarray(f_par).ravel(), v - [v[0], 0.0, 0.0]
    >>> round(float(f_perp), 9), round(float(np.linalg.norm(f_par) / f_perp), 9)
    (5.3, 0.4)
    >>> bool(np.allclose(f_par / np.linalg.norm(f_par), -slip / np.linalg.norm(slip)))
    True

    Off the surface (1 cm in front of it) there is no force:

    >>> f, f_perp, f_par, pen, n, mu = contact_force()([-0.01, 0, 1.0], [0, 0, 0.2], wall, c)
    >>> np.asarray(f).ravel().tolist(), float(f_perp), round(float(pen), 9)
    ([0.0, 0.0, 0.0], 0.0, -0.01)
    """
    p_c = ca.SX.sym("p_C", 3)
    v_c = ca.SX.sym("v_C", 3)
    m = ca.SX.sym("map", N_MAP)
    c = ca.SX.sym("c", N_CONTACT)
    plane = tangent_plane()(p_c[1:3], m)
    return ca.Function(
        "sliding_contact_force",
        [p_c, v_c, m, c],
        list(_plane_force(p_c, v_c, plane, c)),
        ["p_C", "v_C", "map", "c"],
        ["f", "F_perp", "f_par", "pen", "n", "mu"],
    )


def _tip(x: ca.SX, r: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``R``, position and velocity in E of the tip at ``r`` (in B) of the state ``x``."""
    rot = quaternion_to_rotation(x[STATE["q"]])
    p_c = x[STATE["p"]] + ca.mtimes(rot, r)
    v_c = x[STATE["v"]] + ca.mtimes(rot, ca.cross(x[STATE["omega"]], r))
    return rot, p_c, v_c


@cache
def contact_wrench() -> ca.Function:
    """Contact wrench on the vehicle in B: the disturbance input ``w_dist`` of (7.1).

    Inputs ``x`` (the Omav's state ``(p^E, v^E, q, omega_BE^B)``), ``r`` (3, the lever from the
    centre of mass to the tip, ``r_end - r_com`` of Fig. 7.2, in B [m]), ``map`` and ``c``.
    Outputs ``w_dist = (f^B, r x f^B)`` (6; ``f^B = R^T f^E`` as in (7.2)) and the details of
    :func:`contact_force` (``F_perp``, ``f_par`` in E, ``pen``, ``n``, ``mu``, ``p_C``).

    Examples
    --------
    The shipped lever ``r_end - r_com`` and contact parameters; level, with the tip 1 mm
    into a flat wall and sliding up, the torque is ``r x f``:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import STATE
    >>> shipped = dict(stiffness=5000.0, damping=30000.0, v_eps_min=0.01,
    ...                inverse_mass_tip=2.87, dt=0.001, beta=0.5)
    >>> c = [shipped[name] for name in CONTACT]
    >>> r, wall = np.array([0.59, 0.0, 0.03]), flat_map(0.4)
    >>> x = STATE.pack(p=[0.001 - 0.59, 0.0, 1.0 - 0.03], v=[0.0, 0.0, 0.2], q=[1, 0, 0, 0],
    ...                omega=np.zeros(3))
    >>> w, f_perp, f_par, pen, n, mu, p_c = contact_wrench()(x, r, wall, c)
    >>> w = np.asarray(w).ravel()
    >>> (w.round(9) + 0.0).tolist(), np.asarray(p_c).ravel().round(9).tolist()
    ([-5.0, 0.0, -2.0, 0.0, 1.03, 0.0], [0.001, 0.0, 1.0])
    >>> bool(np.allclose(w[3:], np.cross(r, w[:3])))
    True

    Pitched and turning: the force is the contact force rotated into B, ``R^T f^E``:

    >>> import casadi as ca
    >>> from omnispin.symbolic.rotations import quaternion_to_rotation
    >>> q = [np.cos(0.1), 0.0, np.sin(0.1), 0.0]
    >>> x = STATE.pack(p=[-0.57, 0.05, 1.0], v=[0.02, 0.0, 0.2], q=q, omega=[0.0, 0.3, 0.0])
    >>> w, f_perp, f_par, pen, n, mu, p_c = (np.asarray(v).ravel()
    ...                                      for v in contact_wrench()(x, r, wall, c))
    >>> R = np.asarray(quaternion_to_rotation(ca.DM(q)))
    >>> bool(pen[0] > 0), bool(np.allclose(w[:3], R.T @ (f_perp * n + f_par)))
    (True, True)
    >>> bool(np.allclose(w[3:], np.cross(r, w[:3])))
    True

    Out of contact, no wrench:

    >>> x = STATE.pack(p=[-0.6, 0.0, 1.0], v=[0.0, 0.0, 0.2], q=[1, 0, 0, 0], omega=np.zeros(3))
    >>> np.asarray(contact_wrench()(x, r, wall, c)[0]).ravel().tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    x = ca.SX.sym("x", N_STATES)
    r = ca.SX.sym("r", 3)
    m = ca.SX.sym("map", N_MAP)
    c = ca.SX.sym("c", N_CONTACT)
    rot, p_c, v_c = _tip(x, r)
    f, f_perp, f_par, pen, n, mu = contact_force()(p_c, v_c, m, c)
    f_b = ca.mtimes(rot.T, f)
    w = ca.vertcat(f_b, ca.cross(r, f_b))
    return ca.Function(
        "sliding_contact_wrench",
        [x, r, m, c],
        [w, f_perp, f_par, pen, n, mu, p_c],
        ["x", "r", "map", "c"],
        ["w_dist", "F_perp", "f_par", "pen", "n", "mu", "p_C"],
    )


@cache
def plane_contact_wrench() -> ca.Function:
    """:func:`contact_wrench` on a tangent plane of the surface (layout :data:`PLANE`).

    The integrator evaluates the map once per step at the tip and holds its tangent plane
    (height, gradient, friction) over the Runge-Kutta stages, where the tip moves a fraction of
    a millimetre. Inputs ``x``, ``r``, ``plane``, ``c``; output ``w_dist``.

    Examples
    --------
    On a wavy wall, the plane anchored at the tip gives the wrench of the map itself:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav import STATE
    >>> shipped = dict(stiffness=5000.0, damping=30000.0, v_eps_min=0.01,
    ...                inverse_mass_tip=2.87, dt=0.001, beta=0.5)
    >>> c = [shipped[name] for name in CONTACT]
    >>> wavy = flat_map(0.4)  # 1 cm waves, a sin(k_y y + k_z z + phase)
    >>> wavy[index(MAP, "wave_0_amp") :][:4] = [0.01, 3.0, 5.0, 0.2]
    >>> r = np.array([0.59, 0.0, 0.03])
    >>> q = [np.cos(0.1), 0.0, np.sin(0.1), 0.0]
    >>> x = STATE.pack(p=[-0.57, 0.05, 1.0], v=[0.02, 0.0, 0.2], q=q, omega=[0.0, 0.3, 0.0])
    >>> w, f_perp, *_, p_c = contact_wrench()(x, r, wavy, c)
    >>> plane = tangent_plane()(p_c[1:], wavy)
    >>> w_plane = plane_contact_wrench()(x, r, plane, c)
    >>> float(f_perp) > 0, bool(np.allclose(np.asarray(w_plane), np.asarray(w)))
    (True, True)
    """
    x = ca.SX.sym("x", N_STATES)
    r = ca.SX.sym("r", 3)
    plane = ca.SX.sym("plane", len(PLANE))
    c = ca.SX.sym("c", N_CONTACT)
    rot, p_c, v_c = _tip(x, r)
    f = _plane_force(p_c, v_c, plane, c)[0]
    f_b = ca.mtimes(rot.T, f)
    return ca.Function(
        "sliding_plane_contact_wrench", [x, r, plane, c], [ca.vertcat(f_b, ca.cross(r, f_b))],
        ["x", "r", "plane", "c"], ["w_dist"],
    )
