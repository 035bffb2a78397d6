"""Special cases of section 3.2 as property tests over random vehicles, and SymPy checks."""

import numpy as np
import sympy as sp
from hypothesis import example, given, settings
from hypothesis import strategies as st
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.special_cases import (
    case1_hover,
    case1_symbolic,
    case2_hover,
    case3_hover,
    random_case_vehicle,
    structural_ui_determinant,
)

seeds = st.integers(0, 2**32 - 1)
SETTINGS = settings(max_examples=25, deadline=None)


@SETTINGS
@given(seed=seeds)
def test_case1_planar_offset_thrust_is_stabilizable(seed):
    vehicle = random_case_vehicle(1, np.random.default_rng(seed))
    analysis = analyze(vehicle)
    assert analysis.hover.exists
    exact = case1_hover(vehicle)
    assert np.allclose(analysis.hover.omega_body, exact.omega_body, rtol=1e-9)
    assert analysis.hover.thrust == np.float64(exact.thrust) or np.isclose(
        analysis.hover.thrust, exact.thrust, rtol=1e-9
    )
    assert analysis.controllability.reduced.stabilizable
    # A_S^C from AD matches the closed form (4.95) evaluated by SymPy
    lin = analysis.linearization
    sym = case1_symbolic()
    beta, w, f, m, k, D = sym["symbols"]
    theta_x, theta_y = vehicle.inertia[0, 0], vehicle.inertia[1, 1]
    values = {
        beta: exact.omega_body[2] / lin.omega_bar,
        w: lin.omega_bar,
        f: exact.thrust,
        m: vehicle.mass,
        k: vehicle.drag_coefficients[2] / (theta_x + theta_y),
        D: (theta_x - theta_y) / (theta_x + theta_y),
    }
    A_closed = np.array(sym["A_S_C"].subs(values).evalf(), dtype=float)
    B_closed = np.array(sym["B_S_C"].subs(values).evalf(), dtype=float).ravel()
    assert np.allclose(lin.A_S, A_closed, rtol=1e-8, atol=1e-9 * lin.omega_bar)
    assert np.allclose(lin.B_S.ravel(), B_closed, rtol=1e-8, atol=1e-12)


@SETTINGS
@given(seed=seeds)
def test_case2_cylinder_is_not_stabilizable(seed):
    vehicle = random_case_vehicle(2, np.random.default_rng(seed))
    analysis = analyze(vehicle)
    assert analysis.hover.exists
    assert np.allclose(analysis.hover.omega_body, case2_hover(vehicle).omega_body, rtol=1e-9)
    ctrl = analysis.controllability
    assert not ctrl.reduced.stabilizable
    assert ctrl.u_tests.Ui_rank < 4
    uncontrollable = ctrl.reduced.uncontrollable_modes
    lam = analysis.linearization.omega_bar
    assert any(abs(abs(m.eigenvalue.imag) - lam) < 1e-6 * lam for m in uncontrollable)


@SETTINGS
@given(seed=seeds)
@example(seed=3117)  # a second, tilted hover of 11 % more thrust; the axis start finds this one
def test_case3_thrust_through_centre_of_mass_is_not_stabilizable(seed):
    vehicle = random_case_vehicle(3, np.random.default_rng(seed))
    analysis = analyze(vehicle)
    assert analysis.hover.exists
    assert np.allclose(analysis.hover.omega_body, case3_hover(vehicle).omega_body, atol=1e-9)
    ctrl = analysis.controllability
    assert not ctrl.reduced.stabilizable and not ctrl.reduced.controllable
    assert ctrl.u_tests.Ui_rank < 4


@settings(max_examples=30, deadline=None)
@given(seed=seeds, spread=st.floats(0.05, 0.4))
def test_u_tests_agree_with_pbh_on_perturbed_vehicles(reference, seed, spread):
    rng = np.random.default_rng(seed)
    vehicle = reference.replace(
        prop_position=reference.prop_position * (1 + rng.uniform(-spread, spread, 3)),
        drag_coefficients=reference.drag_coefficients * (1 + rng.uniform(-spread, spread, 3)),
        torque_ratio=reference.torque_ratio * (1 + rng.uniform(-spread, spread)),
        max_thrust=None,
    )
    analysis = analyze(vehicle)
    if analysis.controllability is None:
        return
    ctrl = analysis.controllability
    assert ctrl.u_tests.controllable == ctrl.reduced.controllable
    assert ctrl.u_tests.stabilizable == ctrl.reduced.stabilizable
    assert not ctrl.full.stabilizable


@settings(max_examples=15, deadline=None)
@given(seed=seeds, case=st.sampled_from([2, 3]))
def test_u_tests_agree_with_pbh_on_the_unstabilizable_special_cases(seed, case):
    """The perturbed vehicles above are all controllable; the verdict 'no' is checked here."""
    ctrl = analyze(random_case_vehicle(case, np.random.default_rng(seed))).controllability
    assert not ctrl.reduced.stabilizable
    assert ctrl.u_tests.controllable == ctrl.reduced.controllable
    assert ctrl.u_tests.stabilizable == ctrl.reduced.stabilizable


def test_symbolic_determinants_of_appendix_10():
    sym = case1_symbolic()
    beta, w, f, m, k, D = sym["symbols"]
    # (4.97): det(U0) = -2 k beta^4 omega^3 / m, non-zero
    assert sp.simplify(sym["det_U0"] + 2 * k * beta**4 * w**3 / m) == 0
    # det(Ui) vanishes only for D = 1, i.e. Theta_y = 0 (4.100)-(4.101)
    assert sp.solve(sym["det_Ui"], D) == [1]
    # (4.106): det(C) = k beta^5 alpha^2 omega^9 / f^3 (D alpha^2 + beta^2 + k^2 beta^2)
    alpha2 = 1 - beta**2
    expected = k * beta**5 * alpha2 * w**9 / f**3 * (D * alpha2 + beta**2 + k**2 * beta**2)
    assert sp.simplify(sym["det_ctrb"] - expected) == 0
    assert structural_ui_determinant(2) == 0
    assert structural_ui_determinant(3) == 0
