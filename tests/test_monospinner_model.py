"""The symbolic Monospinner model: AD Jacobians, hover residuals, equilibrium, (4.34)."""

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.hover import solve_hover, solve_hover_batch
from omnispin.symbolic.monospinner import (
    PARAMETER_LAYOUT,
    REDUCED_LAYOUT,
    STATES,
    c_frame_dynamics,
    hover_residual,
    inertial_dynamics,
    linearization,
    reduced_dynamics,
)
from omnispin.symbolic.rotations import skew
from omnispin.toolbox.params import ParameterError


def central_difference(fun, x, h_rel=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        h = h_rel * max(1.0, abs(x[i]))
        e = np.zeros_like(x)
        e[i] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.column_stack(cols)


def relative_error(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("drag_law", ["norm", "yaw"])
def test_inertial_jacobian_matches_finite_differences(reference, rng, drag_law):
    f = inertial_dynamics(drag_law)
    jac = f.factory("jacobians", ["x", "f_com", "p"], ["jac:x_dot:x", "jac:x_dot:f_com"])
    p = reference.vector()
    for _ in range(5):
        q = rng.normal(size=4)
        x = np.r_[rng.normal(size=3), rng.normal(size=3), q / np.linalg.norm(q),
                  rng.normal(scale=20, size=3), rng.uniform(0.5, 3.0)]
        u = rng.uniform(0.5, 3.0)
        J_x, J_u = (np.array(a) for a in jac(x, u, p))
        fd_x = central_difference(lambda z, u=u: np.array(f(z, u, p)).ravel(), x)
        fd_u = central_difference(lambda z, x=x: np.array(f(x, z[0], p)).ravel(), [u])
        assert relative_error(J_x, fd_x) < 1e-6
        assert relative_error(J_u, fd_u) < 1e-6


def test_c_frame_jacobian_matches_finite_differences(reference, reference_analysis, rng):
    f = c_frame_dynamics(reference.drag_law)
    jac = f.factory(
        "jacobians", ["x", "f_P", "p", "omega_bar_B"], ["jac:x_dot:x", "jac:x_dot:f_P"]
    )
    p, w_bar = reference.vector(), reference_analysis.hover.omega_body
    for _ in range(5):
        x = np.r_[rng.normal(scale=0.1, size=6), rng.normal(scale=0.3, size=3),
                  rng.normal(scale=10, size=3)]
        u = rng.uniform(1.0, 3.0)
        J_x, J_u = (np.array(a) for a in jac(x, u, p, w_bar))
        fd_x = central_difference(lambda z, u=u: np.array(f(z, u, p, w_bar)).ravel(), x)
        fd_u = central_difference(lambda z, x=x: np.array(f(x, z[0], p, w_bar)).ravel(), [u])
        assert relative_error(J_x, fd_x) < 1e-6
        assert relative_error(J_u, fd_u) < 1e-6


def test_hover_residuals_vanish(reference):
    solution = solve_hover(reference.vector(), reference.drag_law, reference.max_thrust)
    assert solution.exists
    for c in solution.candidates:
        z = np.r_[c.prop_speed, c.omega_body]
        res = np.array(hover_residual(reference.drag_law)(z, reference.vector())).ravel()
        assert np.max(np.abs(res)) < 1e-10


def test_hover_batch_chooses_the_roots_of_single_solves(reference):
    p = reference.vector()
    heavier = p.copy()
    heavier[PARAMETER_LAYOUT.index("mass")] *= 1.2  # another vehicle, another hover solution
    vehicles = [p.tolist(), heavier.tolist()]  # plain lists are accepted
    roots, reasons = solve_hover_batch(vehicles, reference.drag_law, reference.max_thrust)
    for vehicle, root, reason in zip(vehicles, roots, reasons, strict=True):
        single = solve_hover(np.asarray(vehicle), reference.drag_law, reference.max_thrust)
        assert reason == single.reason
        assert np.allclose(root, single.omega_body, atol=1e-9)
    assert not np.allclose(roots[0], roots[1])
    with pytest.raises(ParameterError, match="p: must have shape"):
        solve_hover_batch(p, reference.drag_law)


def test_relaxed_hover_is_an_equilibrium_of_the_c_frame_model(reference, reference_analysis):
    lin = reference_analysis.linearization
    x_dot = c_frame_dynamics(reference.drag_law)(
        lin.x_bar, lin.f_bar, reference.vector(), reference_analysis.hover.omega_body
    )
    assert np.max(np.abs(np.array(x_dot))) < 1e-10


def test_c_frame_sign_convention(reference_analysis):
    lin = reference_analysis.linearization
    assert abs(lin.n_P_C[1]) < 1e-12  # (4.14)
    assert lin.n_P_C[0] < 0.0  # the sign the thesis's numbers imply
    assert np.allclose(lin.R_CB @ reference_analysis.hover.omega_body, [0, 0, lin.omega_bar])
    assert np.allclose(lin.R_CB @ lin.R_CB.T, np.eye(3))
    assert np.linalg.det(lin.R_CB) == pytest.approx(1.0)


def test_linearization_has_the_block_structure_of_4_34(reference, reference_analysis):
    lin = reference_analysis.linearization
    w = np.array([0.0, 0.0, lin.omega_bar])
    s_bar, v_bar = lin.x_bar[0:3], lin.x_bar[3:6]
    g = np.array([0.0, 0.0, -reference.gravity])
    sk = lambda a: np.array(ca.DM(skew(ca.DM(a))))  # noqa: E731
    A = lin.A
    attitude = np.zeros((3, 3))
    attitude[0:2, 0:2] = -sk(w)[0:2, 0:2]  # phi, theta rotate at omega_bar; psi does not
    expected = np.block([
        [-sk(w), np.eye(3), np.zeros((3, 3)), sk(s_bar)],
        [np.zeros((3, 3)), -sk(w), sk(g), sk(v_bar)],
        [np.zeros((3, 3)), np.zeros((3, 3)), attitude, np.eye(3)],
        [np.zeros((3, 9)), lin.A_S],
    ])
    assert np.allclose(A, expected, atol=1e-9)
    assert np.allclose(lin.B[3:6, 0], lin.n_P_C / reference.mass)
    assert np.allclose(lin.B[0:3, 0], 0.0) and np.allclose(lin.B[6:9, 0], 0.0)
    # columns of s_z and psi are zero: the full system is never stabilizable (section 3.2)
    assert np.all(A[:, 2] == 0.0) and np.all(A[:, 8] == 0.0)


def test_motor_augmentation_4_43(reference, reference_analysis):
    lin = reference_analysis.linearization
    tau = reference.motor_time_constant
    assert np.allclose(lin.A_c[:11, :11], lin.A11)
    assert np.allclose(lin.A_c[:11, 11], lin.B1[:, 0])
    assert lin.A_c[11, 11] == pytest.approx(-1.0 / tau)
    assert np.allclose(lin.B_c[:, 0], np.r_[np.zeros(11), 1.0 / tau])


def test_reduced_dynamics_linearizes_to_a_c_and_b_c(reference, reference_analysis):
    """Finite differences of the nonlinear reduced model at hover give (A_c, B_c) of (4.43)."""
    lin = reference_analysis.linearization
    f = reduced_dynamics(reference.drag_law)
    p, w_bar = reference.vector(), reference_analysis.hover.omega_body
    assert np.max(np.abs(np.array(f(np.zeros(12), 0.0, p, w_bar)))) < 1e-9  # an equilibrium
    fd_x = central_difference(lambda z: np.array(f(z, 0.0, p, w_bar)).ravel(), np.zeros(12))
    fd_u = central_difference(lambda z: np.array(f(np.zeros(12), z[0], p, w_bar)).ravel(), [0.0])
    assert relative_error(fd_x, lin.A_c) < 1e-6
    assert relative_error(fd_u, lin.B_c.reshape(12, 1)) < 1e-6


def test_reduced_dynamics_is_the_c_frame_model_at_any_yaw(reference, reference_analysis, rng):
    """Away from hover the reduced model is (4.21)-(4.31), (4.42) whatever the yaw of R^CL."""
    lin = reference_analysis.linearization
    f, g = reduced_dynamics(reference.drag_law), c_frame_dynamics(reference.drag_law)
    p, w_bar = reference.vector(), reference_analysis.hover.omega_body
    tau = reference.motor_time_constant
    for _ in range(5):
        x = rng.normal(scale=0.3, size=12)
        u = rng.normal(scale=0.3)
        y = lin.x_bar.copy()
        for i, name in enumerate(STATES):
            y[i] = rng.uniform(-np.pi, np.pi) if name == "psi" else y[i] + x[
                REDUCED_LAYOUT.index(name)]
        f_P = lin.f_bar + x[REDUCED_LAYOUT.index("f_P")]
        full = np.array(g(y, f_P, p, w_bar)).ravel()
        expected = [full[STATES.index(n)] for n in REDUCED_LAYOUT.names if n != "f_P"]
        expected.append((lin.f_bar + u - f_P) / tau)
        np.testing.assert_allclose(np.array(f(x, u, p, w_bar)).ravel(), expected,
                                   rtol=1e-12, atol=1e-10)  # fmt: skip


@pytest.mark.parametrize("builder", [hover_residual, c_frame_dynamics, inertial_dynamics,
                                     linearization, reduced_dynamics])
def test_unknown_drag_law_names_the_field(builder):
    with pytest.raises(ParameterError) as info:
        builder("quadratic")
    assert info.value.field == "drag_law"
