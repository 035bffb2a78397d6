"""Informative trajectories (Part B2): posterior updates, function samples, DFT, neighbourhood."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.compensation import (
    CompensatorSettings,
    GPCompensator,
    compensation_block,
    compensation_parameters,
    compensation_step,
)
from omnispin.solvers.informative import (
    TaskNeighbourhood,
    VarianceUpdate,
    condition,
    draw_function_samples,
    effective_points,
    epsilon_from_runs,
    informative_cost,
    latent_covariance,
    zero_sample_parameters,
)
from omnispin.symbolic.deviation import deviation_layout, dft_deviation, dft_deviation_numeric
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.gp_sample import gp_function_sample, sampled_plant, sampled_plant_layout
from omnispin.symbolic.omav import actuation_map
from omnispin.symbolic.omav_plant import MISMATCH_STATE
from omnispin.toolbox.learning.gp_regression import gpy_regression
from omnispin.toolbox.learning.informative import (
    DeviationBounds,
    acceleration_prediction_error,
    attitude_figure8,
    informative_trajectory,
    learned_torque_gain,
    premise_correlation,
    premise_errors,
    sample_deviations,
    task_theta,
    torque_calibration,
)
from omnispin.toolbox.omav import DefaultMismatch, OmavParams
from omnispin.toolbox.omav.trajectories import trajectory
from omnispin.toolbox.params import ParameterError

HYPER = dict(
    output_index=[3, 4, 5],
    lengthscale=[[1.5, 2.0, 1.0, 0.8, 1.2, 2.5], [1.0] * 6, [2.0, 1.0, 1.5, 1.0, 0.7, 1.0]],
    signal_variance=[0.5, 1.0, 0.2],
    noise_variance=[1e-2, 1e-3, 5e-3],
    mean=[0.1, -0.2, 0.3],
)


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    X = rng.normal(size=(30, 6))
    Z = np.c_[np.sin(X[:, 0]), np.cos(X[:, 1]) - 0.2, 0.3 * X[:, 2] + 0.3]
    return X, Z


@pytest.fixture(scope="module")
def model(data: tuple[np.ndarray, np.ndarray]) -> GPModel:
    return GPModel.from_data(*data, **HYPER)


def test_condition_equals_full_refactorisation(model, data) -> None:
    """Conditioning by the block update equals a new factorisation of all the data."""
    rng = np.random.default_rng(1)
    X_new, Z_new = rng.normal(size=(9, 6)), rng.normal(size=(9, 3))
    updated = condition(model, X_new, Z_new)
    full = GPModel.from_data(np.vstack([data[0], X_new]), np.vstack([data[1], Z_new]), **HYPER)
    np.testing.assert_allclose(updated.cholesky, full.cholesky, rtol=0, atol=1e-12)
    np.testing.assert_allclose(updated.alpha, full.alpha, rtol=0, atol=1e-9)
    test = rng.normal(size=(5, 6))
    for a, b in zip(updated.predict(test), full.predict(test), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_condition_is_exact_far_from_the_origin(data) -> None:
    """Hover commands are ~40 N from the origin: conditioning there equals a refactorisation."""
    rng = np.random.default_rng(3)
    far = dict(HYPER, lengthscale=np.ones((3, 6)))
    X, Z = data[0] + 1e4, data[1]
    model = GPModel.from_data(X, Z, **far)
    X_new, Z_new = X[:6] + rng.normal(size=(6, 6)), rng.normal(size=(6, 3))
    updated = condition(model, X_new, Z_new)
    full = GPModel.from_data(np.vstack([X, X_new]), np.vstack([Z, Z_new]), **far)
    np.testing.assert_allclose(updated.cholesky, full.cholesky, rtol=0, atol=1e-12)


def test_bad_arguments_name_the_argument(model) -> None:
    from omnispin.solvers.informative.neighbourhood import TaskNeighbourhood
    from omnispin.toolbox.learning.informative import sample_deviations

    rng = np.random.default_rng(4)
    cases = [
        (lambda: condition(model, rng.normal(size=(3, 6)), rng.normal(size=(4, 3))), "Z_new"),
        (lambda: condition(model, np.zeros((0, 6)), np.zeros((0, 3))), "X_new"),
        (lambda: sample_deviations(-1), "n"),
        (lambda: sample_deviations(2, n_frequencies=0), "n_frequencies"),
        (lambda: TaskNeighbourhood(np.zeros((2, 6)), np.ones(6), None), "epsilon"),
    ]
    for call, field in cases:
        with pytest.raises(ParameterError) as info:
            call()
        assert info.value.field == field


def test_rank_update_variance_equals_refactorisation_and_gpy(model, data) -> None:
    """The rank-k variance update equals a full refactorisation and GPy's prediction."""
    rng = np.random.default_rng(2)
    points, X_new = rng.normal(size=(40, 6)), rng.normal(size=(12, 6))
    update = VarianceUpdate(model, points)
    after = update.variance_after(X_new)
    X_all = np.vstack([data[0], X_new])
    full = GPModel.from_data(X_all, np.zeros((X_all.shape[0], 3)), **HYPER)
    np.testing.assert_allclose(after, full.predict(points)[1] - HYPER["noise_variance"],
                               rtol=0, atol=1e-10)  # fmt: skip
    for j in range(3):
        gp = gpy_regression(X_all, np.zeros(X_all.shape[0]),
                            lengthscale=np.asarray(HYPER["lengthscale"][j]),
                            signal_variance=HYPER["signal_variance"][j],
                            noise_variance=HYPER["noise_variance"][j])  # fmt: skip
        _, variance = gp.predict_noiseless(points)
        np.testing.assert_allclose(after[:, j], variance.ravel(), rtol=1e-8, atol=1e-10)
    # adding data never raises the variance; the prior variance is the model's own
    assert np.all(after <= update.prior_variance + 1e-12)
    np.testing.assert_allclose(update.prior_variance,
                               model.predict(points)[1] - HYPER["noise_variance"], atol=1e-12)


