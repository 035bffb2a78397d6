import control
import numpy as np
import pytest
import scipy.linalg as sl
from omnispin.symbolic.monospinner import REDUCED_LAYOUT
from omnispin.symbolic.monospinner_loop import CONTROLLER_PARAMETERS, lqr_control
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.control import (
    HOVER_THRUST_FRACTION,
    N_STATES,
    LQRCosts,
    NoHoverSolutionError,
    NoiseModel,
    UncontrollableDesignError,
    design_controller,
    extended_system,
    filter_process_covariance,
    gaussian_saturation,
    integral_gains,
    measurement_matrix,
    saturation_probability,
)
from omnispin.toolbox.monospinner.special_cases import case3_vehicle
from omnispin.toolbox.params import ParameterError
from scipy.stats import norm


@pytest.fixture(scope="module")
def design(reference, reference_analysis):
    return design_controller(reference, analysis=reference_analysis)


def test_continuous_lqr_matches_riccati_solution_and_python_control(design):
    A, B = design.lin.A_c, design.lin.B_c
    Q, R = LQRCosts().Q(), LQRCosts().R()
    # the thesis's weights (4.44): positions 1, roll/pitch 10, input 1, the rest 0
    assert np.allclose(np.diag(Q), [1, 1, 1, 0, 0, 0, 10, 10, 0, 0, 0, 0])
    assert R.item() == 1.0
    X = sl.solve_continuous_are(A, B, Q, R)
    K_scipy = np.linalg.solve(R, B.T @ X)
    K_ctrl, _, _ = control.lqr(A, B, Q, R)
    assert np.allclose(design.K, K_scipy, rtol=1e-6, atol=1e-9)
    assert np.allclose(design.K, K_ctrl, rtol=1e-9, atol=1e-12)
    assert np.max(np.linalg.eigvals(A - B @ design.K).real) < 0


def test_zero_order_hold_matches_matrix_exponential(design):
    A, B, dt = design.lin.A_c, design.lin.B_c, design.dt
    assert dt == pytest.approx(1e-3)
    M = np.zeros((13, 13))
    M[:12, :12], M[:12, 12:] = A * dt, B * dt
    E = sl.expm(M)
    assert np.allclose(design.A_d, E[:12, :12], atol=1e-12)
    assert np.allclose(design.B_d, E[:12, 12:], atol=1e-12)


