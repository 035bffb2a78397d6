"""The GP mismatch model: GPy agreement, model file validation, training and subsampling."""

import warnings

import numpy as np
import pytest
import scipy.spatial.distance
from omnispin.symbolic.gp import (
    FILE_FIELDS,
    GPModel,
    posterior_mean,
    posterior_mean_jacobian,
    posterior_variance,
    posterior_variance_jacobian,
)
from omnispin.toolbox.bench.compensation import feedforward_wrench, synthetic_mismatch
from omnispin.toolbox.learning import fit_mismatch_gp, gpy_regression, subsample_kmedoids
from omnispin.toolbox.params import ParameterError
from threadpoolctl import threadpool_info, threadpool_limits


def _queries(model, rng, n=40):
    X = np.asarray(model.X)
    near = X[rng.integers(0, X.shape[0], n)] + rng.normal(size=(n, 6)) * [2, 2, 2, .1, .1, .1]
    far = X[rng.integers(0, X.shape[0], n)] + rng.normal(size=(n, 6)) * [20, 20, 20, 1, 1, 1]
    return np.vstack([near, far])


def test_posterior_equals_gpy(mismatch_model, rng):
    model = mismatch_model
    queries = _queries(model, rng)
    mean_f, var_f = posterior_mean(model), posterior_variance(model)
    jac_f, jvar_f = posterior_mean_jacobian(model), posterior_variance_jacobian(model)
    mean, var = model.predict(queries)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for out in range(model.n_outputs):
            gp = gpy_regression(
                np.asarray(model.X),
                np.zeros(model.n_points),
                lengthscale=model.lengthscale[out],
                signal_variance=model.signal_variance[out],
                noise_variance=model.noise_variance[out],
            )
            # targets whose GPy weights are the model's alpha
            gp.set_Y((model.cholesky[out] @ (model.cholesky[out].T @ model.alpha[out]))[:, None])
            gpy_mean, gpy_var = gp.predict(queries, include_likelihood=True)
            gpy_dmean, gpy_dvar = gp.predictive_gradients(queries)
            np.testing.assert_allclose(mean[:, out], gpy_mean[:, 0] + model.mean[out],
                                       rtol=0, atol=1e-9)
            np.testing.assert_allclose(var[:, out], gpy_var[:, 0], rtol=0, atol=1e-9)
            for k, xi in enumerate(queries):
                assert abs(float(mean_f(xi)[out]) - gpy_mean[k, 0] - model.mean[out]) < 1e-9
                assert abs(float(var_f(xi)[out]) - gpy_var[k, 0]) < 1e-9
                jac = np.asarray(jac_f(xi)[1])
                np.testing.assert_allclose(jac[out], gpy_dmean[k, :, 0], rtol=0, atol=1e-9)
                jvar = np.asarray(jvar_f(xi)[1])
                np.testing.assert_allclose(jvar[out], gpy_dvar[k], rtol=0, atol=1e-9)


def test_analytic_jacobian_matches_finite_differences(mismatch_model, rng):
    def mean(x):
        return mismatch_model.predict(x)[0][0]

    for xi in _queries(mismatch_model, rng, 5):
        _, jac = mismatch_model.mean_jacobian(xi)
        step = 1e-6 * np.maximum(1.0, np.abs(xi))
        fd = np.column_stack([
            (mean(xi + step * e) - mean(xi - step * e)) / (2 * step[j])
            for j, e in enumerate(np.eye(6))
        ])
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-8)


def test_casadi_functions_stay_small_for_1000_points(rng):
    X = rng.normal(size=(1000, 6))
    model = GPModel.from_data(X, np.sin(X[:, :3]), output_index=[3, 4, 5],
                              lengthscale=np.ones((3, 6)), signal_variance=[1.0, 1.0, 1.0],
                              noise_variance=[1e-2] * 3, mean=[0.0] * 3)
    functions = [posterior_mean(model), posterior_mean_jacobian(model),
                 posterior_variance(model)]
    assert all(f.n_nodes() < 200 for f in functions)  # no per-point expressions
    mean, var = model.predict(X[:3])
    for k in range(3):
        np.testing.assert_allclose(np.asarray(functions[0](X[k])).ravel(), mean[k], atol=1e-10)
        np.testing.assert_allclose(np.asarray(functions[2](X[k])).ravel(), var[k], atol=1e-10)


def test_fit_learns_a_known_mismatch(mismatch_model):
    validation = feedforward_wrench("figure8", excitation=0.5, seed=5, rate_hz=50.0)
    truth = synthetic_mismatch(validation)[:, 3:]
    error = np.abs(mismatch_model.predict(validation)[0] - truth).mean(axis=0)
    baseline = np.abs(truth).mean(axis=0)  # no model: |M_cmd - M_meas|
    assert mismatch_model.output_names == ("M_x", "M_y", "M_z")
    assert np.all(error < 0.1 * baseline), (error, baseline)


