"""The Monospinner's flight code (estimator, LQR, thrust limit) and its generated C.

The C is checked against the closed loop the toolbox flies (the same measurements give the
same commands and estimates as the compiled loop's step), against itself on the Cortex-M7
under qemu, and for its guards.
"""

import ctypes
import json
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from omnispin.solvers.codegen import (
    FLIGHT_INPUT_LIMIT,
    STRICT_HOST_FLAGS,
    compile_c,
)
from omnispin.solvers.monospinner_flight_codegen import (
    FLIGHT_FUNCTION,
    FLIGHT_STATUS,
    build_example,
    check_flight,
    run_example,
    write_sources,
)
from omnispin.symbolic.monospinner_loop import (
    DIVERGENCE_LIMITS,
    MEASURED_STATES,
    NOISE_BLOCKS,
    SENSOR_NOISE,
    closed_loop_step,
    measurement,
)
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.monospinner import (
    ConstantGainEKF,
    FlightCode,
    KalmanFilter,
    LQRController,
    design_controller,
    simulate,
)
from omnispin.toolbox.monospinner.blocks import sensor_parameters
from omnispin.toolbox.monospinner.flight import hand_launch, hand_launch_state, takeoff
from omnispin.toolbox.params import ParameterError


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


@pytest.fixture(scope="module")
def ekf_flight(reference, design):
    return FlightCode.lqr(design, reference, estimator="ekf", integral_weight=1.0).compiled()


def _thrown_flight(code: FlightCode, vehicle, design, steps: int, seed: int):
    """A thrown vehicle flown by the compiled loop's step with sensor noise (no actuator noise,
    so the applied thrust is the command sent); returns the measurements ``z`` the loop's
    sensor gave, and the thrust and the estimate it recorded at every step."""
    step = closed_loop_step(vehicle.drag_law, code.estimator.function,
                            code.controller.function)  # fmt: skip
    sensor = sensor_parameters(design, noise=True)
    p = step.params.pack(
        vehicle=vehicle.vector(), sensor=sensor, f_bar=design.f_bar, f_max=design.max_thrust,
        dt=design.dt, actuator_std=0.0,
        estimator=code.estimator.params, controller=code.controller.params,
        s_ref=np.zeros(3), limits=DIVERGENCE_LIMITS.pack(distance=10.0, rate=500.0),
    )  # fmt: skip
    x0 = hand_launch_state(design, np.array([6.0, -4.0, 3.0]), np.radians(25.0),
                           np.radians(-15.0))  # fmt: skip
    x = np.concatenate([x0, code.initial_state])
    rng = np.random.default_rng(seed)
    zs, thrusts, estimates = [], [], []
    for _ in range(steps):
        w = rng.standard_normal(NOISE_BLOCKS.size)
        w_sensor = np.concatenate([w[NOISE_BLOCKS[name]] for name in SENSOR_NOISE.names])
        plant = x[step.state["plant"]]
        zs.append(np.asarray(measurement()(plant, np.zeros(3), w_sensor, sensor)).ravel())
        x_next, y, _ = (np.asarray(v).ravel() for v in step.function(x, p, w, 0))
        record = step.record.split(y)
        thrusts.append(record["f_com"][0])
        estimates.append(record["estimate"])
        x = x_next
    return np.array(zs), np.array(thrusts), np.array(estimates)


