import casadi as ca
import numpy as np
from omnispin.solvers.allocation import actuation, decomposed, decomposed_from_actuators
from omnispin.symbolic.omav import (
    ARM_AZIMUTHS,
    N_ROTORS,
    Params,
    generalized_terms,
    rigid_body,
    rk4_step,
)
from omnispin.toolbox.omav.control import quaternion_to_matrix


def random_command(rng, omav, equal_split=True):
    half = rng.uniform(omav.thrust_min, omav.thrust_max, 6)
    thrust = np.repeat(half, 2) if equal_split else rng.uniform(0.3, 8.0, N_ROTORS)
    return np.concatenate([thrust, rng.uniform(-np.pi, np.pi, 6)])


def direct_wrench(u, omav):
    """Independent evaluation of (5.2): a loop of NumPy cross products."""
    force, torque = np.zeros(3), np.zeros(3)
    for i, g in enumerate(ARM_AZIMUTHS):
        a = np.array([np.cos(g), np.sin(g), 0.0])
        t = np.cross([0.0, 0.0, 1.0], a)
        r = omav.arm_length * a + np.array([0.0, 0.0, omav.arm_offset_z])
        # rotate e_z about the arm axis -a by alpha (Rodrigues): cos e_z + sin (-a x e_z)
        alpha = u[12 + i]
        n = np.cos(alpha) * np.array([0, 0, 1.0]) + np.sin(alpha) * np.cross(-a, [0, 0, 1.0])
        assert np.allclose(np.cross(-a, [0, 0, 1.0]), t)
        for f, spin in ((u[2 * i], 1.0), (u[2 * i + 1], -1.0)):
            force += f * n
            torque += np.cross(r, f * n) + spin * omav.torque_coefficient * f * n
    return np.concatenate([force, torque])


def test_actuation_map_matches_direct_sum(omav, rng):
    for _ in range(20):
        u = random_command(rng, omav, equal_split=False)
        np.testing.assert_allclose(actuation(u, omav), direct_wrench(u, omav), atol=1e-12)


def test_hover_command_gives_pure_lift(omav):
    u = np.concatenate([np.full(12, 3.0), np.zeros(6)])
    np.testing.assert_allclose(actuation(u, omav), [0, 0, 36.0, 0, 0, 0], atol=1e-12)


def test_differential_thrust_gives_yaw_drag_torque(omav):
    u = np.concatenate([np.tile([4.0, 2.0], 6), np.zeros(6)])
    wrench = actuation(u, omav)
    np.testing.assert_allclose(
        wrench, [0, 0, 36.0, 0, 0, 6 * omav.torque_coefficient * 2.0], atol=1e-12
    )


def test_decomposed_map_is_exact_for_equal_split(omav, rng):
    big_a = decomposed(omav)
    assert np.linalg.matrix_rank(big_a) == 6
    for _ in range(20):
        u = random_command(rng, omav)
        np.testing.assert_allclose(
            big_a @ decomposed_from_actuators(u), actuation(u, omav), atol=1e-12
        )


def test_rk4_free_fall_is_exact(omav):
    x0 = np.zeros(13)
    x0[6] = 1.0
    x = np.asarray(rk4_step()(x0, np.zeros(6), np.zeros(6), omav.vector(), 0.5)).ravel()
    np.testing.assert_allclose(x[0:3], [0, 0, -0.5 * omav.gravity * 0.25], atol=1e-12)
    np.testing.assert_allclose(x[3:6], [0, 0, -omav.gravity * 0.5], atol=1e-12)


def test_torque_free_rotation_conserves_momentum_and_energy(omav):
    inertia = np.diag([0.08, 0.1, 0.2])
    params = omav.vector().copy()
    params[1:4] = np.diag(inertia)
    x = np.zeros(13)
    x[6:10] = [np.cos(0.3), np.sin(0.3), 0.0, 0.0]
    x[10:13] = [1.0, 4.0, 0.5]  # near the unstable intermediate axis: a hard case

    def momentum(x):
        rot = quaternion_to_matrix(x[6:10])
        return rot @ inertia @ x[10:13], 0.5 * x[10:13] @ inertia @ x[10:13]

    h0, e0 = momentum(x)
    step = rk4_step()
    for _ in range(2000):
        x = np.asarray(step(x, np.zeros(6), np.zeros(6), params, 1e-3)).ravel()
    h1, e1 = momentum(x)
    np.testing.assert_allclose(h1, h0, atol=1e-6)
    assert abs(e1 - e0) < 1e-6
    assert abs(np.linalg.norm(x[6:10]) - 1.0) < 1e-12


def test_rigid_body_satisfies_newton_euler_form(omav, rng):
    """x_dot of rigid_body() solves (7.1): M nu_dot + C nu + g = w_act + w_dist."""
    x = ca.SX.sym("x", 13)
    p = ca.SX.sym("p", omav.vector().size)
    terms = ca.Function("terms", [x, p], list(generalized_terms(x, Params(p))))
    for _ in range(5):
        q = rng.standard_normal(4)
        state = np.concatenate(
            [rng.standard_normal(6), q / np.linalg.norm(q), rng.standard_normal(3)]
        )
        wrench, dist = rng.standard_normal(6), rng.standard_normal(6)
        x_dot = np.asarray(rigid_body()(state, wrench, dist, omav.vector())).ravel()
        big_m, big_c, big_g = (np.asarray(m) for m in terms(state, omav.vector()))
        nu = np.concatenate([state[3:6], state[10:13]])
        nu_dot = np.concatenate([x_dot[3:6], x_dot[10:13]])
        rot = quaternion_to_matrix(state[6:10])
        total = wrench + dist
        w_act = np.concatenate([rot @ total[:3], total[3:]])
        np.testing.assert_allclose(big_m @ nu_dot + big_c @ nu + big_g.ravel(), w_act, atol=1e-10)
        # Euler's equation written out independently
        inertia = omav.inertia
        w = state[10:13]
        np.testing.assert_allclose(
            inertia @ x_dot[10:13], total[3:] - np.cross(w, inertia @ w), atol=1e-10
        )