def test_function_samples_are_consistent_functions(model) -> None:
    """One sample gives one value per input, in NumPy and in its CasADi Function alike."""
    samples = draw_function_samples(model, 3, n_features=32, seed=4)
    xi = np.random.default_rng(3).normal(size=(6, 6))
    first = samples.evaluate(xi)
    np.testing.assert_array_equal(first, samples.evaluate(xi))
    # the same point inside a longer sequence (as a trajectory revisits it) has the same value
    repeated = samples.evaluate(np.vstack([xi[2:3], xi, xi[2:3]]))
    np.testing.assert_array_equal(repeated[:, 0], repeated[:, -1])
    np.testing.assert_allclose(repeated[:, 0], first[:, 2], rtol=0, atol=1e-14)
    f = gp_function_sample(40, 32, 3)  # padded to 40 points
    for g in range(3):
        params = samples.parameters(g, capacity=40)
        values = np.array([np.asarray(f(x, params)).ravel() for x in xi])
        np.testing.assert_allclose(values, first[g], rtol=0, atol=1e-12)
    assert not np.allclose(first[0], first[1])  # different samples differ


def test_function_samples_have_the_posterior_mean_and_covariance(model) -> None:
    """Sample mean and covariance match (5.12)-(5.13) within Monte Carlo tolerance.

    Every sample draws its own random features, so the prior part's covariance is the SE
    kernel in expectation and the pathwise update makes the samples' mean and covariance
    the posterior's exactly in expectation; the tolerance is five Monte Carlo standard
    errors of a Gaussian (mean: ``sqrt(C_ii / G)``; covariance: ``sqrt((C_ii C_jj +
    C_ij^2) / G)``), with G = 3000 samples.
    """
    G = 3000
    samples = draw_function_samples(model, G, n_features=128, seed=11)
    rng = np.random.default_rng(5)
    points = np.vstack([model.X[:2] + 0.3 * rng.normal(size=(2, 6)), rng.normal(size=(2, 6))])
    values = samples.evaluate(points)
    mean = model.predict(points)[0]
    for j in range(3):
        cov = latent_covariance(model, j, points, points)
        d = np.sqrt(np.diag(cov))
        assert np.all(np.abs(values[:, :, j].mean(axis=0) - mean[:, j]) <= 5 * d / np.sqrt(G))
        tolerance = 5 * np.sqrt((np.outer(d**2, d**2) + cov**2) / G)
        assert np.all(np.abs(np.cov(values[:, :, j].T) - cov) <= tolerance)


