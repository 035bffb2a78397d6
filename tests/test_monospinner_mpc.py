"""The Monospinner's constrained linear MPC: LQR equivalence, bounds, solvers, loop, ROA."""

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from omnispin.solvers.monospinner_mpc import (
    OSQPBoxSolver,
    condensed_qp,
    fast_gradient_function,
    fast_gradient_parameters,
    riccati,
    solve_osqp,
)
from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
from omnispin.toolbox.monospinner import (
    ConstantGainEKF,
    LQRController,
    LQRCosts,
    MPCController,
    MPCSettings,
    SimulationConfig,
    compare_roa,
    design_controller,
    hover_state,
    region_of_attraction,
    simulate,
    simulate_batch,
)
from omnispin.toolbox.monospinner.control import discretize
from omnispin.toolbox.params import ParameterError

#: A small MPC that compiles quickly into the batch.
SMALL = MPCSettings(horizon=6, block=10, iterations=8)


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


def _small_states(rng, n, scale=1e-3):
    return rng.normal(size=(n, 12)) * scale


def test_unconstrained_mpc_with_riccati_terminal_cost_is_the_design_lqr(design, rng):
    # block = 1: prediction model and weights are the design's, so u_0 = -K_d x exactly.
    mpc = MPCController(design, MPCSettings(horizon=8, block=1))
    for x in _small_states(rng, 5):
        u = mpc.qp.unconstrained(x)[0]
        assert u == pytest.approx(-(design.K_d @ x)[0], rel=1e-9, abs=1e-12)
        mpc.reset()
        # OSQP (the block's solver) stops at its residual tolerance: about 1e-6 relative here
        assert mpc(np.zeros(12), x, design.dt) == pytest.approx(u, rel=1e-5, abs=1e-9)


def test_move_blocked_mpc_is_the_lqr_of_its_prediction_model(design, rng):
    settings_ = MPCSettings(horizon=12, block=10)
    mpc = MPCController(design, settings_)
    h = design.dt * settings_.block
    A, B = discretize(design.lin.A_c, design.lin.B_c, h)
    K, _, _ = control.dlqr(A, B, design.costs.Q() * h, design.costs.R() * h)
    np.testing.assert_allclose(mpc.gain, K, rtol=1e-8, atol=1e-10)
    for x in _small_states(rng, 4):
        assert mpc.qp.unconstrained(x)[0] == pytest.approx(-(K @ x)[0], rel=1e-9)
        plan = mpc.plan(x)
        assert np.all((plan > mpc.lower) & (plan < mpc.upper))  # bounds inactive
        assert plan[0] == pytest.approx(-(K @ x)[0], rel=1e-6, abs=1e-9)


def test_first_input_is_the_lqr_regardless_of_horizon_with_riccati_terminal_cost(rng):
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    Q, R = np.diag([1.0, 0.1]), np.array([[0.2]])
    P, K = riccati(A, B, Q, R)
    K_ref, _, _ = control.dlqr(A, B, Q, R)
    np.testing.assert_allclose(K, K_ref, rtol=1e-10)
    x = rng.normal(size=2)
    for N in (1, 3, 17):
        assert condensed_qp(A, B, Q, R, P, N).unconstrained(x)[0] == pytest.approx(
            -(K_ref @ x)[0], rel=1e-9
        )


def test_fast_gradient_agrees_with_osqp_with_active_bounds(design, rng):
    mpc = MPCController(design)
    fgm = fast_gradient_function(mpc.qp.horizon, 12, 80)
    params = fast_gradient_parameters(mpc.qp, mpc.lower, mpc.upper)
    persistent = OSQPBoxSolver(mpc.qp, mpc.lower, mpc.upper)
    active = 0
    U_prev = None
    for x in rng.normal(size=(12, 12)) * 0.3:
        U_osqp = solve_osqp(mpc.qp, x, mpc.lower, mpc.upper)
        U_fgm = np.asarray(fgm(x, np.zeros(mpc.qp.horizon), params)).ravel()
        np.testing.assert_allclose(U_fgm, U_osqp, atol=1e-6)
        U_prev = persistent(x, U_prev)  # warm-started from the previous, other state
        np.testing.assert_allclose(U_prev, U_osqp, atol=1e-6)
        active += np.any(np.isclose(U_osqp, mpc.lower) | np.isclose(U_osqp, mpc.upper))
    assert active >= 6  # the comparison covers saturated solutions


