"""The compensation solver (5.15)-(5.20): its properties, and Python = C = CasADi."""

import ctypes

import numpy as np
import pytest
from omnispin.solvers.codegen import DOUBLE_P, pointer
from omnispin.solvers.compensation import (
    STATUS_CODES,
    CompensatorSettings,
    GPCompensator,
    compensation_function,
    compensation_step,
    local_variance,
    sigmoid,
)
from omnispin.solvers.compensation_codegen import (
    _VARIANCE_MODE,
    CompiledCompensation,
    _c_settings,
    _CInfo,
    _CState,
)
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.bench.compensation import feedforward_wrench, synthetic_mismatch
from omnispin.toolbox.params import ParameterError

TOL = 1e-12


@pytest.fixture(scope="module")
def sequence():
    """A warm-started command sequence: the pitching manoeuvre, then far from the data, then
    faults (NaN, Inf, 1e30), then back."""
    pitch = feedforward_wrench("pitch", excitation=0.2, seed=3)[::4]
    far = pitch[-20:] + np.array([30.0, -25.0, 20.0, 3.0, -3.0, 2.0])
    faults = pitch[:4].copy()
    faults[0, 1] = np.nan
    faults[1, 4] = np.inf
    faults[2, 0] = 1e30
    faults[3, 5] = -np.inf
    return np.vstack([pitch, far, faults, pitch[:30]])


@pytest.fixture(scope="module")
def compiled(mismatch_model):
    return CompiledCompensation.build(mismatch_model, CompensatorSettings())


def _python_run(model, settings, sequence):
    prev = np.zeros(6)
    steps = []
    for w in sequence:
        step = compensation_step(model, settings, w, prev)
        prev = step.delta_w
        steps.append(step)
    return steps


def test_solution_satisfies_5_17_and_cancels_a_learnable_mismatch(mismatch_model):
    commands = feedforward_wrench("pitch", excitation=0.2, seed=4)[::10]
    settings = CompensatorSettings(sigma_threshold=10.0)  # filter off: check dW* itself
    for w in commands:
        step = compensation_step(mismatch_model, settings, w, np.zeros(6))
        assert step.status == "accepted"
        xi = w + step.delta_w_star
        residual = step.delta_w_star[3:] + mismatch_model.predict(xi)[0][0]
        assert np.max(np.abs(residual)) < 1e-5  # (5.17)
        np.testing.assert_array_equal(step.delta_w_star[:3], 0.0)  # forces not modelled
        true_mismatch = synthetic_mismatch(xi)[0]
        produced = xi + true_mismatch  # the true plant (5.10)
        # W - W_des = g - mu at W_cmd: what is left is exactly the model's error there ...
        model_error = true_mismatch[3:] - mismatch_model.predict(xi)[0][0]
        np.testing.assert_allclose((produced - w)[3:], model_error, atol=1e-5)
        # ... and the learned model is good on this manoeuvre
        assert np.max(np.abs(model_error)) < 0.03


@pytest.mark.parametrize(
    "settings",
    [
        CompensatorSettings(),
        CompensatorSettings(variance="exact", max_iterations=3),
        CompensatorSettings(variance="local", local_points=20, regularization=1e-3),
        CompensatorSettings(
            wrench_min=(-50, -50, 0, -0.1, -0.1, -0.35), wrench_max=(50, 50, 60, 0.1, 0.1, 0.0),
            sigma_threshold=0.05, sigmoid_slope=200.0, filter_gain=0.9,
        ),
    ],
    ids=["default", "exact", "local20-regularized", "bounds-filter"],
)
def test_generated_c_equals_python(mismatch_model, sequence, settings):
    steps = _python_run(mismatch_model, settings, sequence)
    compiled = CompiledCompensation.build(mismatch_model, settings)
    out = compiled.run(settings, sequence)
    for k, step in enumerate(steps):
        assert step.status_code == out["status"][k], k
        assert step.iterations == out["iterations"][k], k
        np.testing.assert_allclose(out["delta_w"][k], step.delta_w, rtol=0, atol=TOL)
        assert abs(out["sigma"][k] - step.sigma) <= TOL and abs(out["beta"][k] - step.beta) <= TOL
    statuses = {s.status for s in steps}
    assert {"accepted", "nonfinite_input", "out_of_range"} <= statuses