def test_model_file_round_trip(mismatch_model, tmp_path):
    path = mismatch_model.save(tmp_path / "gp.npz")
    again = GPModel.load(path)
    for name in FILE_FIELDS:
        if name not in ("format", "input_names"):
            np.testing.assert_array_equal(getattr(again, name), getattr(mismatch_model, name))
    with np.load(path) as archive:
        assert sorted(archive.files) == sorted(FILE_FIELDS)
        assert str(archive["format"]) == "omnispin-gp-1"


def _write(path, data):
    np.savez(path, **data)
    return path


@pytest.mark.parametrize(
    ("field", "change"),
    [
        ("format", lambda d: d.update(format=np.array("omnispin-gp-2"))),
        ("input_names", lambda d: d.update(input_names=np.array(["a"] * 6))),
        ("X", lambda d: d.update(X=d["X"][:, :5])),
        ("X", lambda d: d["X"].__setitem__((0, 0), np.nan)),
        ("alpha", lambda d: d["alpha"].__setitem__((1, 3), np.inf)),
        ("noise_variance", lambda d: d["noise_variance"].__setitem__(0, -1e-3)),
        ("signal_variance", lambda d: d["signal_variance"].__setitem__(2, 0.0)),
        ("lengthscale", lambda d: d.update(lengthscale=d["lengthscale"][:2])),
        ("output_index", lambda d: d.update(output_index=np.array([3, 4, 7]))),
        ("output_index", lambda d: d.update(output_index=np.array([3, 3, 5]))),
        ("cholesky", lambda d: d["cholesky"].__setitem__((0, 5, 4), d["cholesky"][0, 5, 4] + 1e-3)),
        ("cholesky", lambda d: d["cholesky"].__setitem__((1, 2, 7), 1e-3)),
        ("cholesky", lambda d: d.update(cholesky=d["cholesky"][:, :-1, :-1])),
        ("mean", lambda d: d.pop("mean")),
        ("extra", lambda d: d.update(extra=np.zeros(1))),
    ],
)
def test_corrupt_model_file_names_the_field(mismatch_model, tmp_path, field, change):
    with np.load(mismatch_model.save(tmp_path / "good.npz")) as archive:
        data = {key: archive[key].copy() for key in archive.files}
    change(data)
    path = _write(tmp_path / "bad.npz", data)
    with pytest.raises(ParameterError) as info:
        GPModel.load(path)
    assert info.value.field == f"{path}:{field}"


@pytest.mark.parametrize(
    ("field", "change"),
    [
        ("mean", {"mean": [0.0]}),
        ("signal_variance", {"signal_variance": [1.0]}),
        ("noise_variance", {"noise_variance": [0.01, 0.01, 0.01]}),
        ("lengthscale", {"lengthscale": np.ones((2, 5))}),
    ],
)
def test_from_data_names_a_hyperparameter_of_the_wrong_shape(rng, field, change):
    X = rng.normal(size=(10, 6))
    good = {"output_index": [3, 4], "lengthscale": np.ones((2, 6)),
            "signal_variance": [1.0, 1.0], "noise_variance": [0.01, 0.01], "mean": [0.0, 0.0]}
    GPModel.from_data(X, X[:, :2], **good)
    with pytest.raises(ParameterError) as info:
        GPModel.from_data(X, X[:, :2], **{**good, **change})
    assert info.value.field == field


def test_from_data_names_non_finite_inputs_and_a_singular_gram_matrix(rng):
    X = rng.normal(size=(10, 6))
    hyper = {"output_index": [3], "lengthscale": np.ones((1, 6)), "signal_variance": [1.0],
             "noise_variance": [0.01], "mean": [0.0]}  # fmt: skip
    bad = X.copy()
    bad[2, 4] = np.nan
    with pytest.raises(ParameterError) as info:
        GPModel.from_data(bad, X[:, :1], **hyper)
    assert info.value.field == "X"
    repeated = np.vstack([X, X])  # the same points twice and almost no noise
    with pytest.raises(ParameterError) as info:
        GPModel.from_data(repeated, repeated[:, :1], **{**hyper, "noise_variance": [1e-20]})
    assert info.value.field == "noise_variance"