def test_osqp_solution_satisfies_the_kkt_conditions_of_the_box_qp(design, rng):
    mpc = MPCController(design)
    x = rng.normal(size=12) * 0.3
    U = solve_osqp(mpc.qp, x, mpc.lower, mpc.upper)
    grad = mpc.qp.H @ U + mpc.qp.F @ x
    free = (U > mpc.lower + 1e-7) & (U < mpc.upper - 1e-7)
    assert np.all(np.abs(grad[free]) < 1e-5)
    assert np.all(grad[np.isclose(U, mpc.lower)] >= -1e-5)  # pushing below the lower bound
    assert np.all(grad[np.isclose(U, mpc.upper)] <= 1e-5)


@settings(max_examples=40, deadline=None)
@given(
    x=arrays(np.float64, 12, elements=st.floats(-50.0, 50.0)),
    warm=arrays(np.float64, SMALL.horizon, elements=st.floats(-1e3, 1e3)),
    iterations=st.integers(0, 4),
)
def test_constraints_are_never_violated(design, x, warm, iterations):
    mpc = MPCController(design, SMALL.replace(iterations=iterations))
    fgm = fast_gradient_function(SMALL.horizon, 12, iterations)
    params = fast_gradient_parameters(mpc.qp, mpc.lower, mpc.upper)
    U = np.asarray(fgm(x, warm, params)).ravel()
    assert np.all((U >= mpc.lower) & (U <= mpc.upper))
    U = solve_osqp(mpc.qp, x, mpc.lower, mpc.upper, warm)
    assert np.all((U >= mpc.lower) & (U <= mpc.upper))


def test_python_loop_equals_compiled_batch_and_bounds_hold(design, reference):
    x0 = hover_state(design)
    x0[INERTIAL_BLOCKS["omega"]] *= 1.3  # a throw that saturates the thrust
    config = SimulationConfig(duration_s=0.3, seed=2)
    mpc = MPCController(design, SMALL.replace(solver="fgm"))
    python = simulate(reference, design, controller=mpc, config=config, x0=x0)
    batch = simulate_batch(design, reference, x0, config, controller=mpc)
    np.testing.assert_allclose(python.plant, batch.plant, rtol=0, atol=1e-9)
    plans = batch.controller_state[1:, 0]
    assert np.all((plans >= mpc.lower) & (plans <= mpc.upper))
    assert np.any(np.isclose(plans[:, 0], mpc.upper))  # the upper bound was reached
    # OSQP in the Python loop flies (nearly) the same flight as the fast gradient block
    osqp = simulate(reference, design, controller=MPCController(design, SMALL), config=config,
                    x0=x0)  # fmt: skip
    assert np.max(np.abs(osqp.plant - python.plant)) < 1e-3


def test_region_of_attraction_with_the_lqr_block_is_the_default(design, reference):
    kwargs = dict(n_samples=24, seed=4, duration=1.0, noise=True)
    default = region_of_attraction(design, reference, **kwargs)
    lqr = region_of_attraction(design, reference, controller=LQRController(design), **kwargs)
    np.testing.assert_array_equal(default.recovered, lqr.recovered)


@pytest.mark.parametrize(("costs", "estimator"),
                         [(None, "ekf"), (LQRCosts(position=10.0), "ekf"), (None, "kalman")])
def test_compare_roa_flies_both_controllers_on_the_same_throws(reference, costs, estimator):
    result = compare_roa(reference, n_samples=16, seed=5, settings=SMALL, duration=1.5,
                         costs=costs, estimator=estimator)  # fmt: skip
    assert set(result) == {"lqr", "mpc", "samples", "saturated_at_release"}
    assert result["samples"] == 16
    design = design_controller(reference, costs or LQRCosts())

    def filter_block():
        return ConstantGainEKF(design, reference) if estimator == "ekf" else None

    kwargs = dict(n_samples=16, seed=5, duration=1.5)
    lqr = region_of_attraction(design, reference, estimator=filter_block(), **kwargs)
    mpc = region_of_attraction(design, reference, controller=MPCController(design, SMALL),
                               estimator=filter_block(), **kwargs)  # fmt: skip
    assert result["lqr"] == lqr.recovered.mean() and result["mpc"] == mpc.recovered.mean()
    sat = lqr.saturated_at_release
    np.testing.assert_array_equal(sat, mpc.saturated_at_release)  # the same throws
    assert result["saturated_at_release"]["samples"] == sat.sum()
    if sat.any():
        assert result["saturated_at_release"]["mpc"] == mpc.recovered[sat].mean()


