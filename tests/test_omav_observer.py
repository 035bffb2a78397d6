"""The Omav's wrench observer: the Kalman filter, the external wrench it finds, the loop."""

from __future__ import annotations

import control
import numpy as np
import pytest
from omnispin.solvers.compensation import CompensatorSettings, GPCompensator
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.omav import STATE, actuation_map
from omnispin.symbolic.omav_loop import ESTIMATE
from omnispin.symbolic.omav_observer import FILTER_STATE, OBSERVER_PARAMETERS, OBSERVER_STATE
from omnispin.toolbox.loop import BlockRunner
from omnispin.toolbox.omav import SimulationConfig, simulate, simulate_batch, trajectory
from omnispin.toolbox.omav.control import Estimate, quaternion_to_matrix
from omnispin.toolbox.omav.observer import ObserverSettings, WrenchObserver, wind_gust
from omnispin.toolbox.params import ParameterError

QUIET = SimulationConfig(position_noise_m=0.0, attitude_noise_rad=0.0, gyro_noise_rad_s=0.0,
                         accel_noise_m_s2=0.0)  # fmt: skip


def _rest() -> np.ndarray:
    return ESTIMATE.pack(p=np.zeros(3), v=np.zeros(3), R=np.eye(3).ravel(), omega=np.zeros(3))