def test_discrete_lqr_matches_riccati_and_tends_to_continuous(
    reference, reference_analysis, design
):
    A_d, B_d, dt = design.A_d, design.B_d, design.dt
    Q, R = LQRCosts().Q() * dt, LQRCosts().R() * dt
    X = sl.solve_discrete_are(A_d, B_d, Q, R)
    K_scipy = np.linalg.solve(R + B_d.T @ X @ B_d, B_d.T @ X @ A_d)
    assert np.allclose(design.K_d, K_scipy, rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(A_d - B_d @ design.K_d))) < 1
    errors = []
    for rate in (100.0, 1000.0, 10000.0):
        d = design_controller(
            reference, noise=NoiseModel(control_rate_hz=rate), analysis=reference_analysis
        )
        errors.append(np.max(np.abs(d.K_d - d.K)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3 * np.max(np.abs(design.K))


def test_measurement_matrix_is_4_48():
    C = measurement_matrix()
    assert C.shape == (9, 12)
    assert np.array_equal(C[:3, :3], np.eye(3))
    assert np.array_equal(C[3:, 6:], np.eye(6))
    assert not C[:, 3:6].any()


def _filter_error_covariance(design, K_f):
    """A-posteriori error covariance of (4.49) with gain K_f (error recursion, Lyapunov)."""
    n = 12
    C = design.C_d
    I_KC = np.eye(n) - K_f @ C
    Q = filter_process_covariance(design.B_d, design.noise)
    R = design.noise.measurement_covariance()
    # e[k] = (I - K C)(A e[k-1] + w_process) - K v[k], for the noise the filter is designed for
    return sl.solve_discrete_lyapunov(
        I_KC @ design.A_d, I_KC @ Q @ I_KC.T + K_f @ R @ K_f.T
    )


def test_kalman_gain_is_optimal_and_consistent_with_dlqe(design, rng):
    C, R = design.C_d, design.noise.measurement_covariance()
    Q = filter_process_covariance(design.B_d, design.noise)
    L, _, _ = control.dlqe(design.A_d, np.eye(12), C, Q, R)
    assert np.allclose(L, design.A_d @ design.K_f, rtol=1e-8, atol=1e-12)
    # independent: dual Riccati with scipy
    P = sl.solve_discrete_are(design.A_d.T, C.T, Q, R)
    K_f = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    # normwise: single small entries of the gain are ill-conditioned functions of the data
    assert np.linalg.norm(design.K_f - K_f) <= 1e-7 * np.linalg.norm(K_f)
    # the steady-state gain minimises the error covariance: any perturbation increases it
    best = np.trace(_filter_error_covariance(design, design.K_f))
    for _ in range(5):
        K_other = design.K_f * (1.0 + 0.05 * rng.standard_normal(design.K_f.shape))
        I_KC = np.eye(12) - K_other @ C
        assert np.max(np.abs(np.linalg.eigvals(I_KC @ design.A_d))) < 1
        assert np.trace(_filter_error_covariance(design, K_other)) > best


def test_lyapunov_covariance_matches_long_noisy_simulation(reference, reference_analysis, rng):
    # Larger measurement noise than the defaults, so that the feedback of measurement noise
    # is a sizeable part of the thrust-command variance.
    noise = NoiseModel(position_std_m=0.02, attitude_std_rad=0.05, actuator_std_N=0.003)
    d = design_controller(reference, noise=noise, analysis=reference_analysis)
    sat = saturation_probability(d)
    # simulate plant (4.46), measurement (4.47), filter (4.49), control (4.50) directly
    runs, burn_in, steps = 400, 15000, 6000
    meas_std = noise.measurement_std()
    x = np.zeros((runs, 12))
    x_hat = np.zeros((runs, 12))
    u_cmd = np.zeros(runs)
    u_samples = np.empty((steps, runs))
    x_sum = np.zeros((12, 12))
    I_KC = np.eye(12) - d.K_f @ d.C_d
    for k in range(burn_in + steps):
        w_act = rng.standard_normal(runs) * noise.actuator_std_N
        u_true = u_cmd + w_act
        x = x @ d.A_d.T + np.outer(u_true, d.B_d[:, 0])
        z = x @ d.C_d.T + rng.standard_normal((runs, 9)) * meas_std
        x_hat = (x_hat @ d.A_d.T + np.outer(u_cmd, d.B_d[:, 0])) @ I_KC.T + z @ d.K_f.T
        u_cmd = -(x_hat @ d.K_d.T)[:, 0]
        if k >= burn_in:
            u_samples[k - burn_in] = u_cmd + rng.standard_normal(runs) * noise.actuator_std_N
            x_sum += x.T @ x
    var_u = u_samples.var()
    assert var_u == pytest.approx(sat.variance, rel=0.05)
    feedback = sat.variance - noise.actuator_std_N**2
    assert feedback > 0.3 * sat.variance  # the test exercises the feedback part
    P_sim = x_sum / (runs * steps)
    P_lyap = sat.state_covariance[:12, :12]
    measured = [0, 1, 2, 6, 7]  # positions and roll, pitch: the slow, correlated states
    assert np.allclose(np.diag(P_sim)[measured], np.diag(P_lyap)[measured], rtol=0.15)


def test_extended_system_is_stable_and_saturation_uses_max_thrust(design):
    ext = extended_system(design)
    assert ext.A.shape == (24, 24) and ext.B.shape == (24, 10)
    assert np.max(np.abs(np.linalg.eigvals(ext.A))) < 1
    sat = saturation_probability(design)
    assert sat.variance >= design.noise.actuator_std_N**2
    expected = norm.sf((design.max_thrust - design.f_bar) / sat.std)
    assert sat.probability_upper == pytest.approx(expected, rel=1e-9)
    assert 10**sat.log10_probability == pytest.approx(sat.probability, rel=1e-9)


def test_default_max_thrust_is_hover_over_three_quarters(reference, reference_analysis):
    d = design_controller(reference.replace(max_thrust=None), analysis=reference_analysis)
    assert d.max_thrust == pytest.approx(d.f_bar / HOVER_THRUST_FRACTION)


def test_gaussian_saturation_closed_form_and_tail():
    upper, lower, log10p = gaussian_saturation(2.0, 0.3, 2.5)
    assert upper == pytest.approx(norm.sf(0.5 / 0.3))
    assert lower == pytest.approx(norm.cdf(-2.0 / 0.3))
    assert log10p == pytest.approx(np.log10(upper + lower))
    # far tail: Mills-ratio asymptote, where the probability itself underflows
    z = 50.0
    _, _, log10p = gaussian_saturation(100.0, 1.0, 100.0 + z)  # lower tail at 100 sigma
    asymptote = (-(z**2) / 2 - np.log(z * np.sqrt(2 * np.pi))) / np.log(10)
    assert log10p == pytest.approx(asymptote, abs=1e-3)


def test_uncontrollable_design_raises_with_pbh_diagnosis():
    vehicle = case3_vehicle(np.array([2e-3, 3e-3, 4e-3]), np.full(3, 7e-5), 0.015, 0.2)
    analysis = analyze(vehicle)
    assert analysis.hover.exists
    with pytest.raises(UncontrollableDesignError) as info:
        design_controller(vehicle, analysis=analysis)
    err = info.value
    assert not err.pbh.controllable
    assert err.pbh.uncontrollable_modes
    assert "uncontrollable modes" in str(err) and "PBH rank" in str(err)


def test_no_hover_raises(reference):
    heavy = reference.replace(max_thrust=0.1)
    with pytest.raises(NoHoverSolutionError):
        design_controller(heavy)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"gyro_std_rad_s": -1.0}, "noise.gyro_std_rad_s"),
        ({"actuator_std_N": 0.0}, "noise.actuator_std_N"),
        ({"mocap_rate_hz": 2000.0}, "noise.mocap_rate_hz"),
    ],
)
def test_bad_noise_raises_parameter_error(kwargs, field):
    with pytest.raises(ParameterError) as info:
        NoiseModel(**kwargs)
    assert info.value.field == field