def test_sampled_plant_adds_the_sample_to_the_nominal_wrench(model) -> None:
    """Model mode: W = h(u) + g'(h(u)) on the torques; true mode: the mismatch plant alone."""
    omav = OmavParams.reference()
    samples = draw_function_samples(model, 1, n_features=16, seed=0)
    plant = sampled_plant(model.n_points, 16, (3, 4, 5))
    layout = sampled_plant_layout(model.n_points, 16, 3)
    draw = DefaultMismatch(omav, seed=2).casadi_block()
    u = np.r_[np.full(12, 3.4), np.linspace(-0.2, 0.2, 6)]
    state = np.zeros(MISMATCH_STATE.size)
    model_params = layout.pack(mismatch=draw.params, true_plant=0.0, sample=samples.parameters(0))
    wrench, _ = plant(u, np.zeros(13), 1e-3, state, model_params)
    nominal = np.asarray(actuation_map()(u, omav.vector())).ravel()
    expected = nominal.copy()
    expected[3:] += samples.evaluate(nominal[None])[0, 0]
    np.testing.assert_allclose(np.asarray(wrench).ravel(), expected, rtol=0, atol=1e-12)
    true_params = layout.pack(mismatch=draw.params, true_plant=1.0,
                              sample=zero_sample_parameters(model.n_points, 16, 3))  # fmt: skip
    wrench, _ = plant(u, np.zeros(13), 1e-3, state, true_params)
    reference, _ = draw.function(u, np.zeros(13), 1e-3, state, draw.params)
    np.testing.assert_allclose(np.asarray(wrench), np.asarray(reference), rtol=0, atol=1e-12)


def test_dft_parametrisation_reproduces_a_known_signal() -> None:
    """Coefficients read off NumPy's FFT of a two-tone signal re-synthesise it (6.16)."""
    period, n = 10.0, 1000
    t = np.arange(n) * period / n
    tones = {0: [(0.4, 0.8), (1.3, -0.5)], 1: [(0.7, 1.1), (1.9, 0.3)],
             2: [(0.2, -0.6), (1.0, 0.9)]}  # fmt: skip
    signal = np.stack([sum(a * np.cos(2 * np.pi * f * t) for f, a in tones[i])
                       for i in range(3)], axis=1)  # fmt: skip
    layout = deviation_layout(2)
    theta = np.empty(layout.size)
    spectrum = np.fft.rfft(signal, axis=0)
    freqs = np.fft.rfftfreq(n, period / n)
    for i in range(3):
        bins = np.sort(np.argsort(-np.abs(spectrum[:, i]))[:2])
        for k, b in enumerate(bins):
            theta[layout["frequency"]][i * 2 + k] = freqs[b]
            # the real part of (6.16) with the thesis's 1/P: c = P * 2 Re(X_b) / n
            theta[i * 2 + k + layout["frequency"].stop] = 2 * 2 * spectrum[b, i].real / n
    _, _, acceleration = dft_deviation_numeric(t, theta, 2)
    np.testing.assert_allclose(acceleration, signal, rtol=0, atol=1e-9)
    # the CasADi form and its derivatives agree with the closed forms
    ts, th = ca.SX.sym("t"), ca.SX.sym("theta", layout.size)
    angle, rate, acc = dft_deviation(ts, th, 2)
    f = ca.Function("f", [ts, th], [angle, ca.jacobian(angle, ts), ca.jacobian(rate, ts), acc])
    a_num, r_num, e_num = dft_deviation_numeric([3.3], theta, 2)
    values = [np.asarray(v).ravel() for v in f(3.3, theta)]
    np.testing.assert_allclose(values[0], a_num[0], atol=1e-12)
    np.testing.assert_allclose(values[1], r_num[0], atol=1e-12)
    np.testing.assert_allclose(values[2], e_num[0], atol=1e-12)
    np.testing.assert_allclose(values[3], e_num[0], atol=1e-12)