def test_throws_saturate_at_release_only_past_the_lqr_linear_region(design, reference):
    """Tiny throws never saturate; on wide ones the flag is the clipped LQR's first command."""
    tiny = region_of_attraction(design, reference, n_samples=20, seed=2, duration=0.01,
                                max_rate_fraction=0.01, max_angle_deg=0.5)  # fmt: skip
    assert not tiny.saturated_at_release.any()
    wide = region_of_attraction(design, reference, n_samples=20, seed=2, duration=0.01,
                                noise=False)  # fmt: skip
    assert 0 < wide.saturated_at_release.sum() < 20
    # the thrust applied over the first step (noise-free) sits on a bound exactly when flagged
    from omnispin.symbolic.monospinner import C_FRAME_BLOCKS
    from omnispin.toolbox.monospinner.closed_loop import SimulationConfig, simulate_batch
    from omnispin.toolbox.monospinner.frames import from_c_frame, reduced_deviation, to_c_frame

    lin, s_ref = design.lin, np.array([0.0, 0.0, 1.5])
    y = np.repeat(np.append(lin.x_bar, design.f_bar)[:, None], 20, axis=1)
    y[C_FRAME_BLOCKS["phi"]], y[C_FRAME_BLOCKS["theta"]] = wide.roll, wide.pitch
    y[C_FRAME_BLOCKS["psi"]] = 0.0
    y[C_FRAME_BLOCKS["omega"]] += wide.rate_fraction * lin.omega_bar * wide.rate_direction
    x0 = from_c_frame(y, lin.R_CB, 0.0, s_ref)
    x_hat0 = reduced_deviation(to_c_frame(x0, design, 0.0, s_ref), design)
    flight = simulate_batch(design, reference, x0, SimulationConfig(
        duration_s=design.dt, noise=False, record_every_s=design.dt), x_hat0=x_hat0,
        reference=[(0.0, s_ref)])  # fmt: skip
    first = flight.f_com[1]
    # (the flown command starts from the filter's first update of the estimate, so near the
    # bounds the two may differ; away from them they agree)
    on_bound = np.isclose(first, 0.0) | np.isclose(first, design.max_thrust)
    inside = np.minimum(first, design.max_thrust - first) > 0.1 * design.max_thrust
    assert on_bound.any() and inside.any()
    assert np.all(wide.saturated_at_release[on_bound])
    assert not np.any(wide.saturated_at_release[inside])


def test_saturated_fractions_count_only_the_saturated_throws():
    from omnispin.toolbox.monospinner import RegionOfAttraction, saturated_fractions

    def roa(recovered, saturated):
        n = len(recovered)
        return RegionOfAttraction(np.zeros(n), np.zeros((3, n)), np.zeros(n), np.zeros(n),
                                  np.array(recovered), np.array(saturated), np.zeros(2),
                                  np.zeros(2), np.zeros((1, 1)), np.zeros((1, 1), int),
                                  np.zeros(n), np.zeros(n))
    flags = [True, True, False, False]
    maps = {"lqr": roa([True, False, False, True], flags),
            "mpc": roa([True, True, False, False], flags)}
    assert saturated_fractions(maps) == {"lqr": 0.5, "mpc": 1.0, "samples": 2}
    none = {name: roa([True] * 4, [False] * 4) for name in ("lqr", "mpc")}
    assert saturated_fractions(none) == {"lqr": None, "mpc": None, "samples": 0}


def test_compare_roa_names_a_bad_estimator(reference):
    with pytest.raises(ParameterError) as info:
        compare_roa(reference, n_samples=4, estimator="particle")
    assert info.value.field == "estimator"


@pytest.mark.parametrize(
    ("changes", "field"),
    [({"horizon": 0}, "mpc.horizon"), ({"block": 1.5}, "mpc.block"),
     ({"iterations": -1}, "mpc.iterations"), ({"iterations": 10**8}, "mpc.iterations"),
     ({"horizon": 101}, "mpc.horizon"), ({"solver": "qpoases"}, "mpc.solver"),
     ({"tolerance": 0.0}, "mpc.tolerance")],
)  # fmt: skip
def test_settings_name_the_bad_field(changes, field):
    with pytest.raises(ParameterError) as info:
        MPCSettings(**changes)
    assert info.value.field == field


@pytest.mark.parametrize("solver", ["osqp", "fgm"])
def test_a_signal_of_another_size_is_a_named_error(solver):
    from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    from omnispin.toolbox.monospinner.mpc import MPCController, MPCSettings
    from omnispin.toolbox.params import ParameterError

    design = design_controller(MonospinnerParams.reference())
    controller = MPCController(design, MPCSettings(solver=solver))
    with pytest.raises(ParameterError) as info:
        controller(np.zeros(12), np.zeros(11), design.dt)
    assert info.value.field == "estimate" and "12 entries" in str(info.value)
