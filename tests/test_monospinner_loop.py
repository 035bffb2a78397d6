"""The Monospinner's Python loop of blocks against the compiled batch, and replaced blocks."""

import casadi as ca
import numpy as np
import pytest
from omnispin.symbolic.monospinner import INERTIAL_BLOCKS, REDUCED_LAYOUT
from omnispin.symbolic.monospinner_loop import closed_loop_step
from omnispin.toolbox.loop import CasadiBlock
from omnispin.toolbox.monospinner import (
    KalmanFilter,
    LQRController,
    SimulationConfig,
    design_controller,
    hover_state,
    simulate,
    simulate_batch,
)
from omnispin.toolbox.monospinner.blocks import ControllerBlock
from omnispin.toolbox.params import ParameterError


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


@pytest.fixture(scope="module")
def start(design):
    x0 = hover_state(design)
    x0[INERTIAL_BLOCKS["omega"]] *= 1.1  # off hover, so the loop has work to do
    return x0


STEPS = [(0.0, np.zeros(3)), (0.3, np.array([0.0, 0.3, 0.1]))]
CONFIG = SimulationConfig(duration_s=0.6, seed=3, tick0=20)


def test_python_loop_equals_compiled_batch_with_the_default_blocks(design, reference, start):
    controller = LQRController.with_integral(design, 0.3)
    python = simulate(reference, design, controller=controller, config=CONFIG, x0=start,
                      reference=STEPS)  # fmt: skip
    compiled = simulate_batch(design, reference, start, CONFIG, controller=controller,
                              reference=STEPS)  # fmt: skip
    vm = simulate_batch(design, reference, start, CONFIG.replace(backend="casadi"),
                        controller=controller, reference=STEPS)  # fmt: skip
    assert python.alive[0] and compiled.alive[0]
    np.testing.assert_array_equal(python.t, compiled.t)
    np.testing.assert_allclose(python.plant, compiled.plant, rtol=0, atol=1e-9)
    np.testing.assert_allclose(python.estimate, compiled.estimate, rtol=0, atol=1e-9)
    np.testing.assert_allclose(python.f_com, compiled.f_com, rtol=0, atol=1e-9)
    # the same step evaluated by CasADi's virtual machine: equal up to rounding
    np.testing.assert_allclose(python.plant, vm.plant, rtol=0, atol=1e-12)
    # the flight did something: the reference stepped away and the vehicle heads for it
    after = python.t > 0.32
    assert python.distance()[after, 0][0] > 0.25
    assert python.distance()[-1, 0] < python.distance()[after, 0][0] - 0.01
    assert set(python.block_times) == {"estimator", "controller", "plant"}
    assert all(v.size == CONFIG.ticks(design.dt) for v in python.block_times.values())


def test_a_reference_step_before_the_flight_starts_is_flown_alike(design, reference, start):
    """A segment starting at or before tick0 is the active one: in Python and in the batch."""
    config = SimulationConfig(duration_s=0.2, seed=7, tick0=100)  # the clock starts at 0.1 s
    steps = [(0.0, np.zeros(3)), (0.05, np.array([0.0, 0.2, 0.1]))]
    python = simulate(reference, design, config=config, x0=start, reference=steps)
    compiled = simulate_batch(design, reference, start, config, reference=steps)
    np.testing.assert_allclose(python.plant, compiled.plant, rtol=0, atol=1e-9)
    np.testing.assert_allclose(python.s_ref[:, 0], [[0.0, 0.2, 0.1]] * len(python.t))
    np.testing.assert_allclose(compiled.s_ref[:, 0], python.s_ref[:, 0])


@pytest.mark.parametrize("steps", [[(0.0, np.zeros(3)), (0.2, np.ones(3)), (0.1, np.zeros(3))],
                                   [(0.0, np.zeros(3)), (0.0, np.ones(3))]])  # fmt: skip
def test_reference_segments_out_of_order_are_refused(design, reference, start, steps):
    config = SimulationConfig(duration_s=0.3, seed=7)
    for fly in (lambda: simulate(reference, design, config=config, x0=start, reference=steps),
                lambda: simulate_batch(design, reference, start, config, reference=steps)):
        with pytest.raises(ParameterError) as info:
            fly()
        assert info.value.field == "reference"


class NumpyLQR:
    """The LQR (4.44) in NumPy, a plain Python controller block."""

    def __init__(self, gain):
        self.gain = np.asarray(gain).ravel()
        self.calls = 0
        self.resets = 0

    def reset(self):
        self.resets += 1

    def __call__(self, reference, estimate, dt):
        self.calls += 1
        return -self.gain @ (estimate - reference)