def test_truncated_or_missing_file(mismatch_model, tmp_path):
    good = mismatch_model.save(tmp_path / "good.npz").read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good[: len(good) // 2])
    for path in (truncated, tmp_path / "missing.npz"):
        with pytest.raises(ParameterError) as info:
            GPModel.load(path)
        assert info.value.field == str(path)


def test_kmedoids_beats_random_subsets(rng):
    data = rng.normal(size=(600, 6)) * [10, 10, 5, 0.3, 0.3, 0.3]
    chosen = subsample_kmedoids(data, 30, seed=0)
    assert chosen.size == 30 and np.unique(chosen).size == 30

    def cost(idx):
        return scipy.spatial.distance.cdist(data, data[idx], "sqeuclidean").min(axis=1).sum()

    random_costs = [cost(rng.choice(600, 30, replace=False)) for _ in range(20)]
    assert cost(chosen) < min(random_costs)
    with pytest.raises(ParameterError):
        subsample_kmedoids(data, 0)
    np.testing.assert_array_equal(subsample_kmedoids(data[:10], 30), np.arange(10))


def test_signal_variance_bound_holds_where_the_unbounded_fit_exceeds_it(rng):
    """A linear trend on a curve: maximum likelihood explains it with a huge ``sf^2``."""
    t = np.linspace(0.0, 1.0, 40)
    w = np.zeros((40, 6))
    w[:, 2], w[:, 3], w[:, 4] = 39.0, t, 0.5 * t  # data on a line of the input space
    z = np.zeros_like(w)
    z[:, 3:] = (0.2 * t)[:, None] + 0.002 * rng.normal(size=(40, 3))
    variance = np.var(z[:, 3:], axis=0)
    free = fit_mismatch_gp(w, z, n_points=40, restarts=2)
    bounded = fit_mismatch_gp(w, z, n_points=40, restarts=2, signal_variance_ratio_max=4.0)
    assert np.all(free.signal_variance > 4.0 * variance)
    assert np.all(bounded.signal_variance <= 4.0 * variance * (1 + 1e-6))
    # on the data the bounded model still fits the trend
    assert np.max(np.abs(bounded.predict(w)[0] - 0.2 * t[:, None])) < 0.02


@pytest.mark.parametrize("ratio", [0.5, float("nan"), float("inf")])
def test_signal_variance_bound_must_be_at_least_one(ratio):
    w = np.zeros((10, 6))
    w[:, 3] = np.arange(10.0)
    with pytest.raises(ParameterError, match="signal_variance_ratio_max"):
        fit_mismatch_gp(w, np.zeros_like(w), n_points=10, signal_variance_ratio_max=ratio)


def test_lengthscale_floor_holds_where_the_unbounded_fit_goes_below_it(rng):
    """A fast wiggle on a line: unbounded, ML fits it with short lengthscales; bounded, not."""
    t = np.linspace(0.0, 1.0, 40)
    w = np.zeros((40, 6))
    w[:, 2], w[:, 3], w[:, 4] = 39.0, t, 0.5 * t
    z = np.zeros_like(w)
    z[:, 3:] = 0.2 * np.sin(12 * t)[:, None] + 0.002 * rng.normal(size=(40, 3))
    floor = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    free = fit_mismatch_gp(w, z, n_points=40, restarts=2)
    bounded = fit_mismatch_gp(w, z, n_points=40, restarts=2, lengthscale_min=floor,
                              signal_variance_ratio_max=4.0)  # fmt: skip
    assert np.any(free.lengthscale[:, 3:5] < 1.0)
    assert np.all(bounded.lengthscale >= floor * (1 - 1e-9))
    with pytest.raises(ParameterError, match="lengthscale_min"):
        fit_mismatch_gp(w, z, n_points=40, lengthscale_min=[1.0] * 5)


def test_fit_is_the_same_whatever_the_blas_thread_count(mismatch_data):
    """A threaded BLAS sums in another order; the fit pins one thread, so the model is equal."""
    commands, targets = mismatch_data
    fits = []
    for threads in (1, 2):
        with threadpool_limits(threads):
            if threads > 1 and max(i["num_threads"] for i in threadpool_info()) < threads:
                pytest.skip("the BLAS runs one thread here: nothing to compare")
            fits.append(fit_mismatch_gp(commands, targets, n_points=150, restarts=2, seed=3))
    for name in ("lengthscale", "signal_variance", "noise_variance", "alpha"):
        np.testing.assert_array_equal(getattr(fits[1], name), getattr(fits[0], name), name)


def test_a_constant_input_does_not_confine_the_model_to_its_value(rng):
    """F_z fixed at hover in every sample: the model must not change when F_z moves a little."""
    w = np.zeros((200, 6))
    w[:, :2] = rng.uniform(-10, 10, (200, 2))
    w[:, 2] = 39.2
    g = np.zeros_like(w)
    g[:, 3:] = [0.2, -0.2, 0.4] + 0.05 * np.sin(w[:, [0]] / 4)
    model = fit_mismatch_gp(w, g + 0.01 * rng.normal(size=w.shape), n_points=40, restarts=1)
    assert np.all(model.lengthscale[:, 2] >= 1.0)
    moved = w.copy()
    moved[:, 2] += 0.01
    np.testing.assert_allclose(model.predict(moved)[0], model.predict(w)[0], atol=1e-3)
    assert np.abs(model.predict(moved)[0] - g[:, 3:]).mean() < 0.01


def test_prediction_inputs_are_checked(mismatch_model):
    for call in (lambda: mismatch_model.predict([0, 0, 39, np.nan, 0, 0]),
                 lambda: mismatch_model.mean_jacobian(np.zeros(5)),
                 lambda: mismatch_model.kernel_vectors(np.zeros(7))):  # fmt: skip
        with pytest.raises(ParameterError) as info:
            call()
        assert info.value.field == "xi"