def test_bad_costs_raise_parameter_error():
    with pytest.raises(ParameterError) as info:
        LQRCosts(input=0.0)
    assert info.value.field == "costs.input"
    with pytest.raises(ParameterError):
        LQRCosts(position=-1.0)


def test_filter_process_covariance_reduces_to_actuator_noise(design):
    noise = NoiseModel(model_error_attitude=0.0, model_error_rates=0.0)
    Q = filter_process_covariance(design.B_d, noise)
    assert np.allclose(Q, noise.actuator_std_N**2 * design.B_d @ design.B_d.T)
    Q = filter_process_covariance(design.B_d, design.noise)
    extra = np.diag(Q - design.noise.actuator_std_N**2 * design.B_d @ design.B_d.T)
    dt = design.dt
    assert np.allclose(extra[6:8], design.noise.model_error_attitude**2 * dt)
    assert np.allclose(extra[8:11], design.noise.model_error_rates**2 * dt)
    assert np.allclose(np.r_[extra[:6], extra[11]], 0.0)


def test_model_error_noise_makes_the_filter_use_the_gyro(reference):
    """Gains from the gyro (p, q, r) to the rate estimates, without and with model error."""
    plain = design_controller(
        reference, noise=NoiseModel(model_error_attitude=0.0, model_error_rates=0.0)
    )
    default = design_controller(reference)
    assert np.all(np.diag(plain.K_f[8:11, 5:8]) < 0.05)  # trusts the hover model
    assert np.all(np.diag(default.K_f[8:11, 5:8]) > 0.9)  # follows the gyro


def test_height_integral_block_flies_the_augmented_design(design):
    """The LQR block with a height integral, on the linear model (4.46) extended by
    ``xi[k+1] = xi[k] + dt s_z[k]``, equals the closed loop ``A - B K`` that
    :func:`integral_gains` designed: the block uses ``xi[k]``, not ``xi[k+1]``."""
    gain, k_i = integral_gains(design, 0.3)
    n = N_STATES
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = design.A_d
    A[n, REDUCED_LAYOUT.index("s_z")] = design.dt
    A[n, n] = 1.0
    B = np.r_[design.B_d.ravel(), 0.0]
    closed = A - np.outer(B, np.r_[gain, k_i])
    block = lqr_control()
    params = CONTROLLER_PARAMETERS.pack(K=gain, k_i=k_i)
    x = np.zeros(n)
    x[REDUCED_LAYOUT.index("s_z")] = 0.01  # inside the anti-wind-up clip
    x[REDUCED_LAYOUT.index("p")] = 0.05
    xi = 0.0
    expected = np.r_[x, xi]
    for _ in range(200):
        u, xi_next = block(np.zeros(n), x, design.dt, xi, params)
        x = design.A_d @ x + design.B_d.ravel() * float(u)
        xi = float(xi_next)
        expected = closed @ expected
    np.testing.assert_allclose(np.r_[x, xi], expected, rtol=0, atol=1e-12)
    assert abs(xi) > 1e-6  # the integral did act