def test_casadi_unrolled_form_equals_python(mismatch_model, sequence):
    settings = CompensatorSettings(variance="exact")
    function = compensation_function(mismatch_model, settings)
    params = [settings.filter_gain, settings.sigmoid_slope, settings.sigma_threshold]
    state = np.zeros(6)
    for step, w in zip(_python_run(mismatch_model, settings, sequence), sequence, strict=True):
        w_cmd, state = (np.asarray(v).ravel() for v in function(w, state, params))
        np.testing.assert_allclose(state, step.delta_w, rtol=0, atol=TOL)
        if np.all(np.isfinite(w)):
            np.testing.assert_allclose(w_cmd, w + step.delta_w, rtol=0, atol=TOL)


def test_casadi_external_runs_the_compiled_code(mismatch_model, sequence):
    compensator = GPCompensator(mismatch_model, backend="c")
    function = compensator.casadi_function()
    params = [0.98, 50.0, 0.2]
    state = np.zeros(6)
    reference = GPCompensator(mismatch_model)
    for w in sequence[:60]:
        w_cmd, state = (np.asarray(v).ravel() for v in function(w, state, params))
        np.testing.assert_allclose(w_cmd, reference(w), rtol=0, atol=TOL)


def test_compensator_block(mismatch_model, sequence):
    python, c = GPCompensator(mismatch_model), GPCompensator(mismatch_model, backend="c")
    for w in sequence[:40]:
        np.testing.assert_allclose(c(w, t=0.0, estimate=None), python(w), rtol=0, atol=TOL)
        assert (c.status, c.iterations) == (python.status, python.iterations)
        assert abs(c.sigma - python.sigma) <= TOL and abs(c.beta - python.beta) <= TOL
    assert np.any(python.delta_w != 0.0)
    python.reset()
    assert python.status == "reset" and np.all(python.delta_w == 0.0)
    with pytest.raises(ParameterError):
        GPCompensator(mismatch_model, backend="fortran")


def test_acceptance_rule(mismatch_model):
    w = feedforward_wrench("pitch")[200]
    settings = CompensatorSettings(max_iterations=0, sigma_threshold=10.0)
    # No iteration from dW = 0: the cost is |mu(W_des)|^2 > 1e-4, and dW = 0 is not worse.
    assert compensation_step(mismatch_model, settings, w, np.zeros(6)).status == "zero"
    # A bad warm start costs more than dW = 0: keep dW = 0.
    bad = np.array([0, 0, 0, 1.0, 1.0, 1.0])
    step = compensation_step(mismatch_model, settings, w, bad)
    assert step.status == "zero" and np.all(step.delta_w_star == 0.0)
    # A warm start near the solution, off by more than 1e-2 N m: kept as the better one.
    solution = compensation_step(mismatch_model, settings.replace(max_iterations=10), w,
                                 np.zeros(6)).delta_w_star
    step = compensation_step(mismatch_model, settings, w, solution + [0, 0, 0, 0.02, 0, 0])
    assert step.status == "best_effort" and step.cost >= 1e-4
    np.testing.assert_allclose(step.delta_w_star, solution + [0, 0, 0, 0.02, 0, 0])


def test_uncertainty_filter(mismatch_model):
    far = feedforward_wrench("pitch")[0] + np.array([60.0, 60.0, 60.0, 5.0, 5.0, 5.0])
    settings = CompensatorSettings(variance="exact")
    prev = np.array([0, 0, 0, 0.1, -0.2, 0.3])
    step = compensation_step(mismatch_model, settings, far, prev)
    variance = mismatch_model.predict(far + step.delta_w_star)[1][0]
    assert step.sigma == pytest.approx(np.sqrt(variance.max()), rel=1e-12)  # (5.20)
    near = compensation_step(mismatch_model, settings, far - [60, 60, 60, 5, 5, 5], prev)
    assert step.sigma > 2 * near.sigma and step.beta > near.beta
    beta = sigmoid(settings.sigmoid_slope * (step.sigma - settings.sigma_threshold))
    assert step.beta == pytest.approx(beta, rel=1e-12)
    expected = settings.filter_gain * beta * prev + (1 - beta) * step.delta_w_star  # (5.19)
    np.testing.assert_allclose(step.delta_w, expected, rtol=0, atol=1e-15)
    # Switched off by a huge threshold: dW = dW*.
    off = compensation_step(mismatch_model, settings.replace(sigma_threshold=1e9), far, prev)
    assert off.beta == 0.0
    np.testing.assert_array_equal(off.delta_w, off.delta_w_star)
    assert sigmoid(1e4) == 1.0 and sigmoid(-1e4) == 0.0