@pytest.mark.parametrize("estimator, weight", [("kalman", None), ("ekf", 1.0)])
def test_the_c_flies_the_closed_loop_like_the_compiled_step(reference, design, estimator,
                                                            weight):  # fmt: skip
    """Fed the measurements of a hard throw, the compiled C sends the loop's thrust, within
    rounding, including where the thrust limit cuts the command."""
    code = FlightCode.lqr(design, reference, estimator=estimator, integral_weight=weight)
    zs, thrusts, estimates = _thrown_flight(code, reference, design, 1500, seed=2)
    assert np.any(thrusts == design.max_thrust) and np.any(thrusts == 0.0)  # both bounds hit
    assert np.any((thrusts > 0.0) & (thrusts < design.max_thrust))
    compiled = code.compiled()
    f_c, e_c = [], []
    state = code.initial_state
    for z in zs:
        status, f_com = compiled.step(z)
        assert status == "ok"
        f_c.append(f_com)
        _, state, estimate, _ = code(z, state)
        e_c.append(estimate)
    np.testing.assert_allclose(f_c, thrusts, rtol=0, atol=1e-9)
    np.testing.assert_allclose(e_c, estimates, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.state, state, rtol=0, atol=1e-9)
    # the same composition written out with the Python loop's blocks (4.44), (4.45), (4.49)
    blocks = (ConstantGainEKF(design, reference) if estimator == "ekf" else KalmanFilter(design),
              LQRController(design) if weight is None
              else LQRController.with_integral(design, weight))  # fmt: skip
    u_prev, f_python = 0.0, []
    for z in zs:
        u = blocks[1](np.zeros(12), blocks[0](np.append(z, u_prev)), design.dt)
        f_python.append(min(max(design.f_bar + u, 0.0), design.max_thrust))
        u_prev = f_python[-1] - design.f_bar
    np.testing.assert_allclose(f_c, f_python, rtol=0, atol=1e-9)


def test_nonfinite_input_holds_the_last_command_and_keeps_the_state(design):
    code = FlightCode.lqr(design)
    compiled = code.compiled()
    z = np.zeros(len(MEASURED_STATES))
    z[MEASURED_STATES.index("s_z")] = -0.5  # measured 0.5 m below: thrust up
    for _ in range(200):
        status, f_com = compiled.step(z)
    assert status == "ok" and f_com > design.f_bar
    state = compiled.state
    bad = z.copy()
    bad[MEASURED_STATES.index("q")] = np.inf
    assert compiled.step(bad) == ("nonfinite_input", f_com)
    np.testing.assert_array_equal(compiled.state, state)
    bad[MEASURED_STATES.index("q")] = 2.0 * FLIGHT_INPUT_LIMIT  # finite, but no measurement
    assert compiled.step(bad) == ("out_of_range", f_com)
    np.testing.assert_array_equal(compiled.state, state)
    u_prev = state[code.step.state["u_prev"]][0]
    assert f_com == pytest.approx(design.f_bar + u_prev, abs=1e-12)
    compiled.state = np.full(code.step.state.size, np.nan)  # a corrupted state is reset
    assert compiled.step(z) == ("numerical_failure", design.f_bar)
    np.testing.assert_array_equal(compiled.state, code.initial_state)


def test_null_arguments_give_a_status_and_a_finite_command(design):
    """The flight API's NULL guard, called through the compiled library itself."""
    compiled = FlightCode.lqr(design).compiled()
    lib = compiled._lib
    state, work = ctypes.byref(compiled._state), ctypes.byref(compiled._work)
    z = np.zeros(len(MEASURED_STATES))
    f = ctypes.c_double(np.nan)
    code = lib.omnispin_monospinner_step(state, work, None, ctypes.byref(f))
    assert FLIGHT_STATUS[code] == "invalid_argument" and f.value == design.f_bar
    f.value = np.nan
    pz = z.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    assert FLIGHT_STATUS[lib.omnispin_monospinner_step(None, work, pz, ctypes.byref(f))] == (
        "invalid_argument")
    assert f.value == design.f_bar  # no state: the hover thrust
    assert FLIGHT_STATUS[lib.omnispin_monospinner_step(state, work, pz, None)] == (
        "invalid_argument")


def test_move_reference_moves_the_position_estimate_as_the_python_estimator(design):
    code = FlightCode.lqr(design)
    compiled = code.compiled()
    python = KalmanFilter(design)
    rng = np.random.default_rng(5)
    u_prev = 0.0
    for z in rng.normal(0.0, 0.05, (20, len(MEASURED_STATES))):
        python(np.append(z, u_prev))  # the filter (4.49) told the command sent before
        _, f_com = compiled.step(z)
        u_prev = f_com - design.f_bar
    offset = np.array([0.0, 0.1, -1.0])
    assert compiled.move_reference(offset) == "ok"
    python.move_reference(offset)
    np.testing.assert_allclose(compiled.state[code.step.state["estimator"]], python.state,
                               rtol=0, atol=1e-12)  # fmt: skip
    before = compiled.state
    assert compiled.move_reference([np.nan, 0.0, 0.0]) == "nonfinite_input"
    np.testing.assert_array_equal(compiled.state, before)
    with pytest.raises(ParameterError, match="offset"):
        compiled.move_reference([1.0, 2.0])