def test_informative_trajectory_deviates_from_rest_at_the_acceleration_level() -> None:
    """The family starts on the task; a small deviation shows as delta_alpha in omega_dot."""
    task = trajectory("attitude8")
    family = informative_trajectory(task)
    np.testing.assert_allclose(family.with_theta(task_theta()).sample(4.2).rotation,
                               task.sample(4.2).rotation, atol=1e-14)  # fmt: skip
    theta = sample_deviations(1, seed=3)[0] * np.r_[np.ones(6), np.full(6, 1e-3)]
    deviated = family.with_theta(theta)
    start, base = deviated.sample(0.0), task.sample(0.0)
    np.testing.assert_allclose(start.rotation, base.rotation, atol=1e-14)
    np.testing.assert_allclose(start.omega, base.omega, atol=1e-14)
    # about a task at rest (the pitching trajectory's first second) the deviation's angular
    # acceleration is delta_alpha to first order (here 1e-3 of the bounds: 1e-6 relative)
    pitch = trajectory("pitch")
    at_rest = informative_trajectory(pitch).with_theta(theta)
    for t in (0.3, 0.8):
        _, _, alpha = dft_deviation_numeric([t], theta, 2)
        difference = at_rest.sample(t).omega_dot - pitch.sample(t).omega_dot
        np.testing.assert_allclose(difference, alpha[0], rtol=0, atol=1e-3 * np.abs(alpha).max())
    wide = informative_trajectory(attitude_figure8()).with_theta(task_theta(), [np.deg2rad(43)])
    np.testing.assert_allclose(wide.sample(2.0).omega_dot,
                               trajectory("attitude8-wide").sample(2.0).omega_dot, atol=1e-13)
    with pytest.raises(ParameterError, match="theta"):
        family.with_theta(np.zeros(12))  # zero frequencies


def test_sampled_deviations_respect_their_bounds() -> None:
    bounds = DeviationBounds()
    theta = sample_deviations(500, bounds, seed=0)
    layout = deviation_layout(2)
    f, c = theta[:, layout["frequency"]], theta[:, layout["magnitude"]]
    assert f.min() >= bounds.frequency_min_hz and f.max() <= bounds.frequency_max_hz
    assert np.all(np.abs(c) <= bounds.acceleration_max)
    _, _, acc = dft_deviation_numeric(np.linspace(0, 10, 200), theta[0], 2)
    assert np.abs(acc).max() <= bounds.acceleration_max
    angle, _, _ = dft_deviation_numeric(np.linspace(0, 10, 2001), theta[0], 2)
    assert np.abs(angle).max() <= 2 * bounds.angle_max_rad + 1e-12
    with pytest.raises(ParameterError, match="frequency_min_hz"):
        DeviationBounds(frequency_min_hz=3.0)


def test_neighbourhood_contains_the_task_points_and_samples_uniformly() -> None:
    """(6.13): every simulated task point is inside; the weighted points are uniform on it."""
    rng = np.random.default_rng(0)
    s = np.linspace(0, 2 * np.pi, 400)
    runs = [np.c_[np.cos(s), np.sin(2 * s), 0.1 * s, np.zeros((400, 3))] + 0.01 * rng.normal(
        size=(400, 6)) for _ in range(3)]  # fmt: skip
    achieved = [r + 0.05 for r in runs]
    scale = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
    epsilon = epsilon_from_runs(runs, achieved, scale)
    np.testing.assert_allclose(epsilon, np.linalg.norm(0.05 / scale))
    hood = TaskNeighbourhood(np.vstack(runs), scale, epsilon)
    assert hood.contains(np.vstack(runs)).all()
    assert not hood.contains(np.full((1, 6), 3.0)).any()
    points, weights = hood.sample(4000, seed=1)
    assert hood.contains(points).all()
    assert abs(weights.sum() - 1) < 1e-12
    # uniformity against rejection sampling from the bounding box (the thesis's procedure)
    low = np.vstack(runs).min(axis=0) - epsilon * scale
    high = np.vstack(runs).max(axis=0) + epsilon * scale
    box = rng.uniform(low, high, size=(400_000, 6))
    inside = box[hood.contains(box)]
    assert inside.shape[0] > 500
    for axis, cut in ((0, 0.0), (2, 0.3)):
        share_box = np.mean(inside[:, axis] > cut)
        share_weighted = weights @ (points[:, axis] > cut)
        assert abs(share_box - share_weighted) < 0.05


