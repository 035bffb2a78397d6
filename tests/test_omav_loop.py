"""The Omav's closed loop as blocks: replaceable blocks, the log, the compiled batch."""

import casadi as ca
import numpy as np
import pytest
from omnispin.symbolic.omav_loop import ESTIMATE
from omnispin.toolbox.loop import CasadiBlock
from omnispin.toolbox.omav import (
    CompiledLoop,
    DefaultMismatch,
    GeometricController,
    SimulationConfig,
    simulate,
    simulate_batch,
    tracking_errors,
    trajectory,
)

FAST = SimulationConfig(dt_s=0.002, controller_rate_hz=250.0)


def test_constant_compensation_shows_in_the_log(omav):
    offset = np.array([0.5, -0.2, 1.0, 0.05, -0.03, 0.2])
    w = ca.SX.sym("W_des", 6)
    python = simulate(omav, trajectory("pitch"), compensator=lambda wd: wd + offset,
                      config=FAST, duration_s=0.5)  # fmt: skip
    casadi_fn = simulate(omav, trajectory("pitch"), config=FAST, duration_s=0.5,
                         compensator=ca.Function("offset", [w], [w + offset]))  # fmt: skip
    for log in (python, casadi_fn):
        np.testing.assert_allclose(log.wrench_cmd - log.wrench_des, np.tile(offset, (125, 1)),
                                   atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(python.state, casadi_fn.state, atol=1e-12)


def test_a_controller_passed_in_replaces_the_geometric_one(omav):
    calls = []

    def hover_controller(reference, estimate, dt):
        calls.append(dt)
        return np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])

    log = simulate(omav, trajectory("pitch"), controller=hover_controller, config=FAST,
                   duration_s=0.2)  # fmt: skip
    assert len(calls) == 50 and calls[0] == pytest.approx(0.004)
    np.testing.assert_array_equal(log.wrench_des[:, 2], omav.mass * omav.gravity)
    # the pitching reference starts after a rest: hovering in place is the right answer
    assert np.max(np.abs(log.position_error())) < 1e-3


def test_the_log_holds_measurements_and_block_times(omav):
    log = simulate(omav, trajectory("figure8"), plant="default", config=FAST, duration_s=0.4)
    # the first specific force is the reference's (hover-like), not zero
    assert 8.0 < log.accel_meas[0, 2] < 11.6
    np.testing.assert_allclose(log.omega_meas[0], log.state[0, 10:13], atol=0.03)
    assert set(log.compute_time) >= {"estimator", "controller", "compensator", "allocator",
                                     "plant"}  # fmt: skip
    assert all(v.shape == log.t.shape and np.all(v >= 0) for v in log.compute_time.values())
    # the true wrench differs from the command under the mismatched plant
    assert np.max(np.abs(log.wrench_true - log.wrench_cmd)) > 0.05


def test_external_force_gives_the_spring_offset_of_the_position_loop(omav):
    """With no position integral, a constant push F settles at e = F / (m omega_p^2) (5.6)."""
    push = np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0])  # body y, the vehicle stays level
    log = simulate(omav, trajectory("pitch"), disturbance=lambda t, x: push, config=FAST,
                   duration_s=0.9)  # fmt: skip
    offset = push[1] / (omav.mass * 3.5**2)
    assert log.position_error()[-1, 1] == pytest.approx(offset, rel=0.05)


def test_divergence_is_a_result_not_an_exception(omav):
    def broken(reference, estimate, dt):
        return np.array([0.0, 0.0, 0.0, 5.0, 0.0, 0.0])  # free fall, spinning up

    config = SimulationConfig(dt_s=0.002, divergence_rate_rad_s=20.0)
    log = simulate(omav, trajectory("pitch"), controller=broken, config=config, duration_s=3.0)
    assert log.diverged and 0.0 < log.diverged_at < 3.0
    assert tracking_errors(log)["diverged"] is True


def test_divergence_before_the_first_sample_is_a_result(omav):
    def thrown_away(u):
        return np.array([0.0, 0.0, 1e9, 0.0, 0.0, 0.0])  # 1e9 N: gone within one period

    log = simulate(omav, trajectory("figure8"), plant=thrown_away, duration_s=0.2)
    errors = tracking_errors(log)
    assert log.diverged and errors["samples"] == 0 and errors["diverged"] is True
    assert errors["attitude_rms_deg"] is None and errors["tilt_rate_max_rad_s"] is None


def test_casadi_blocks_of_the_wrong_signature_are_named(omav):
    w, state, params = ca.SX.sym("W", 6), ca.SX.sym("s", 0), ca.SX.sym("p", 0)
    no_estimate = CasadiBlock(ca.Function("comp", [w, state, params], [w, state]))
    short = CasadiBlock(ca.Function("alloc", [w, state, params], [w[:3], ca.SX(0), state]))
    for role, block in (("compensator", no_estimate), ("allocator", short)):
        for fly in (lambda r=role, b=block: simulate(omav, trajectory("pitch"), duration_s=0.1,
                                                     **{r: b}),
                    lambda r=role, b=block: CompiledLoop(omav, trajectory("pitch"), **{r: b})):
            with pytest.raises(ValueError, match=f"the {role} block"):
                fly()


def test_blocks_of_the_wrong_kind_are_named(omav):
    with pytest.raises(ValueError, match="plant"):
        simulate(omav, trajectory("pitch"), plant=lambda: None, duration_s=0.1)
    with pytest.raises(ValueError, match="compensator"):
        CompiledLoop(omav, trajectory("pitch"), compensator=lambda w: w)