def test_local_variance_is_an_upper_bound_equal_to_exact_for_all_points(mismatch_model, rng):
    model = mismatch_model
    inv_ls2 = 1.0 / model.lengthscale**2
    for xi in np.asarray(model.X)[:10] + rng.normal(size=(10, 6)) * [3, 3, 3, .2, .2, .2]:
        exact = model.predict(xi)[1][0]
        k = model.kernel_vectors(xi)
        for out in range(model.n_outputs):
            bounds = [local_variance(model, out, k[out], m, inv_ls2) for m in (1, 4, 8, 30)]
            assert all(b >= exact[out] - 1e-12 for b in bounds)
            assert all(a >= b - 1e-12 for a, b in zip(bounds, bounds[1:], strict=False))
            full = local_variance(model, out, k[out], model.n_points, inv_ls2)
            assert full == pytest.approx(exact[out], abs=1e-10)


def test_faults_give_zero_compensation_and_reset(mismatch_model):
    settings = CompensatorSettings()
    prev = np.array([0, 0, 0, 0.1, 0.1, 0.1])
    good = feedforward_wrench("pitch")[0]
    for bad, status in ((np.nan, "nonfinite_input"), (np.inf, "nonfinite_input"),
                        (1e30, "out_of_range")):
        w = good.copy()
        w[2] = bad
        step = compensation_step(mismatch_model, settings, w, prev)
        assert step.status == status
        assert np.all(step.delta_w == 0.0) and np.all(step.delta_w_star == 0.0)
    step = compensation_step(mismatch_model, settings, good, [0, 0, 0, np.nan, 0, 0])
    assert step.status == "nonfinite_input" and np.all(step.delta_w == 0.0)


def test_settings_are_validated():
    for field, value in (("filter_gain", 1.0), ("sigmoid_slope", 0.0), ("max_iterations", -1),
                         ("variance", "approx"), ("local_points", 0), ("wrench_limit", np.inf),
                         ("accept_cost", np.nan)):
        with pytest.raises(ParameterError) as info:
            CompensatorSettings(**{field: value})
        assert info.value.field == field
    with pytest.raises(ParameterError):
        CompensatorSettings(wrench_min=(0,) * 6, wrench_max=(-1,) * 6)
    with pytest.raises(ParameterError):
        compensation_function(GPModel.from_data(
            np.eye(6), np.zeros((6, 1)), output_index=[3], lengthscale=np.ones((1, 6)),
            signal_variance=[1.0], noise_variance=[0.1], mean=[0.0]), CompensatorSettings())


def test_c_defaults_match_the_settings(compiled):
    c = compiled.default_settings_struct()
    s = CompensatorSettings()
    assert (c.filter_gain, c.sigmoid_slope, c.sigma_threshold) == (
        s.filter_gain, s.sigmoid_slope, s.sigma_threshold)
    assert (c.max_iterations, c.variance_mode, c.local_points) == (s.max_iterations, 1, 8)
    assert compiled.check_settings(s) and not compiled.check_settings(s.replace(local_points=9))


def test_c_posterior_equals_python(compiled, mismatch_model, rng):
    for xi in np.asarray(mismatch_model.X)[:5] + rng.normal(size=(5, 6)):
        mean, jac = mismatch_model.mean_jacobian(xi)
        c_mean, c_jac = compiled.mean_jacobian(xi)
        np.testing.assert_allclose(c_mean, mean, rtol=0, atol=TOL)
        np.testing.assert_allclose(c_jac, jac, rtol=0, atol=TOL)
        np.testing.assert_allclose(compiled.variance(xi, "exact"),
                                   mismatch_model.predict(xi)[1][0], rtol=0, atol=TOL)


def test_c_local_variance_on_more_points_than_the_model_is_the_exact_variance(rng):
    """local_points above the model's size: conditioning on every point, the exact (5.13)."""
    X = rng.normal(size=(6, 6))
    model = GPModel.from_data(X, rng.normal(size=(6, 1)), output_index=[3],
                              lengthscale=np.full((1, 6), 2.0), signal_variance=[0.5],
                              noise_variance=[0.01], mean=[0.0])  # fmt: skip
    small = CompiledCompensation.build(model, CompensatorSettings(local_points=20))
    for xi in X + 0.3 * rng.normal(size=X.shape):
        np.testing.assert_allclose(small.variance(xi, "local", 20), small.variance(xi, "exact"),
                                   rtol=0, atol=TOL)  # fmt: skip
        assert small.variance(xi, "local", 2) >= small.variance(xi, "exact") - TOL


