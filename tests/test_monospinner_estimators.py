"""The Monospinner's constant-gain extended Kalman filter against the Kalman filter (4.49)."""

import numpy as np
import pytest
from omnispin.symbolic.monospinner import C_FRAME_BLOCKS, REDUCED_BLOCKS
from omnispin.symbolic.monospinner_loop import MEASUREMENT_BLOCKS
from omnispin.toolbox.monospinner import (
    ConstantGainEKF,
    KalmanFilter,
    SimulationConfig,
    design_controller,
    simulate,
    simulate_batch,
)
from omnispin.toolbox.monospinner.frames import from_c_frame, reduced_deviation, to_c_frame


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


def _filter_run(block, measurements):
    block.reset()
    return np.array([block(m) for m in measurements])


def test_ekf_is_the_kalman_filter_to_first_order(design, reference, rng):
    """Both filters fed the same small measurements differ by O(eps^2), not O(eps)."""
    base = rng.normal(size=(200, MEASUREMENT_BLOCKS.size))
    kf, ekf = KalmanFilter(design), ConstantGainEKF(design, reference)
    gaps = []
    for eps in (1e-3, 5e-4):
        measurements = eps * base
        gaps.append(np.max(np.abs(_filter_run(ekf, measurements)
                                  - _filter_run(kf, measurements))))  # fmt: skip
        scale = np.max(np.abs(_filter_run(kf, measurements)))
        assert gaps[-1] < 1e-2 * scale  # the same filter near hover
    assert gaps[0] / gaps[1] == pytest.approx(4.0, rel=0.1)  # the gap is quadratic in eps


def _spinning_throws(design, n=8, rate_fraction=0.4, seed=3):
    lin = design.lin
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=(3, n))
    direction /= np.linalg.norm(direction, axis=0)
    s_ref = np.array([0.0, 0.0, 1.5])
    y = np.repeat(np.append(lin.x_bar, design.f_bar)[:, None], n, axis=1)
    y[C_FRAME_BLOCKS["psi"]] = 0.0
    y[C_FRAME_BLOCKS["omega"]] += rate_fraction * lin.omega_bar * direction
    x0 = from_c_frame(y, lin.R_CB, 0.0, s_ref)
    return x0, reduced_deviation(to_c_frame(x0, design, 0.0, s_ref), design), s_ref


def test_ekf_keeps_the_velocity_estimate_on_a_spinning_throw(design, reference):
    """Body rates 40 % off hover: the linear prediction's velocity error is larger."""
    x0, x_hat0, s_ref = _spinning_throws(design)
    config = SimulationConfig(duration_s=0.5, seed=0, noise=False, record_every_s=0.01)
    errors = {}
    for name, estimator in (("kalman", KalmanFilter(design)),
                            ("ekf", ConstantGainEKF(design, reference))):  # fmt: skip
        flight = simulate_batch(design, reference, x0, config, x_hat0=x_hat0,
                                reference=[(0.0, s_ref)], estimator=estimator)  # fmt: skip
        truth = np.stack([reduced_deviation(to_c_frame(flight.plant[k].T, design, 0.0, s_ref),
                                            design).T for k in range(len(flight.t))])  # fmt: skip
        v = REDUCED_BLOCKS["v"]
        errors[name] = np.mean(np.linalg.norm(flight.estimate[1:, :, v] - truth[1:, :, v],
                                              axis=2))  # fmt: skip
    assert errors["ekf"] < 0.5 * errors["kalman"]


def test_ekf_compiles_into_the_batch_like_the_python_loop(design, reference):
    x0, x_hat0, s_ref = _spinning_throws(design, n=1, rate_fraction=0.2)
    config = SimulationConfig(duration_s=0.2, seed=2)
    compiled = simulate_batch(design, reference, x0, config, x_hat0=x_hat0,
                              reference=[(0.0, s_ref)],
                              estimator=ConstantGainEKF(design, reference))  # fmt: skip
    python = simulate(reference, design, estimator=ConstantGainEKF(design, reference, x_hat0[:, 0]),
                      config=config, x0=x0[:, 0], reference=[(0.0, s_ref)])  # fmt: skip
    np.testing.assert_allclose(python.plant[:, 0], compiled.plant[:, 0], rtol=0, atol=1e-9)


def test_ekf_rejects_the_design_of_another_vehicle(design, reference):
    heavier = reference.replace(mass=1.2 * reference.mass)
    with pytest.raises(ValueError, match="not one of"):
        ConstantGainEKF(design, heavier)
