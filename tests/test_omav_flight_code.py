"""The Omav's flight code (estimator, geometric controller, allocation) and its generated C.

The C is checked against the closed loop the toolbox flies (fed the loop's measurements and
references it sends the loop's commands, with the same allocation bits), against the Python
blocks, against itself on the Cortex-M7 under qemu, and for its guards.
"""

import ctypes
import dataclasses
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
from omnispin.solvers.compensation import GPCompensator
from omnispin.solvers.omav_flight_codegen import (
    OMAV_FLIGHT_FUNCTION,
    OMAV_FLIGHT_STATUS,
    build_example,
    run_example,
    write_sources,
)
from omnispin.symbolic.omav import ACTUATORS
from omnispin.symbolic.omav_loop import ALLOCATION_STATUS, MEASUREMENT, REFERENCE
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.omav import (
    ControllerGains,
    Estimate,
    GeometricController,
    OmavFlightCode,
    OmavParams,
    SimulationConfig,
    simulate,
    trajectory,
)
from omnispin.toolbox.omav.blocks import loop_blocks
from omnispin.toolbox.omav.control import Reference
from omnispin.toolbox.omav.estimation import Measurement
from omnispin.toolbox.omav.flight_code import record_flight
from omnispin.toolbox.params import ParameterError

STEPS = 3000  # 12 s at 250 Hz: the figure-8 to its 63 degrees of tilt and back


@pytest.fixture(scope="module")
def omav():
    return OmavParams.reference()


@pytest.fixture(scope="module")
def figure8():
    return trajectory("figure8")


@pytest.fixture(scope="module")
def code(omav, figure8):
    start = figure8.sample(0.0)
    return OmavFlightCode.geometric(omav, initial=Estimate(start.position, start.velocity,
                                                           start.rotation, start.omega))


@pytest.fixture(scope="module")
def recording(omav, figure8):
    return record_flight(omav, figure8, STEPS, seed=4)


@pytest.fixture(scope="module")
def compiled(code):
    return code.compiled()