def test_c_posterior_of_a_nonfinite_input_is_an_error_with_finite_outputs(compiled,
                                                                          mismatch_model):
    lib, n_out = compiled._lib, mismatch_model.n_outputs
    prior = np.asarray(mismatch_model.signal_variance) + np.asarray(mismatch_model.noise_variance)
    for bad in (np.nan, np.inf, -np.inf):
        xi = np.asarray(mismatch_model.X)[0].copy()
        xi[4] = bad
        mean, jac, variance = np.full(n_out, np.nan), np.full((n_out, 6), np.nan), np.zeros(n_out)
        status = lib.omnispin_gp_mean_jacobian(pointer(xi), pointer(mean), pointer(jac))
        assert STATUS_CODES[status] == "nonfinite_input"
        assert np.all(mean == 0.0) and np.all(jac == 0.0)
        for mode in ("exact", "local"):
            variance[:] = np.nan
            status = lib.omnispin_gp_variance(pointer(xi), _VARIANCE_MODE[mode], 8,
                                              pointer(variance))
            assert STATUS_CODES[status] == "nonfinite_input"
            np.testing.assert_array_equal(variance, prior)  # what the GP knows without data
        with pytest.raises(ParameterError, match="xi: .*nonfinite_input"):
            compiled.mean_jacobian(xi)
        with pytest.raises(ParameterError, match="xi: .*nonfinite_input"):
            compiled.variance(xi)
    variance = np.full(n_out, np.nan)
    status = lib.omnispin_gp_variance(pointer(xi), _VARIANCE_MODE["local"], 0, pointer(variance))
    assert STATUS_CODES[status] == "invalid_settings"
    np.testing.assert_array_equal(variance, prior)


def _c_call(compiled, settings, state, wrench, delta_w):
    """``omnispin_gp_compensate`` on caller-owned buffers (to pass NULL or overlapping ones)."""
    info = _CInfo(status=99, iterations=99, cost=np.nan, sigma=np.nan, beta=np.nan)
    info.delta_w_star[:] = [np.nan] * 6
    code = compiled._lib.omnispin_gp_compensate(
        ctypes.byref(_c_settings(settings)), ctypes.byref(state), wrench, delta_w,
        ctypes.byref(info))
    return code, info


def test_c_without_an_output_array_still_reports_through_info(compiled):
    state = _CState()
    wrench = np.zeros(6)
    code, info = _c_call(compiled, CompensatorSettings(), state, pointer(wrench), None)
    assert STATUS_CODES[code] == "invalid_settings" and info.status == code
    assert (info.iterations, info.cost, info.sigma, info.beta) == (0, 0.0, 0.0, 0.0)
    assert list(info.delta_w_star) == [0.0] * 6


@pytest.mark.parametrize("settings", [CompensatorSettings(),
                                      CompensatorSettings(sigma_threshold=0.0, filter_gain=0.9)])
def test_c_output_may_overlap_the_wrench_or_the_state(compiled, mismatch_model, settings):
    """``delta_w`` written over ``wrench_des`` or over the state gives the same step."""
    w = np.asarray(mismatch_model.X)[3] + 0.05
    prev = np.array([0.0, 0.0, 0.0, 0.02, -0.01, 0.03])
    expected = compiled.step(settings, prev, w)
    assert np.any(expected.delta_w != 0.0)
    state = _CState()
    state.delta_w[:] = list(prev)
    buffer = w.copy()
    code, info = _c_call(compiled, settings, state, pointer(buffer), pointer(buffer))
    assert STATUS_CODES[code] == expected.status and info.iterations == expected.iterations
    np.testing.assert_array_equal(buffer, expected.delta_w)
    state.delta_w[:] = list(prev)
    wrench = w.copy()
    code, info = _c_call(compiled, settings, state, pointer(wrench),
                         ctypes.cast(state.delta_w, DOUBLE_P))
    assert STATUS_CODES[code] == expected.status and info.iterations == expected.iterations
    np.testing.assert_array_equal(state.delta_w[:], expected.delta_w)


def test_casadi_unrolled_form_does_not_grow_with_the_points(rng):
    sizes = []
    for n in (30, 300):
        X = rng.normal(size=(n, 6))
        model = GPModel.from_data(X, np.sin(X[:, :2]), output_index=[3, 5],
                                  lengthscale=np.ones((2, 6)), signal_variance=[0.1, 0.1],
                                  noise_variance=[1e-3, 1e-3], mean=[0.0, 0.0])
        sizes.append(compensation_function(model, CompensatorSettings(variance="exact")).n_nodes())
    assert sizes[0] == sizes[1]


def test_the_compensator_block_names_a_wrench_of_another_size(mismatch_model):
    with pytest.raises(ParameterError, match=r"^wrench_des: must have the 6 entries"):
        GPCompensator(mismatch_model)(np.zeros(5))