def test_neighbourhood_samples_a_dwelling_task_uniformly_with_even_weights() -> None:
    """A task that dwells (thousands of equal inputs at its ends) is still sampled uniformly,
    and most points carry weight: the proposal draws from a net of the inputs, not from them."""
    rng = np.random.default_rng(3)
    sweep = np.c_[np.linspace(0, 1, 60), np.zeros((60, 5))]
    dwell = np.zeros((3000, 6)) + 1e-4 * rng.normal(size=(3000, 6))
    centres = np.vstack([dwell, sweep, dwell + [1, 0, 0, 0, 0, 0]])
    hood = TaskNeighbourhood(centres, np.ones(6), 0.1)
    points, weights = hood.sample(3000, seed=2)
    assert hood.contains(points).all()
    assert effective_points(weights) > 0.5 * len(weights)
    # uniform on the union, against rejection sampling from the bounding box: the share of
    # the tube's middle, where the dwells' balls do not reach
    box = rng.uniform([-0.1] + [-0.1] * 5, [1.1] + [0.1] * 5, size=(2_000_000, 6))
    inside = box[hood.contains(box)]
    assert inside.shape[0] > 2000
    share_box = np.mean((inside[:, 0] > 0.1) & (inside[:, 0] < 0.9))
    share_weighted = weights @ ((points[:, 0] > 0.1) & (points[:, 0] < 0.9))
    assert abs(share_box - share_weighted) < 0.03


def test_informative_cost_is_the_weighted_mean_of_the_summed_variance() -> None:
    variance = np.array([[1.0, 2.0], [3.0, 0.0]])
    assert informative_cost(variance, np.array([0.25, 0.75])) == 0.25 * 3 + 0.75 * 3


def test_compensation_block_with_the_model_in_its_parameters(model) -> None:
    """The SX block of a padded model equals compensation_step along a command sequence."""
    settings = CompensatorSettings(variance="exact", max_iterations=3)
    compensator = GPCompensator(model, settings)
    block = compensator.casadi_block(capacity=41)
    assert block.function is compensation_block(41, (3, 4, 5), settings)
    np.testing.assert_array_equal(block.params, compensation_parameters(model, settings, 41))
    state, reference = np.zeros(6), np.zeros(6)
    rng = np.random.default_rng(9)
    for k in range(30):
        wrench = np.r_[0.5 * rng.normal(size=3), 0.3 * np.sin(0.2 * k) + 0.2 * rng.normal(size=3)]
        out = block.function(wrench, np.zeros(18), 0.0, state, block.params)
        state = np.asarray(out[1]).ravel()
        step = compensation_step(model, settings, wrench, reference)
        reference = step.delta_w
        np.testing.assert_allclose(state, reference, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(out[0]).ravel(), wrench + reference, atol=1e-12)
    with pytest.raises(ParameterError, match="capacity"):
        compensation_parameters(model, settings, capacity=10)
    with pytest.raises(ParameterError, match="variance"):
        GPCompensator(model).casadi_block()  # the default settings use the local variance


def test_learned_torque_gain_of_a_linear_residual() -> None:
    """Data of ``g_M = A M_cmd`` spread in 6-D: the gain is ``sigma_min(I + A)``."""
    rng = np.random.default_rng(3)
    a = np.array([[-0.3, 0.1, 0.0], [0.05, -0.5, 0.1], [0.0, 0.2, -0.1]])
    X = rng.uniform(-1.0, 1.0, size=(80, 6))
    Z = X[:, 3:] @ a.T
    gp = GPModel.from_data(X, Z, output_index=[3, 4, 5], lengthscale=np.full((3, 6), 5.0),
                           signal_variance=[1.0] * 3, noise_variance=[1e-6] * 3,
                           mean=[0.0] * 3)  # fmt: skip
    points = rng.uniform(-0.3, 0.3, size=(5, 6))
    gain = learned_torque_gain(gp, points)
    expected = np.linalg.svd(np.eye(3) + a, compute_uv=False)[-1]
    np.testing.assert_allclose(gain, expected, atol=0.02)
    # the same from finite differences of the posterior mean
    h, xi = 1e-5, points[0]
    jac = np.column_stack([(gp.predict(xi + h * e)[0][0] - gp.predict(xi - h * e)[0][0]) / (2 * h)
                           for e in np.eye(6)[3:]])  # fmt: skip
    fd = np.linalg.svd(np.eye(3) + jac, compute_uv=False)[-1]
    assert abs(fd - gain[0]) < 1e-6
    with pytest.raises(ParameterError, match="inputs"):
        learned_torque_gain(gp, np.zeros((2, 5)))