def test_the_c_flies_the_closed_loop_like_the_compiled_step(code, compiled, recording):
    """The loop's commands within rounding, saturated and rate-limited periods included."""
    bits = recording.status
    assert np.any(bits & ALLOCATION_STATUS["saturated"])
    assert np.any(bits & ALLOCATION_STATUS["rate_limited"]) and np.any(bits == 0)
    compiled.reset()
    u_c, bits_c, wrench_c = [], [], []
    state = code.initial_state
    for m, r in zip(recording.measurements, recording.references, strict=True):
        status, u, allocation = compiled.step(m, r)
        assert status == "ok"
        u_c.append(u)
        bits_c.append(allocation)
        wrench_c.append(compiled.wrench_des)
        *_, state, estimate = (np.asarray(v).ravel()
                               for v in code.step.function(m, r, state, code.parameters))
        np.testing.assert_allclose(compiled.estimate, estimate, rtol=0, atol=1e-9)
    np.testing.assert_allclose(u_c, recording.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(wrench_c, recording.wrench_des, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(bits_c, bits)
    np.testing.assert_allclose(compiled.state, state, rtol=0, atol=1e-9)


def test_the_flight_code_is_the_python_blocks_composed(omav, figure8, code, recording):
    """The CasADi composition against the simulator's Python estimator, controller and
    allocator, on the first 300 periods (the measurements the loop gave)."""
    blocks = loop_blocks(omav, figure8, SimulationConfig(), plant="nominal")
    state = code.initial_state
    for k, (m, r) in enumerate(zip(recording.measurements[:300], recording.references[:300],
                                   strict=True)):
        parts = MEASUREMENT.split(m)
        ref = REFERENCE.split(r)
        measurement = Measurement(parts["gyro"], parts["accel"], parts["mocap_p"],
                                  parts["mocap_R"].reshape(3, 3, order="F"),
                                  bool(parts["mocap_new"][0]), k * blocks.dt_control)  # fmt: skip
        estimate = blocks.estimator(measurement)
        reference = Reference(ref["p"], ref["v"], ref["a"], ref["R"].reshape(3, 3, order="F"),
                              ref["omega"], ref["omega_dot"])  # fmt: skip
        wrench = blocks.controller(reference, estimate, blocks.dt_control)
        allocation = blocks.allocator(wrench)
        u, _, w_des, state = code(m, r, state)
        np.testing.assert_allclose(w_des, wrench, rtol=0, atol=1e-8)
        np.testing.assert_allclose(u, allocation.u, rtol=0, atol=1e-8)


def test_nonfinite_input_holds_the_last_command_and_keeps_the_state(code, compiled,
                                                                    recording):  # fmt: skip
    compiled.reset()
    for m, r in zip(recording.measurements[:100], recording.references[:100], strict=True):
        status, u, _ = compiled.step(m, r)
    assert status == "ok"
    state = compiled.state
    m, r = recording.measurements[100].copy(), recording.references[100].copy()
    m[MEASUREMENT["gyro"].start] = np.nan
    status, held, bits = compiled.step(m, r)
    assert (status, bits) == ("nonfinite_input", 0)
    np.testing.assert_array_equal(held, u)
    np.testing.assert_array_equal(compiled.state, state)
    r[REFERENCE["omega_dot"].start] = np.inf
    assert compiled.step(recording.measurements[100], r)[0] == "nonfinite_input"
    np.testing.assert_array_equal(compiled.state, state)
    r[REFERENCE["omega_dot"].start] = 2.0 * FLIGHT_INPUT_LIMIT  # finite, but no reference
    status, held_again, _ = compiled.step(recording.measurements[100], r)
    assert status == "out_of_range"
    np.testing.assert_array_equal(held_again, u)
    np.testing.assert_array_equal(compiled.state, state)
    compiled.state = np.full(code.step.state.size, np.nan)  # a corrupted state is reset
    status, u_reset, _ = compiled.step(recording.measurements[100], recording.references[100])
    assert status == "numerical_failure"
    np.testing.assert_array_equal(compiled.state, code.initial_state)
    np.testing.assert_array_equal(u_reset, code.initial_state[code.step.state["u"]])
    with pytest.raises(ParameterError, match="measurement"):
        compiled.step(np.zeros(3), recording.references[0])


def test_null_arguments_give_a_status_and_a_finite_command(code, compiled, recording):
    """The flight API's NULL guard, called through the compiled library itself."""
    lib = compiled._lib
    compiled.reset()
    state, work = ctypes.byref(compiled._state), ctypes.byref(compiled._work)
    u = np.full(18, np.nan)
    pu = u.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    m = np.ascontiguousarray(recording.measurements[0])
    pm = m.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    idle = code.initial_state[code.step.state["u"]]
    assert OMAV_FLIGHT_STATUS[lib.omnispin_omav_step(state, work, pm, None, pu, None)] == (
        "invalid_argument")
    np.testing.assert_array_equal(u, idle)
    u[:] = np.nan
    assert OMAV_FLIGHT_STATUS[lib.omnispin_omav_step(None, work, pm, pm, pu, None)] == (
        "invalid_argument")
    np.testing.assert_array_equal(u, idle)  # no state: the reset state's commands
    assert OMAV_FLIGHT_STATUS[lib.omnispin_omav_step(state, work, pm, pm, None, None)] == (
        "invalid_argument")


def test_sources_are_strict_c_without_dynamic_memory_and_inputs_are_checked(omav, code,
                                                                            tmp_path):
    code.write_c(tmp_path)
    wrapper = tmp_path / "omnispin_omav.c"
    for path in (wrapper, tmp_path / f"{OMAV_FLIGHT_FUNCTION}.c"):
        assert "malloc" not in path.read_text()
    compile_c([wrapper], kind="executable", flags=(*STRICT_HOST_FLAGS, f"-I{tmp_path}", "-c"),
              libraries=(), name="omnispin_omav.o")  # fmt: skip
    with pytest.raises(ParameterError, match="parameters"):
        write_sources(code.step, code.parameters[:-1], code.initial_state, tmp_path)
    bad = code.initial_state.copy()
    bad[0] = np.nan
    with pytest.raises(ParameterError, match="initial_state"):
        write_sources(code.step, code.parameters, bad, tmp_path)
    with pytest.raises(ParameterError, match="example"):
        code.write_c(tmp_path, example=(np.zeros((3, 19)), np.zeros((2, 24))))
    with pytest.raises(ParameterError, match="config.allocation"):
        OmavFlightCode.geometric(omav, config=SimulationConfig(allocation="qp"))


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_cortex_m7_under_qemu_equals_the_host_and_the_python_binding(code, compiled,
                                                                     recording, tmp_path):
    """The same statuses and bits, the commands within the last bits: the board's newlib and
    the host's glibc may round the allocation's ``atan2`` differently."""
    window = slice(1500, 1700)  # the high-tilt part of the figure-8, where the servos limit
    example = (recording.measurements[window], recording.references[window])
    code.write_c(tmp_path, target="cortex-m7", example=example)
    board = run_example(build_example(tmp_path, "cortex-m7"), "cortex-m7")
    host = run_example(build_example(tmp_path, "host"), "host")
    assert board["done"] and board["returncode"] == 0 and board["stack_used_bytes"] > 0
    assert np.array_equal(board["status"], host["status"]) and np.all(host["status"] == 0)
    np.testing.assert_array_equal(board["allocation"], host["allocation"])
    np.testing.assert_allclose(board["u"], host["u"], rtol=1e-13, atol=1e-13)
    compiled.reset()
    np.testing.assert_array_equal([compiled.step(m, r)[1] for m, r in zip(*example,
                                                                           strict=True)],
                                  host["u"])  # fmt: skip


def test_cli_writes_builds_and_checks_the_flight_code(tmp_path, capsys):
    argv = ["omav", "codegen", "--flight", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["code"], out["target"], out["trajectory"]) == ("flight", "host", "figure8")
    check = out["check"]
    assert check["match"] and check["max_difference"] < 1e-12
    assert check["statuses"] == {"ok": check["steps"]}
    assert check["allocation"]["rate_limited"] > 0 and check["allocation"]["exact"] > 0
    assert sum(check["allocation"].values()) == check["steps"]
    assert out["timing"]["median_us"] > 0 and out["state"] == {
        "estimator": 15, "controller": 6, "allocator": 7, "u": 18}
    assert (tmp_path / "omnispin_omav_config.h").exists() and out["model"] is None
    for option in (["--trajectory", "pitch"], ["--model", "gp.npz"]):
        assert main(["omav", "codegen", *option, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert option[0] in err and "Traceback" not in err


def test_cli_writes_and_checks_the_compensated_flight_code(tmp_path, capsys, mismatch_model):
    model = str(mismatch_model.save(tmp_path / "gp.npz"))
    out_dir = tmp_path / "c"
    assert main(["omav", "codegen", "--flight", "--model", model, "--run", "--out",
                 str(out_dir), "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == model and out["check"]["plant"] == "default"
    assert out["check"]["match"] and out["check"]["statuses"] == {"ok": out["check"]["steps"]}
    assert out["run"]["done"] and (out_dir / "omnispin_gp.c").exists()
    assert "#define OMNISPIN_OMAV_WITH_GP 1" in (out_dir / "omnispin_omav_config.h").read_text()


def test_flight_code_of_other_blocks_flies_their_loop(omav, figure8):
    """``from_blocks`` with a controller of other gains: its C sends what the loop flown with
    that controller sent, and not what the default gains send."""
    soft = GeometricController(omav, ControllerGains(position_frequency_rad_s=2.0,
                                                     attitude_integral_gain=0.0))  # fmt: skip
    recording = record_flight(omav, figure8, 500, seed=7, controller=soft)
    blocks = loop_blocks(omav, figure8, SimulationConfig(), plant="nominal",
                         controller=soft).casadi_blocks()  # fmt: skip
    code = OmavFlightCode.from_blocks(omav, blocks["estimator"], blocks["controller"],
                                      blocks["allocator"])  # fmt: skip
    compiled = code.compiled()
    u = np.array([compiled.step(m, r)[1] for m, r in zip(recording.measurements,
                                                          recording.references, strict=True)])
    np.testing.assert_allclose(u, recording.u, rtol=0, atol=1e-9)
    default = record_flight(omav, figure8, 500, seed=7)
    assert np.max(np.abs(default.u - recording.u)) > 1e-3
    with pytest.raises(ValueError, match="SX Function"):
        mx = blocks["controller"].function.wrap()
        OmavFlightCode.from_blocks(omav, blocks["estimator"],
                                   dataclasses.replace(blocks["controller"], function=mx),
                                   blocks["allocator"])  # fmt: skip


def test_software_in_the_loop_flies_as_the_python_blocks(omav, figure8, code, compiled):
    """The compiled C flown in the loop against the default blocks, on the mismatched plant."""
    blocks = simulate(omav, figure8, plant="default", duration_s=2.0)
    c = simulate(omav, figure8, plant="default", duration_s=2.0, flight_code=compiled)
    assert c.status == blocks.status and "rate_limited" in c.status
    for name in ("state", "u_cmd", "wrench_des", "estimate"):
        np.testing.assert_allclose(getattr(c, name), getattr(blocks, name), rtol=0, atol=1e-9)
    with pytest.raises(ParameterError, match="flight_code.*controller"):
        simulate(omav, figure8, flight_code=compiled, duration_s=0.1,
                 controller=GeometricController(omav))  # fmt: skip
    slow = OmavFlightCode.geometric(omav, config=SimulationConfig(controller_rate_hz=100.0))
    with pytest.raises(ParameterError, match="control period of 0.01 s"):
        simulate(omav, figure8, flight_code=slow.compiled(), duration_s=0.1)


def test_cli_flies_the_flight_code_in_the_loop(capsys, tmp_path, mismatch_model):
    argv = ["omav", "fly", "--trajectory", "pitch", "--duration", "1", "--plant", "default",
            "--json"]  # fmt: skip
    model = str(mismatch_model.save(tmp_path / "gp.npz"))
    for extra in ([], ["--model", model]):
        assert main([*argv, *extra, "--flight-code"]) == 0
        c = json.loads(capsys.readouterr().out)
        assert main([*argv, *extra]) == 0
        python = json.loads(capsys.readouterr().out)
        assert c["controller"] == "geometric" and python["flight_code"] is None
        assert c["flight_code"]["calls"] == c["samples"] == 250
        np.testing.assert_allclose(c["attitude_rms_deg"], python["attitude_rms_deg"],
                                   rtol=1e-9)  # fmt: skip
    for option, field in ((["--allocation", "qp"], "--allocation"),
                          (["--controller", "nmpc"], "--flight-code")):  # fmt: skip
        assert main([*argv, "--flight-code", *option]) == 2
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err


def test_gp_compensation_goes_between_the_halves(omav, figure8, code, compiled, recording,
                                                 mismatch_model):  # fmt: skip
    """The GP compensator's C (5.15)-(5.20) between ``control`` and ``allocate`` flies as the
    blocks with the same compensator; the compensation is not nothing."""
    gp = GPCompensator(mismatch_model, backend="c")
    blocks = simulate(omav, figure8, plant="default", duration_s=1.0, compensator=gp)
    gp = GPCompensator(mismatch_model, backend="c")
    c = simulate(omav, figure8, plant="default", duration_s=1.0, compensator=gp,
                 flight_code=compiled)  # fmt: skip
    assert np.max(np.abs(c.wrench_cmd - c.wrench_des)) > 1e-3
    for name in ("state", "u_cmd", "wrench_des", "wrench_cmd"):
        np.testing.assert_allclose(getattr(c, name), getattr(blocks, name), rtol=0, atol=1e-9)


def test_the_halves_guard_their_order_and_inputs(code, compiled, recording):
    compiled.reset()
    status, u, _ = compiled.allocate(np.zeros(6))  # no control in this period
    assert status == "invalid_argument"
    np.testing.assert_array_equal(u, code.initial_state[code.step.state["u"]])
    m, r = recording.measurements[0], recording.references[0]
    status, wrench = compiled.control(m, r)
    np.testing.assert_allclose(wrench, recording.wrench_des[0], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(compiled.state, code.initial_state)  # not yet committed
    assert compiled.allocate([np.nan, 0, 0, 0, 0, 0])[0] == "nonfinite_input"
    np.testing.assert_array_equal(compiled.state, code.initial_state)  # the period discarded
    assert compiled.allocate(np.zeros(6))[0] == "invalid_argument"  # nothing pending now
    assert compiled.control(m, r)[0] == "ok"
    status, u, bits = compiled.allocate(wrench)
    assert status == "ok" and bits == recording.status[0]
    np.testing.assert_allclose(u, recording.u[0], rtol=0, atol=1e-9)
    assert compiled.step(m, r)[0] == "ok"
    with pytest.raises(ParameterError, match="wrench_cmd"):
        compiled.allocate(np.zeros(5))
    with pytest.raises(ParameterError, match="^references: must be one per measurement"):
        compiled.time_sequence(recording.measurements[:3], recording.references[:2])


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_the_example_program_compensates_between_the_halves(code, compiled, recording,
                                                            mismatch_model, tmp_path):
    """The package written with a GP model: its example program, on the board under qemu and
    on the host, sends what the halves and the GP compensator's C send from Python."""
    window = slice(1500, 1600)
    example = (recording.measurements[window], recording.references[window])
    code.write_c(tmp_path, target="cortex-m7", example=example, gp=mismatch_model)
    board = run_example(build_example(tmp_path, "cortex-m7"), "cortex-m7")
    host = run_example(build_example(tmp_path, "host"), "host")
    assert board["done"] and board["returncode"] == 0 and np.all(host["status"] == 0)
    np.testing.assert_array_equal(board["allocation"], host["allocation"])
    np.testing.assert_allclose(board["u"], host["u"], rtol=0, atol=1e-12)
    gp = GPCompensator(mismatch_model, backend="c")
    compiled.reset()
    u_python, u_plain = [], []
    for m, r in zip(*example, strict=True):
        _, wrench = compiled.control(m, r)
        u_python.append(compiled.allocate(gp(wrench))[1])
    compiled.reset()
    u_plain = [compiled.step(m, r)[1] for m, r in zip(*example, strict=True)]
    np.testing.assert_allclose(host["u"], u_python, rtol=0, atol=1e-12)
    assert np.max(np.abs(host["u"] - np.array(u_plain))) > 1e-4  # the compensation acts


def _hostile(rng: np.random.Generator, values: np.ndarray) -> np.ndarray:
    """``values``, or (one time in three) with some entries scaled by up to 1e300 or replaced
    by NaN or +-inf."""
    out = values.copy()
    if rng.random() < 2.0 / 3.0:
        return out
    hits = rng.random(out.shape) < 0.15
    out[hits] *= 10.0 ** rng.uniform(-3.0, 300.0, int(hits.sum()))
    bad = rng.random(out.shape) < 0.03
    out[bad] = rng.choice([np.nan, np.inf, -np.inf], int(bad.sum()))
    return out


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_every_command_is_finite_and_inside_the_bounds_whatever_the_inputs(omav, code,
                                                                           compiled, recording,
                                                                           seed):  # fmt: skip
    """Hostile measurements, references and wrench commands through the step and the halves:
    the commands stay finite and inside the actuator bounds, and so does the state."""
    rng = np.random.default_rng(seed)
    compiled.reset()
    start = int(rng.integers(0, STEPS - 40))
    for k in range(start, start + 40):
        m = _hostile(rng, recording.measurements[k])
        r = _hostile(rng, recording.references[k])
        if rng.random() < 0.5:
            status, u, _ = compiled.step(m, r)
        else:
            compiled.control(m, r)
            w = _hostile(rng, recording.wrench_des[k])
            status, u, _ = compiled.allocate(w)
        assert status in OMAV_FLIGHT_STATUS.values()
        parts = ACTUATORS.split(u)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(compiled.state))
        assert np.all((parts["f"] >= omav.thrust_min) & (parts["f"] <= omav.thrust_max))
        assert np.all((parts["alpha"] >= omav.tilt_min) & (parts["alpha"] <= omav.tilt_max))
    # finite glitches above the input limit are refused, so the state recovers on sane inputs
    for k in range(start + 40, start + 90):
        status, _, _ = compiled.step(recording.measurements[k % STEPS],
                                     recording.references[k % STEPS])  # fmt: skip
    assert status == "ok"