def test_a_batch_of_unrelated_trajectories_is_refused(omav):
    """One kernel flies one trajectory family: pitch and figure-8 together must not pass."""
    with pytest.raises(ValueError, match="one family"):
        simulate_batch(omav, [trajectory("pitch"), trajectory("figure8")], seeds=[3, 4],
                       duration_s=0.1)  # fmt: skip


def test_empty_batches_and_bad_seeds_are_named(omav):
    from omnispin.toolbox.omav.simulation import SimulationConfig
    from omnispin.toolbox.params import ParameterError

    for call, field in ((lambda: simulate_batch([], trajectory("pitch"), duration_s=0.1),
                         "params"),
                        (lambda: simulate_batch(omav, [], duration_s=0.1), "trajectory"),
                        (lambda: CompiledLoop(omav, trajectory("pitch"), n_flights=0),
                         "n_flights"),
                        (lambda: SimulationConfig(seed=-1), "seed"),
                        (lambda: SimulationConfig(plant_seed=2**64), "plant_seed")):  # fmt: skip
        with pytest.raises(ParameterError) as info:
            call()
        assert info.value.field == field


def test_compiled_batch_flies_the_python_loop_to_1e9(omav):
    """Same blocks and noise seeds: the compiled batch and the Python loop agree (to 1e-9)."""
    seeds, plant_seeds = [0, 5, 9], [1, 2, 3]
    plants = [DefaultMismatch(omav, seed=s) for s in plant_seeds]
    batch = simulate_batch(omav, trajectory("figure8"), seeds=seeds, plant=plants, config=FAST,
                           duration_s=1.0)  # fmt: skip
    assert batch.alive.all()
    for i, (seed, plant_seed) in enumerate(zip(seeds, plant_seeds, strict=True)):
        config = SimulationConfig(dt_s=0.002, seed=seed, plant_seed=plant_seed)
        log = simulate(omav, trajectory("figure8"), plant="default", config=config,
                       duration_s=1.0)  # fmt: skip
        np.testing.assert_allclose(batch.state[i], log.state, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.u_cmd[i], log.u_cmd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.accel_meas[i], log.accel_meas, rtol=0, atol=1e-9)
    # different seeds and draws give different flights
    assert np.max(np.abs(batch.state[0] - batch.state[1])) > 1e-4


def test_casadi_blocks_fly_in_the_batch(omav):
    """A user's CasADi controller and compensator compile into the batched step."""
    est = ca.SX.sym("estimate", ESTIMATE.size)
    geometric = GeometricController(omav).casadi_block(FAST.dt_control)
    w = ca.SX.sym("W_des", 6)
    s, c = ca.SX.sym("state", 1), ca.SX.sym("params", 6)
    # a compensator with state: counts its calls and adds the count times its offset, so the
    # log shows whether the state is carried from one control period to the next
    offset = np.r_[0, 0, 0, 0, 0, 0.002]
    counting = CasadiBlock(ca.Function("counting", [w, est, ca.SX.sym("t"), s, c],
                                       [w + c * (s + 1), s + 1]), params=offset)  # fmt: skip
    batch = simulate_batch(omav, trajectory("pitch"), controller=geometric,
                           compensator=counting, config=FAST, duration_s=0.2)  # fmt: skip
    calls = np.arange(1, 51)
    np.testing.assert_allclose(batch.wrench_cmd[0] - batch.wrench_des[0],
                               np.outer(calls, offset), rtol=0, atol=1e-12)  # fmt: skip
    python = simulate(omav, trajectory("pitch"), controller=geometric, compensator=counting,
                      config=FAST, duration_s=0.2)  # fmt: skip
    np.testing.assert_allclose(python.wrench_cmd - python.wrench_des, np.outer(calls, offset),
                               rtol=0, atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(batch.state[0], python.state, atol=1e-9)


def test_rate_limited_allocation_respects_the_servo_and_says_so(omav):
    log = simulate(omav, trajectory("figure8"), config=FAST, duration_s=4.0)
    errors = tracking_errors(log)
    assert errors["tilt_rate_max_rad_s"] <= omav.tilt_rate_max + 1e-9
    assert errors["rate_limited_samples"] > 0
    free = simulate(omav, trajectory("figure8"), config=SimulationConfig(
        dt_s=0.002, tilt_rate_limit=False), duration_s=4.0)  # fmt: skip
    assert tracking_errors(free)["tilt_rate_max_rad_s"] > omav.tilt_rate_max


def test_gp_compensation_flies_in_the_compiled_batch(omav, mismatch_model):
    """The GP compensator's CasADi block (an MX step, CasADi's C) equals the Python loop."""
    from omnispin.solvers.compensation import CompensatorSettings, GPCompensator

    compensator = GPCompensator(mismatch_model, CompensatorSettings(variance="exact"))
    block = compensator.casadi_block()
    batch = simulate_batch(omav, trajectory("pitch"), seeds=[3, 4], plant="default",
                           compensator=block, config=FAST, duration_s=0.6)  # fmt: skip
    python = simulate(omav, trajectory("pitch"), plant="default", compensator=block,
                      config=SimulationConfig(dt_s=0.002, seed=3), duration_s=0.6)  # fmt: skip
    np.testing.assert_allclose(batch.state[0], python.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.wrench_cmd[0], python.wrench_cmd, rtol=0, atol=1e-9)
    # the block computes what the compensator (Python solver) computes
    reference = simulate(omav, trajectory("pitch"), plant="default", compensator=compensator,
                         config=SimulationConfig(dt_s=0.002, seed=3), duration_s=0.6)
    np.testing.assert_allclose(reference.wrench_cmd, python.wrench_cmd, rtol=0, atol=1e-9)
    assert np.max(np.abs(python.wrench_cmd - python.wrench_des)) > 0.05