def test_prediction_error_on_test_data() -> None:
    """Nominal: ``|I^-1 (M_cmd - M)|``; a model interpolating the residual: near zero."""
    omav = OmavParams.reference()
    rng = np.random.default_rng(5)
    commands = np.c_[rng.normal(0, 2, (40, 2)), 39 + rng.normal(0, 1, 40),
                     rng.normal(0, 0.5, (40, 3))]  # fmt: skip
    residual = np.c_[0.1 * np.sin(commands[:, 0]), 0.05 * commands[:, 4], 0.02 + 0 * commands[:, 5]]
    produced = commands[:, 3:] + residual
    inertia_inv = np.linalg.inv(omav.inertia)
    nominal = acceleration_prediction_error(None, commands, produced, omav)
    np.testing.assert_allclose(nominal, np.abs(residual @ inertia_inv.T).mean(axis=0),
                               rtol=1e-12)  # fmt: skip
    gp = GPModel.from_data(commands, residual, output_index=[3, 4, 5],
                           lengthscale=np.full((3, 6), 3.0), signal_variance=[0.01] * 3,
                           noise_variance=[1e-10] * 3, mean=[0.0] * 3)  # fmt: skip
    learned = acceleration_prediction_error(gp, commands, produced, omav)
    assert np.all(learned < 1e-3 * nominal)
    with pytest.raises(ParameterError, match="torque"):
        acceleration_prediction_error(gp, commands, produced[:, :2], omav)
    with pytest.raises(ParameterError, match="wrench_cmd"):
        acceleration_prediction_error(None, commands[:, :5], produced, omav)


def test_torque_calibration_is_one_for_a_gp_sample_and_large_for_a_biased_residual() -> None:
    """Data drawn from the GP's own prior (joint Gaussian over training and test inputs, the
    kernel (5.14) written out here): the squared error over the predicted variance is near 1,
    for the latent function and, with the noise variance, for noisy test targets. The same
    data shifted by a bias the kernel cannot hold: far above 1."""
    rng = np.random.default_rng(11)
    n_train, n_test, ell, sf2, sn2 = 60, 400, 1.5, 0.04, 0.01
    X = rng.uniform(-2.0, 2.0, size=(n_train + n_test, 6))
    d2 = ((X[:, None, :] - X[None, :, :]) ** 2).sum(axis=2) / ell**2
    K = sf2 * np.exp(-0.5 * d2) + 1e-10 * np.eye(len(X))
    f = np.linalg.cholesky(K) @ rng.standard_normal((len(X), 3))
    Z = f + np.sqrt(sn2) * rng.standard_normal(f.shape)
    gp = GPModel.from_data(X[:n_train], Z[:n_train], output_index=[3, 4, 5],
                           lengthscale=np.full((3, 6), ell), signal_variance=[sf2] * 3,
                           noise_variance=[sn2] * 3, mean=[0.0] * 3)  # fmt: skip
    commands = X[n_train:]
    produced = commands[:, 3:] + f[n_train:]  # the latent function: no measurement noise
    ratio = torque_calibration(gp, commands, produced)
    assert ratio.shape == (3,)
    assert np.all((ratio > 0.7) & (ratio < 1.35))
    measured = commands[:, 3:] + Z[n_train:]  # with the noise the GP's noise variance models
    noisy = torque_calibration(gp, commands, measured, noisy=True)
    assert np.all((noisy > 0.7) & (noisy < 1.35))
    # the noise variance counted for noise-free targets: too small a ratio
    assert np.all(torque_calibration(gp, commands, produced, noisy=True) < 0.85)
    biased = torque_calibration(gp, commands, produced + 3 * np.sqrt(sf2))
    assert np.all(biased > 5.0)
    with pytest.raises(ParameterError, match="torque"):
        torque_calibration(gp, commands, produced[:, :2])