def test_stationary_covariance_is_the_riccati_solution(omav):
    """At rest the filter's covariance converges to python-control's dlqe solution."""
    dt = 0.004
    observer = WrenchObserver(omav, dt)
    runner = BlockRunner(observer.casadi_block())
    hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    for _ in range(4000):
        runner(hover, _rest(), 0.0)
    state = OBSERVER_STATE.split(runner.state)
    p_post = state["P"].reshape(12, 12, order="F")
    # the filter's linear model at rest: (5.1) with the external wrench as random walks
    a = np.eye(12)
    a[0:3, 6:9] = dt / omav.mass * np.eye(3)
    a[3:6, 9:12] = dt * np.linalg.inv(omav.inertia)
    c = np.hstack([np.eye(6), np.zeros((6, 6))])
    par = OBSERVER_PARAMETERS.split(observer.casadi_block().params)
    q = dt * np.repeat([par[k][0] for k in ("q_velocity", "q_rate", "q_force", "q_torque")], 3)
    r = np.repeat([par["r_velocity"][0], par["r_rate"][0]], 3)
    _, p_prior, _ = control.dlqe(a, np.eye(12), c, np.diag(q), np.diag(r))
    np.testing.assert_allclose(a @ p_post @ a.T + np.diag(q), p_prior, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("external", [[4.0, -2.0, 1.0, 0.0, 0.0, 0.0],
                                      [0.0, 0.0, 0.0, 0.2, -0.1, 0.05]])
def test_finds_a_constant_external_wrench(omav, external):
    """Force and torque pushed on the nominal plant are found and, cancelled, not felt."""
    external = np.asarray(external)

    def push(t, state):
        rot = quaternion_to_matrix(state[STATE["q"]])
        return np.r_[rot.T @ external[:3], external[3:]]

    observer = WrenchObserver(omav, QUIET.dt_control)
    logs = [simulate(omav, trajectory("pitch"), plant="nominal", config=QUIET, duration_s=4.0,
                     compensator=c, disturbance=push) for c in (None, observer)]  # fmt: skip
    error = np.abs(observer.estimates[-1] - external)
    assert np.all(error[:3] < 0.05) and np.all(error[3:] < 0.005)  # [N], [N m]
    plain, observed = (np.abs(log.position_error()[-1]).max()
                       + np.abs(log.attitude_error()[-1]).max() for log in logs)  # fmt: skip
    assert observed < 0.1 * plain


def _constant_torque_model(torque: float) -> GPModel:
    """A GP whose mean is ``torque`` about x everywhere (constant targets, constant prior)."""
    x = np.random.default_rng(0).normal(scale=10.0, size=(20, 6))
    return GPModel.from_data(x, np.full((20, 1), torque), output_index=[3],
                             lengthscale=np.full((1, 6), 50.0), signal_variance=[1e-4],
                             noise_variance=[1e-6], mean=[torque])  # fmt: skip


def test_the_learned_model_separates_actuation_mismatch_from_wind(omav):
    """A torque offset of the actuators is lumped into the external torque without the model
    and told apart with it; the wind's force is found either way."""
    offset = 0.15
    nominal = actuation_map()

    def plant(u):
        return np.asarray(nominal(u, omav.vector())).ravel() + [0.0, 0.0, 0.0, offset, 0.0, 0.0]

    model = _constant_torque_model(offset)
    wind = wind_gust(steady_N=[3.0, 0.0, 0.0])
    found = {}
    for name, kwargs in (("lumped", {}), ("model", {"model": model})):
        observer = WrenchObserver(omav, QUIET.dt_control, **kwargs)
        simulate(omav, trajectory("pitch"), plant=plant, config=QUIET, duration_s=4.0,
                 compensator=observer, disturbance=wind)  # fmt: skip
        found[name] = observer.estimates[-1]
    np.testing.assert_allclose(found["lumped"][:3], [3.0, 0.0, 0.0], atol=0.05)
    np.testing.assert_allclose(found["model"][:3], [3.0, 0.0, 0.0], atol=0.05)
    assert found["lumped"][3] == pytest.approx(offset, abs=0.01)
    assert abs(found["model"][3]) < 0.01


def test_inner_compensator_runs_after_the_rejection(omav, mismatch_model):
    """With the GP compensator inside, the command is that compensator's of W_des - d."""
    settings = CompensatorSettings(variance="exact")
    observer = WrenchObserver(omav, 0.004, model=mismatch_model,
                              compensator=GPCompensator(mismatch_model, settings))  # fmt: skip
    inner = GPCompensator(mismatch_model, settings).casadi_block()
    runner = BlockRunner(inner)
    rng = np.random.default_rng(3)
    hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    estimate = _rest()
    for _ in range(20):
        w_des = hover + rng.normal(scale=[1, 1, 1, 0.2, 0.2, 0.2])
        estimate[ESTIMATE["v"]] += rng.normal(scale=0.01, size=3)
        w_cmd = observer(w_des, estimate=Estimate.from_vector(estimate), t=0.0)
        d = observer.external_wrench
        (expected,) = runner(w_des - d, estimate, 0.0)
        np.testing.assert_allclose(w_cmd, expected, rtol=0, atol=1e-12)
    assert np.abs(observer.estimates[-1]).max() > 0  # the filter moved


@pytest.mark.parametrize("variance", [None, "exact", "local"])
def test_compiled_batch_flies_as_the_python_loop(omav, mismatch_model, variance):
    """The observer (without a model, or with the GP's exact or local variance) and the gust as
    CasADi blocks: the batch equals the Python loop."""
    config = SimulationConfig()
    wind = wind_gust([6.0, -3.0, 0.0], start_s=0.5, duration_s=1.0)
    observer = WrenchObserver(omav, config.dt_control,
                              model=None if variance is None else mismatch_model,
                              settings=ObserverSettings(variance=variance or "exact"))
    log = simulate(omav, trajectory("figure8"), plant="default", config=config, duration_s=2.0,
                   compensator=observer, disturbance=wind)  # fmt: skip
    batch = simulate_batch(omav, trajectory("figure8"), seeds=[0], plant="default", config=config,
                           duration_s=2.0, compensator=observer, disturbance=wind)  # fmt: skip
    assert batch.alive.all()
    np.testing.assert_allclose(batch.state[0], log.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.u_cmd[0], log.u_cmd, rtol=0, atol=1e-9)


def test_non_finite_estimate_restarts_the_filter(omav):
    observer = WrenchObserver(omav, 0.004)
    runner = BlockRunner(observer.casadi_block())
    hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    push = hover + [2.0, 0, 0, 0, 0, 0]
    for _ in range(50):  # the vehicle accelerates: the filter sees an external force
        runner(push, _rest(), 0.0)
    bad = _rest()
    bad[ESTIMATE["v"]] = [np.nan, 0.0, 0.0]
    (w_cmd,) = runner(hover, bad, 0.0)
    state = OBSERVER_STATE.split(runner.state)
    np.testing.assert_array_equal(w_cmd, hover)  # nothing rejected in that period
    assert state["started"][0] == 0.0 and np.all(state["z"] == 0.0)
    (w_cmd,) = runner(hover, _rest(), 0.0)  # the next good estimate starts it again
    state = OBSERVER_STATE.split(runner.state)
    assert state["started"][0] == 1.0 and np.all(np.isfinite(runner.state))
    np.testing.assert_array_equal(FILTER_STATE.split(state["z"])["d_F"], np.zeros(3))


def test_bad_settings_and_gusts_are_named(omav):
    with pytest.raises(ParameterError, match="force_walk_N: must be a positive finite number"):
        ObserverSettings(force_walk_N=-1.0)
    with pytest.raises(ParameterError, match="dt: must be a positive"):
        WrenchObserver(omav, 0.0)
    with pytest.raises(ParameterError, match="gust_N: must be three finite numbers"):
        wind_gust([1.0, np.nan, 0.0])
    with pytest.raises(ParameterError, match="duration_s"):
        wind_gust([1.0, 0.0, 0.0], duration_s=0.0)
    with pytest.raises(ParameterError, match="estimate: the wrench observer needs"):
        WrenchObserver(omav, 0.004)(np.zeros(6))


def test_in_front_of_the_nmpc_the_observer_needs_the_actuators_lag(omav):
    """On the default plant (motor and servo lag) the NMPC with an observer that ignores the
    lag diverges; with ``NMPC_ACTUATOR_TIME_CONSTANT_S`` in its prediction it flies, and better
    than the NMPC alone."""
    from omnispin.toolbox.omav import NMPCController
    from omnispin.toolbox.omav.observer import NMPC_ACTUATOR_TIME_CONSTANT_S

    pitch = trajectory("pitch")
    logs = {
        lag: simulate(omav, pitch, plant="default", duration_s=3.0,
                      controller=NMPCController(omav, pitch),
                      compensator=None if lag is None else WrenchObserver(
                          omav, 0.004, settings=ObserverSettings(actuator_time_constant_s=lag)))
        for lag in (None, 0.0, NMPC_ACTUATOR_TIME_CONSTANT_S)
    }  # fmt: skip
    assert logs[0.0].diverged
    assert not logs[None].diverged and not logs[NMPC_ACTUATOR_TIME_CONSTANT_S].diverged
    alone, observed = (np.sqrt(np.mean(logs[lag].attitude_error() ** 2, axis=0))
                       for lag in (None, NMPC_ACTUATOR_TIME_CONSTANT_S))  # fmt: skip
    assert np.all(observed < alone)


def test_with_the_actuators_lag_in_its_model_the_lag_is_no_external_force(omav):
    """A step of the commanded force reaches a vehicle through a first-order lag: the observer
    without the lag in its model takes the missing force for an external one, the observer
    with it does not; its lag state is the lag's response to the step."""
    dt, tau, push = 0.004, 0.05, 4.0
    hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    step = hover + [push, 0.0, 0.0, 0.0, 0.0, 0.0]

    def lagged_velocity(t):  # of a vehicle pushed through the lag from t = 0
        return push / omav.mass * (t - tau * (1.0 - np.exp(-t / tau)))

    external, lag_state = {}, {}
    for lag in (0.0, tau):
        runner = BlockRunner(WrenchObserver(omav, dt, settings=ObserverSettings(
            actuator_time_constant_s=lag, reject=False)).casadi_block())
        runner(hover, _rest(), 0.0)  # starts the filter and the lag at the hover wrench
        for k in range(1, 13):  # the step is sent at the first of these calls
            estimate = _rest()
            estimate[ESTIMATE["v"].start] = lagged_velocity((k - 1) * dt)
            runner(step, estimate, 0.0)
        state = OBSERVER_STATE.split(runner.state)
        external[lag] = FILTER_STATE.split(state["z"])["d_F"][0]
        lag_state[lag] = state["W_lag"][0]
    assert external[0.0] < -0.2 * push  # the lag's missing force, taken for an external one
    assert abs(external[tau]) < 0.05 * push
    # the lag state at the start of the last period: 11 periods of the step through the lag
    np.testing.assert_allclose(lag_state[tau], push * (1.0 - np.exp(-11 * dt / tau)), rtol=1e-9)
    assert lag_state[0.0] == push  # no lag: the command itself