def test_sources_are_strict_c_without_dynamic_memory_and_inputs_are_checked(design, tmp_path):
    code = FlightCode.lqr(design)
    code.write_c(tmp_path)
    wrapper = tmp_path / "omnispin_monospinner.c"
    for path in (wrapper, tmp_path / f"{FLIGHT_FUNCTION}.c"):
        assert "malloc" not in path.read_text()
    # the hand-written wrapper builds with the strict warnings too
    compile_c([wrapper], kind="executable", flags=(*STRICT_HOST_FLAGS, f"-I{tmp_path}", "-c"),
              libraries=(), name="omnispin_monospinner.o")  # fmt: skip
    bad = code.parameters.copy()
    bad[code.step.params["dt"]] = 0.0
    with pytest.raises(ParameterError, match="parameters.dt"):
        check_flight(code.step, bad)
    with pytest.raises(ParameterError, match="example"):
        write_sources(code.step, code.parameters, tmp_path, example=np.zeros((3, 8)))
    with pytest.raises(ParameterError, match="initial_state"):
        write_sources(code.step, code.parameters, tmp_path, initial_state=np.zeros(3))
    with pytest.raises(ParameterError, match="vehicle"):
        FlightCode.lqr(design, estimator="ekf")
    with pytest.raises(ParameterError, match="estimator"):
        FlightCode.lqr(design, estimator="luenberger")


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
@pytest.mark.parametrize("estimator", ["kalman", "ekf"])
def test_cortex_m7_under_qemu_equals_the_host_and_the_python_binding(reference, design,
                                                                     estimator, tmp_path):
    """Bit for bit with the Kalman filter (4.49) (arithmetic only); the extended filter's
    ``sin`` and ``cos`` come from each target's C library and may differ in the last bit."""
    code = FlightCode.lqr(design, reference, estimator=estimator, integral_weight=1.0)
    zs, _, _ = _thrown_flight(code, reference, design, 80, seed=3)
    code.write_c(tmp_path, target="cortex-m7", example=zs)
    n_state = code.step.state.size
    board = run_example(build_example(tmp_path, "cortex-m7"), "cortex-m7", n_state=n_state)
    host = run_example(build_example(tmp_path, "host"), "host", n_state=n_state)
    assert board["done"] and board["returncode"] == 0 and board["stack_used_bytes"] > 0
    assert np.array_equal(board["status"], host["status"]) and np.all(host["status"] == 0)
    if estimator == "kalman":
        np.testing.assert_array_equal(board["f_com"], host["f_com"])
        np.testing.assert_array_equal(board["state"], host["state"])
    else:
        np.testing.assert_allclose(board["f_com"], host["f_com"], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(board["state"], host["state"], rtol=1e-12, atol=1e-15)
    compiled = code.compiled()
    np.testing.assert_array_equal([compiled.step(z)[1] for z in zs], host["f_com"])


def test_cli_writes_builds_and_checks_the_lqr_flight_code(tmp_path, capsys):
    argv = ["monospinner", "codegen", "--controller", "lqr", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["controller"], out["estimator"]["kind"], out["target"]) == ("lqr", "kalman",
                                                                           "host")
    assert out["check"]["max_difference"] < 1e-12 and out["check"]["statuses"] == {"ok": 2000}
    assert out["timing"]["median_us"] > 0 and out["state"] == {"estimator": 12, "u_prev": 1,
                                                               "controller": 1}
    assert (tmp_path / "omnispin_monospinner_config.h").exists()
    for argv, field in (
        (["--controller", "lqr", "--estimator", "none"], "--estimator"),
        (["--controller", "lqr", "--horizon", "5"], "--horizon"),
        (["--controller", "lqr", "--integral-weight", "-1"], "--integral-weight"),
        (["--integral-weight", "1"], "--integral-weight"),
    ):
        assert main(["monospinner", "codegen", *argv, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err


@pytest.mark.parametrize("estimator", ["kalman", "ekf"])
def test_software_in_the_loop_flies_the_throw_as_the_compiled_batch(reference, design,
                                                                    estimator):  # fmt: skip
    """The compiled C flown in the Python loop (``flight_code``) against the blocks flown in
    the compiled batch, on a throw past the LQR's linear region with noise."""
    code = FlightCode.lqr(design, reference, estimator=estimator)
    ekf = ConstantGainEKF(design, reference) if estimator == "ekf" else None
    blocks = hand_launch(design, reference, rate_fraction=0.5, tilt_deg=35.0, estimator=ekf)
    c = hand_launch(design, reference, rate_fraction=0.5, tilt_deg=35.0,
                    flight_code=code.compiled())  # fmt: skip
    saturated = np.isin(blocks.flight.f_com, (0.0, design.max_thrust))
    assert np.any(saturated)
    np.testing.assert_allclose(c.flight.plant, blocks.flight.plant, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.flight.f_com, blocks.flight.f_com, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.flight.estimate, blocks.flight.estimate, rtol=0, atol=1e-9)
    assert c.flight.block_times["controller"].size > 0


def test_software_in_the_loop_follows_the_take_off_step(reference, design):
    """The reference step reaches the C through ``move_reference``; the height integral too."""
    heavy = reference.replace(mass=1.03 * reference.mass)
    code = FlightCode.lqr(design, integral_weight=0.3)
    blocks = takeoff(design, heavy, integral_weight=0.3)
    c = takeoff(design, heavy, flight_code=code.compiled())
    np.testing.assert_allclose(c.flight.plant, blocks.flight.plant, rtol=0, atol=1e-9)
    assert c.recovered and c.height_offset == pytest.approx(blocks.height_offset, abs=1e-9)
    with pytest.raises(ParameterError, match="flight_code"):
        simulate(reference, design, flight_code=code.compiled(),
                 controller=LQRController(design))  # fmt: skip
    with pytest.raises(ParameterError, match="integral_weight"):
        takeoff(design, heavy, integral_weight=0.3, flight_code=code.compiled())


def test_cli_flies_the_flight_code_in_the_loop(tmp_path, capsys):
    argv = ["monospinner", "fly", "--estimator", "ekf", "--duration", "3", "--json"]
    assert main([*argv, "--flight-code", "--out", str(tmp_path / "c")]) == 0
    c = json.loads(capsys.readouterr().out)
    assert main([*argv, "--out", str(tmp_path / "blocks")]) == 0
    blocks = json.loads(capsys.readouterr().out)
    assert blocks["flight_code"] is None and c["flight_code"]["calls"] == 3000
    assert c["max_distance_m"] == pytest.approx(blocks["max_distance_m"], abs=1e-9)
    assert main([*argv, "--flight-code", "--controller", "mpc", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--flight-code" in err and "Traceback" not in err


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_every_command_is_finite_and_inside_the_bounds_whatever_the_measurements(design,
                                                                                 ekf_flight,
                                                                                 seed):  # fmt: skip
    """Measurements with entries scaled by up to 1e300, NaN or +-inf, and reference moves of
    any size, into the extended filter and the LQR with the height integral: ``f_com`` stays
    finite and inside ``[0, f_max]``, and so does the state."""
    compiled = ekf_flight
    rng = np.random.default_rng(seed)
    compiled.reset()
    for _ in range(40):
        z = rng.normal(0.0, 0.3, len(MEASURED_STATES))
        hits = rng.random(z.shape) < 0.15
        z[hits] *= 10.0 ** rng.uniform(-3.0, 300.0, int(hits.sum()))
        bad = rng.random(z.shape) < 0.03
        z[bad] = rng.choice([np.nan, np.inf, -np.inf], int(bad.sum()))
        if rng.random() < 0.1:
            assert compiled.move_reference(rng.normal(0.0, 1.0, 3) * 10.0 ** rng.uniform(
                0.0, 300.0)) in FLIGHT_STATUS.values()  # fmt: skip
        status, f_com = compiled.step(z)
        assert status in FLIGHT_STATUS.values()
        assert np.isfinite(f_com) and 0.0 <= f_com <= design.max_thrust
        assert np.all(np.isfinite(compiled.state))
    # finite glitches above the input limit are refused, so the state recovers on sane inputs
    for z in rng.normal(0.0, 0.05, (50, len(MEASURED_STATES))):
        status, _ = compiled.step(z)
    assert status == "ok"