def test_premise_errors_have_the_posterior_variance_after_the_update() -> None:
    """Under the premise the mean squared error of the conditioned model at a test input is
    the latent variance after adding the set's inputs: the rank-k update's VarianceUpdate."""
    rng = np.random.default_rng(4)
    prior_X = rng.normal(0.0, 1.0, (15, 6))
    model = GPModel.from_data(prior_X, 0.05 * np.cos(prior_X[:, 3:]), output_index=[3, 4, 5],
                              lengthscale=np.full((3, 6), 1.2), signal_variance=[0.02, 0.01, 0.03],
                              noise_variance=[1e-3, 5e-4, 2e-3], mean=[0.0] * 3)  # fmt: skip
    test = rng.normal(0.0, 1.0, (8, 6))
    sets = [rng.normal(0.0, 1.0, (10, 6)), test[:4] + 0.1]
    errors = premise_errors(model, sets, test, samples=4000, seed=0)
    update = VarianceUpdate(model, test)
    for i, X in enumerate(sets):
        expected = update.variance_after(X)  # (8, 3)
        np.testing.assert_allclose(np.mean(errors[i] ** 2, axis=0), expected, rtol=0.08)


def test_premise_correlation_ranks_sets_by_their_distance_from_the_test_inputs() -> None:
    """If the residual is a sample of the model's own posterior, data at the test inputs give
    a smaller error than data less than a lengthscale away, which beat data far away: costs
    in that order correlate +1 in nearly every sample, reversed -1. Five copies of one set
    differ by their noise draws only: no correlation on average."""
    omav = OmavParams.reference()
    rng = np.random.default_rng(3)
    prior_X = rng.normal(0.0, 1.0, (20, 6))
    model = GPModel.from_data(prior_X, 0.05 * np.sin(prior_X[:, 3:]), output_index=[3, 4, 5],
                              lengthscale=np.ones((3, 6)), signal_variance=[0.01] * 3,
                              noise_variance=[1e-4] * 3, mean=[0.0] * 3)  # fmt: skip
    test = rng.normal(0.0, 1.0, (40, 6)) + 3.0
    sets = [test + 0.01 * rng.normal(size=test.shape), test + 0.3, test + 6.0]
    rho = premise_correlation(model, sets, [1.0, 2.0, 3.0], test, omav, samples=50, seed=1)
    assert rho.shape == (50,) and np.mean(rho == 1.0) > 0.9
    reversed_rho = premise_correlation(model, sets, [3.0, 2.0, 1.0], test, omav, samples=50,
                                       seed=1)  # fmt: skip
    np.testing.assert_array_equal(reversed_rho, -rho)
    same = premise_correlation(model, [sets[1]] * 5, [1.0, 2.0, 3.0, 4.0, 5.0], test, omav,
                               samples=400, seed=2)  # fmt: skip
    assert abs(np.mean(same)) < 0.1
    with pytest.raises(ParameterError, match="costs"):
        premise_correlation(model, sets, [1.0, 2.0], test, omav)