class RecordingFilter:
    """A Python estimator around the Kalman filter that records the reference moves."""

    def __init__(self, design):
        self.inner = KalmanFilter(design)
        self.moves = []

    def reset(self):
        self.inner.reset()

    def move_reference(self, offset):
        self.moves.append(np.array(offset))
        self.inner.move_reference(offset)

    def __call__(self, measurement):
        return self.inner(measurement)


def test_python_blocks_replace_the_defaults(design, reference, start):
    default = simulate(reference, design, config=CONFIG, x0=start, reference=STEPS)
    lqr = NumpyLQR(design.K_d)
    estimator = RecordingFilter(design)
    python = simulate(reference, design, controller=lqr, estimator=estimator, config=CONFIG,
                      x0=start, reference=STEPS)  # fmt: skip
    assert lqr.resets == 1 and lqr.calls == CONFIG.ticks(design.dt)
    assert len(estimator.moves) == 1 and np.linalg.norm(estimator.moves[0]) > 0.1
    np.testing.assert_allclose(python.plant, default.plant, rtol=0, atol=1e-9)
    # a weaker controller flies a different trajectory
    weak = simulate(reference, design, controller=NumpyLQR(0.5 * design.K_d), config=CONFIG,
                    x0=start, reference=STEPS)  # fmt: skip
    assert np.max(np.abs(weak.plant - default.plant)) > 1e-3


def _proportional_height_block(gain: float) -> CasadiBlock:
    """A user's CasADi controller: thrust from the height error alone (MX, expands to SX)."""
    reference = ca.MX.sym("reference", 12)
    estimate = ca.MX.sym("estimate", 12)
    dt = ca.MX.sym("dt")
    state = ca.MX.sym("state", 1)
    params = ca.MX.sym("params", 1)
    z = REDUCED_LAYOUT.index("s_z")
    u = -params * (estimate[z] - reference[z])
    f = ca.Function("height_p", [reference, estimate, dt, state, params], [u, state + dt])
    return CasadiBlock(f, params=[gain])


def test_a_casadi_controller_block_compiles_into_the_batch(design, reference, start):
    block = _proportional_height_block(2.0)
    config = SimulationConfig(duration_s=0.3, seed=1)
    compiled = simulate_batch(design, reference, start, config, controller=block)
    python = simulate(reference, design, controller=ControllerBlock(block), config=config,
                      x0=start)  # fmt: skip
    np.testing.assert_allclose(python.plant, compiled.plant, rtol=0, atol=1e-9)
    # its state (here the elapsed time) is part of the loop state
    assert compiled.controller_state[-1, 0, 0] == pytest.approx(0.3)
    lqr = simulate_batch(design, reference, start, config)
    assert np.max(np.abs(lqr.plant - compiled.plant)) > 1e-4


def test_block_errors_are_clear(design, reference):
    with pytest.raises(TypeError, match="CasADi controller block"):
        simulate_batch(design, reference, controller=NumpyLQR(design.K_d))
    with pytest.raises(ValueError, match="x_hat0"):
        simulate(reference, design, estimator=RecordingFilter(design), x_hat0=np.zeros(12))
    a, b, c, d, e = (ca.SX.sym(name, 3) for name in "abcde")
    bad = ca.Function("bad", [a, b, c, d, e], [a[0], d])
    with pytest.raises(ValueError, match="controller block 'bad'"):
        closed_loop_step("norm", None, bad)


def test_records_end_at_the_flight_end_or_the_config_is_refused(design, reference, start):
    short = simulate_batch(design, reference, start,
                           SimulationConfig(duration_s=0.05, record_every_s=1.0))  # fmt: skip
    np.testing.assert_allclose(short.t, [0.0, 0.05])  # a long interval: start and end
    assert short.tick == round(0.05 / design.dt)
    for config, field in ((SimulationConfig(duration_s=0.05, record_every_s=0.02),
                           "config.record_every_s"),
                          (SimulationConfig(duration_s=0.0004), "config.duration_s")):  # fmt: skip
        for fly in (lambda c=config: simulate(reference, design, config=c, x0=start),
                    lambda c=config: simulate_batch(design, reference, start, c)):  # fmt: skip
            with pytest.raises(ParameterError) as info:
                fly()
            assert info.value.field == field


def test_batch_arguments_of_the_wrong_shape_are_named(design, reference, start):
    config = SimulationConfig(duration_s=0.01)
    cases = ((dict(x0=np.zeros(13)), "x0"), (dict(x0=np.zeros((14, 0))), "x0"),
             (dict(x0=start, x_hat0=np.zeros(11)), "x_hat0"),
             (dict(x0=np.repeat(start[:, None], 3, axis=1), vehicle_ids=[0, 1]), "vehicle_ids"))
    for kwargs, field in cases:  # fmt: skip
        x0 = kwargs.pop("x0")
        with pytest.raises(ParameterError) as info:
            simulate_batch(design, reference, x0, config, **kwargs)
        assert info.value.field == field