def test_study_rejects_an_unknown_plant(capsys, tmp_path) -> None:
    from omnispin.toolbox.cli.main import main

    assert main(["study", "omav-informative", "--plant", "bogus", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "plant" in err and "Traceback" not in err


def test_study_refuses_to_resume_a_run_of_another_plant(tmp_path) -> None:
    import json
    from dataclasses import asdict

    from omnispin.studies import omav_informative

    interrupted = {"plant": "default", "first_seed": 0,
                   "config": asdict(omav_informative.StudyConfig.quick())}  # fmt: skip
    (tmp_path / "run.json").write_text(json.dumps(interrupted))
    with pytest.raises(ParameterError, match="resume"):
        omav_informative.run(tmp_path, quick=True, plant="partb2", resume=True, progress=False)


def test_study_resumes_after_a_line_cut_short(tmp_path) -> None:
    """A result written after an interrupted one is read back on the next resume."""
    from omnispin.studies.omav_informative import _append, _results

    path = tmp_path / "results.jsonl"
    _append(path, "correlation/seed0", {"value": 1})
    _append(path, "comparison/seed0", {"value": 2})
    path.write_bytes(path.read_bytes()[:-7])  # killed while writing the second line
    assert _results(path, resume=True) == {"correlation/seed0": {"value": 1}}
    _append(path, "comparison/seed0", {"value": 3})
    assert _results(path, resume=True) == {"correlation/seed0": {"value": 1},
                                           "comparison/seed0": {"value": 3}}  # fmt: skip
    assert _results(path, resume=False) == {} and not path.exists()


@pytest.fixture(scope="module")
def small_loop():
    """A compiled loop of the 26-degree attitude figure-8 for a few flights (10 s to compile)."""
    from omnispin.toolbox.learning.informative import InformativeLoop

    settings = CompensatorSettings(max_iterations=1)
    return InformativeLoop(OmavParams.reference(), trajectory("attitude8"), capacity=16,
                           n_features=8, settings=settings)  # fmt: skip


def _small_search_settings():
    from omnispin.toolbox.learning.informative import InformativeSettings

    return InformativeSettings(n_candidates=3, task_runs=2, neighbourhood_points=200,
                               score_points=10)


def test_search_flies_in_one_compiled_batch_and_matches_the_python_loop(model, small_loop) -> None:
    """A small search end to end; a sampled-plant flight of the batch equals ``simulate``."""
    from omnispin.toolbox.learning.informative import Flight, search_informative
    from omnispin.toolbox.omav import SimulationConfig, simulate

    omav, loop = OmavParams.reference(), small_loop
    rng = np.random.default_rng(0)
    X = np.c_[rng.normal(0, 3, (12, 2)), 39 + rng.normal(0, 1, 12), rng.normal(0, 0.1, (12, 3))]
    prior = GPModel.from_data(X, 0.2 + 0.02 * rng.normal(size=(12, 3)), output_index=[3, 4, 5],
                              lengthscale=np.tile([20, 20, 20, 1, 1, 1.0], (3, 1)),
                              signal_variance=[0.01] * 3, noise_variance=[1e-4] * 3,
                              mean=[0.2] * 3)  # fmt: skip
    result = search_informative(loop, prior, settings=_small_search_settings(), seed=1)
    assert result.costs.shape == (3,) and np.all(np.isfinite(result.costs))
    assert result.best == int(np.argmin(result.costs))
    assert np.all(result.costs < result.prior_cost)  # data never raise the variance
    assert set(result.timing_s) == {"simulation", "neighbourhood", "subsampling",
                                    "posterior_update"}  # fmt: skip
    # one batch flight against the Python loop with the same blocks
    samples = draw_function_samples(prior, 1, n_features=8, seed=3)
    flight = Flight(result.theta, loop.compensator(prior), loop.model_plant(samples, 0), 5)
    batch = loop.fly([flight], duration_s=0.4)
    blocks = loop.flight_blocks(flight)
    python = simulate(omav, loop.family.with_theta(result.theta), plant=blocks["plant"],
                      compensator=blocks["compensator"], config=SimulationConfig(seed=5),
                      duration_s=0.4)  # fmt: skip
    np.testing.assert_allclose(batch.state[0], python.state, rtol=0, atol=1e-8)


def test_active_learner_round_flies_the_informative_trajectory_and_refits(small_loop) -> None:
    """One outer-loop round (section 3.3): search, fly the chosen trajectory, add, refit."""
    from omnispin.toolbox.learning.informative import ActiveLearner, Flight, flight_data

    loop = small_loop
    true_plant = DefaultMismatch(loop.params, seed=0)
    learner = ActiveLearner(loop, true_plant, restarts=1, seed=0)
    prior = learner.add(learner.collect([task_theta()], model=None), [10])
    prior_inputs = learner.inputs.copy()
    assert prior_inputs.shape == (10, 6) and prior.n_points == 10

    result = learner.iterate(5, settings=_small_search_settings(), seed=1)  # 15: the capacity
    assert learner.inputs.shape == (15, 6) and learner.model.n_points == 15
    np.testing.assert_array_equal(learner.inputs[:10], prior_inputs)  # data are kept
    assert learner.model is not prior
    # the 5 new points are samples of a true flight of the chosen trajectory, flown with the
    # model from before the round (the learner's second flight: noise seed 1)
    flight = Flight(result.theta, loop.compensator(prior), loop.true_plant(true_plant), 1)
    commands, _ = flight_data(loop.fly([flight]), 0, loop.params)
    distance = np.min(np.linalg.norm(learner.inputs[10:, None] - commands[None], axis=2), axis=1)
    np.testing.assert_allclose(distance, 0.0, atol=1e-12)
    task = Flight(task_theta(), loop.compensator(prior), loop.true_plant(true_plant), 1)
    task_commands, _ = flight_data(loop.fly([task]), 0, loop.params)
    assert not np.allclose(task_commands, commands)  # the round did not fly the task
