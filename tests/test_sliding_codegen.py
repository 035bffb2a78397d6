"""The learned gain schedule of aerial sliding as flight C (``omnispin omav sliding-codegen``).

Checks: the CasADi schedule against a NumPy implementation of sections 3.3 and 3.6 and
(7.6)-(7.7); the generated C against the CasADi schedule and against the gains the simplified
simulator applied in a closed-loop flight; the guards (non-finite input, NULL arguments, a
corrupted state); the Cortex-M7 build under qemu against the host build.
"""

import ctypes
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from omnispin.solvers.codegen import (
    STRICT_CORTEX_M7_FLAGS,
    STRICT_HOST_FLAGS,
    compile_c,
)
from omnispin.solvers.sliding_codegen import (
    CompiledGainSchedule,
    check_parameters,
    initial_state,
    schedule_functions,
    write_sources,
)
from omnispin.symbolic.impedance import (
    FILTERED_MEASUREMENTS,
    SCHEDULE_MEASUREMENT,
    SCHEDULE_PARAMETERS,
    SCHEDULE_STATE,
    SCHEDULED_GAINS,
)
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.sliding.controllers import StudentPolicy
from omnispin.toolbox.sliding.learning import initial_weights
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import (
    FILTERS,
    OBSERVATION,
    schedule_parameters,
    unfiltered_measurements,
)

SIZES = (6, 32, 32, 32, 2)
#: Measurement scales: pitch rate, pitch error, position error, velocity, friction, normal force.
SCALES = np.array([0.5, 0.1, 0.05, 0.2, 5.0, 10.0])


@pytest.fixture(scope="module")
def params():
    return SlidingParams.reference()


@pytest.fixture(scope="module")
def policy():
    rng = np.random.default_rng(11)
    return StudentPolicy(initial_weights(SIZES, rng), rng.standard_normal(6) * SCALES * 0.1,
                         SCALES)  # fmt: skip


@pytest.fixture(scope="module")
def compiled(policy, params):
    return CompiledGainSchedule(policy.casadi(), schedule_parameters(params))


def _numpy_schedule(policy, parameters, measurements):
    """Sections 3.3 and 3.6 and (7.6)-(7.7) written out in NumPy, from the reset state."""
    c = SCHEDULE_PARAMETERS.split(parameters)
    alpha_in, alpha_out, slew = c["alpha_in"][0], c["alpha_out"][0], c["slew"][0]
    filtered = [SCHEDULE_MEASUREMENT.index(name) for name in FILTERED_MEASUREMENTS]
    y, a_f, out = np.zeros(len(filtered)), np.full(2, 0.5), []
    for m in measurements:
        y = y + alpha_in * (m[filtered] - y)
        z = m.copy()
        z[filtered] = y
        pi = policy(z[:, None]).ravel()
        a_f = a_f + np.clip(alpha_out * (np.clip(pi, 0, 1) - a_f), -slew, slew)
        k = c["k_min"] + (c["k_max"] - c["k_min"]) * a_f
        out.append(np.r_[k, 2.0 * c["zeta"][0] * np.sqrt(k)])
    return np.array(out)


def _casadi_schedule(policy, parameters, measurements):
    """The CasADi schedule's gains (K, 4) along ``measurements`` from the reset, and its state."""
    schedule, _ = schedule_functions(policy.casadi())
    state, gains = initial_state(), []
    for m in measurements:
        g, state, _ = schedule(m, state, parameters)
        gains.append(np.asarray(g).ravel())
    return np.array(gains), np.asarray(state).ravel()


def _measurements(rng, n):
    return np.cumsum(rng.standard_normal((n, 6)) * SCALES * 0.2, axis=0)


def test_the_simulator_filters_the_channels_the_schedule_filters():
    assert OBSERVATION == tuple(
        f"{name}_f" if f"{name}_f" in FILTERS.names else name
        for name in SCHEDULE_MEASUREMENT.names
    )
    assert FILTERS.names == tuple(f"{name}_f" for name in FILTERED_MEASUREMENTS)


def test_casadi_schedule_equals_sections_3_3_and_3_6_written_in_numpy(policy, params, rng):
    parameters = schedule_parameters(params)
    _, held = schedule_functions(policy.casadi())
    measurements = _measurements(rng, 300)
    gains, state = _casadi_schedule(policy, parameters, measurements)
    np.testing.assert_allclose(gains, _numpy_schedule(policy, parameters, measurements),
                               rtol=1e-12, atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(np.asarray(held(state, parameters)).ravel(), gains[-1],
                               rtol=1e-14)  # fmt: skip
    # the slew limit binds: the normalised gains move by at most `slew` per period
    c = SCHEDULE_PARAMETERS.split(parameters)
    k = gains[:, SCHEDULED_GAINS["k"]]
    action = (k - c["k_min"]) / (c["k_max"] - c["k_min"])
    steps = np.abs(np.diff(np.vstack([[0.5, 0.5], action]), axis=0))
    assert steps.max() <= c["slew"][0] * (1 + 1e-9)
    assert np.isclose(steps.max(), c["slew"][0])  # and it binds on this sequence


def test_c_equals_the_casadi_schedule_and_builds_with_strict_flags(policy, params, compiled,
                                                                   tmp_path, rng):  # fmt: skip
    parameters = schedule_parameters(params)
    measurements = _measurements(rng, 400)
    reference, state = _casadi_schedule(policy, parameters, measurements)
    compiled.reset()
    _, gains, status = compiled.time_sequence(measurements)
    assert np.all(status == 0)
    np.testing.assert_allclose(gains, reference, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled.state, state, rtol=0, atol=1e-12)
    write_sources(policy.casadi(), parameters, tmp_path)
    assert "malloc" not in "".join(p.read_text() for p in tmp_path.glob("*.[ch]"))
    obj = compile_c([tmp_path / "omnispin_sliding.c"], kind="executable",
                    flags=(*STRICT_HOST_FLAGS, "-c"), libraries=(), name="omnispin_sliding.o")
    assert obj.stat().st_size > 0


def test_a_nonfinite_measurement_holds_the_gains_and_the_state(compiled, rng):
    compiled.reset()
    for m in _measurements(rng, 50):
        status, before = compiled.step(m)
        assert status == "ok"
    state = compiled.state
    for bad in (np.nan, np.inf, -np.inf):
        m = np.ones(6)
        m[3] = bad
        status, gains = compiled.step(m)
        assert status == "nonfinite_input"
        np.testing.assert_array_equal(gains, before)
        np.testing.assert_array_equal(compiled.state, state)
    assert compiled.step(np.zeros(6))[0] == "ok"  # and it goes on


def test_a_corrupted_state_is_reset_and_null_arguments_are_refused(compiled, params):
    c = SCHEDULE_PARAMETERS.split(schedule_parameters(params))
    reset_gains = np.r_[(c["k_min"] + c["k_max"]) / 2,
                        2 * c["zeta"] * np.sqrt((c["k_min"] + c["k_max"]) / 2)]
    bad = initial_state()
    bad[SCHEDULE_STATE["action_f"]] = np.nan
    compiled.state = bad
    status, gains = compiled.step(np.full(6, np.nan))
    assert status == "nonfinite_input"
    np.testing.assert_allclose(gains, reset_gains, rtol=1e-14)
    np.testing.assert_array_equal(compiled.state, initial_state())
    lib, out = compiled._lib, np.full(4, -1.0)
    out_p = out.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    code = lib.omnispin_sliding_step(None, ctypes.byref(compiled._work), None, out_p)
    assert code == -3
    np.testing.assert_allclose(out, reset_gains, rtol=1e-14)
    assert lib.omnispin_sliding_step(ctypes.byref(compiled._state), ctypes.byref(compiled._work),
                                     np.zeros(6).ctypes.data_as(out_p.__class__), None) == -3
    status, held = compiled.step(np.ones(6))
    assert status == "ok"
    out[:] = -1.0
    assert lib.omnispin_sliding_step(ctypes.byref(compiled._state), ctypes.byref(compiled._work),
                                     None, out_p) == -3  # a NULL measurement: the gains held
    np.testing.assert_array_equal(out, held)


def test_huge_measurements_keep_the_gains_finite_and_inside_their_ranges(compiled, params):
    c = SCHEDULE_PARAMETERS.split(schedule_parameters(params))
    compiled.reset()
    statuses = set()
    # saturating inputs, then alternating ones at the largest double, whose filter overflows
    sequence = [np.full(6, 1e300)] * 200 + [np.full(6, -1e300)] * 200 + [
        np.full(6, (-1.0) ** i * 1.79e308) for i in range(20)]
    for m in sequence:
        status, gains = compiled.step(m)
        statuses.add(status)
        assert np.all(np.isfinite(gains)) and np.all(np.isfinite(compiled.state))
        k = gains[SCHEDULED_GAINS["k"]]
        assert np.all(k >= c["k_min"] - 1e-12) and np.all(k <= c["k_max"] + 1e-12)
    assert statuses == {"ok", "numerical_failure"}


def test_unfiltered_measurements_invert_the_input_filter(rng):
    alpha = 0.09
    raw = rng.standard_normal((200, 3, 6))
    y, z = np.zeros((3, 6)), np.zeros_like(raw)
    for k in range(raw.shape[0]):
        y = y + alpha * (raw[k] - y)
        z[k] = raw[k]
        for name in FILTERS.names:
            z[k, :, OBSERVATION.index(name)] = y[:, OBSERVATION.index(name)]
    np.testing.assert_allclose(unfiltered_measurements(z, alpha), raw, rtol=0, atol=1e-10)


def test_parameters_out_of_range_are_named():
    good = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01, k_min=[5, 25],
                                    k_max=[20, 100], zeta=0.8)  # fmt: skip
    check_parameters(good)
    for name, value, match in (("alpha_in", 1.5, r"alpha_in: must be in \(0, 1\]"),
                               ("slew", 0.0, "slew: must be > 0"),
                               ("zeta", np.nan, "zeta: must be finite")):
        bad = good.copy()
        bad[SCHEDULE_PARAMETERS[name]] = value
        with pytest.raises(ParameterError, match=match):
            check_parameters(bad)
    bad = good.copy()
    bad[SCHEDULE_PARAMETERS["k_max"]] = [4.0, 100.0]
    with pytest.raises(ParameterError, match="k_min <= k_max"):
        check_parameters(bad)


def test_cli_check_flight_reproduces_the_simulators_gains(policy, tmp_path, capsys):
    path = tmp_path / "policy.json"
    policy.save(path)
    code = main(["omav", "sliding-codegen", "--policy", str(path), "--duration", "4.0", "--run",
                 "--json", "--out", str(tmp_path / "c")])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["steps"] == 800 and out["check"]["statuses"] == {"ok": 800}
    assert out["check"]["max_difference"] <= 1e-12  # against the CasADi schedule
    assert out["check"]["max_difference_to_flight"] <= 1e-9  # against the simulator's gains
    assert out["run"]["done"] and out["run"]["steps"] == 800 and out["run"]["returncode"] == 0
    assert out["parameters"]["k_min"] == [5.0, 25.0]


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_cli_cortex_m7_under_qemu_equals_the_host(policy, tmp_path, capsys):
    path = tmp_path / "policy.json"
    policy.save(path)
    code = main(["omav", "sliding-codegen", "--policy", str(path), "--duration", "1.0",
                 "--surface", "rock", "--target", "cortex-m7", "--run", "--json",
                 "--out", str(tmp_path / "c")])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["run"]["host_comparison"] == {"steps": 200, "max_difference": 0.0,
                                             "same_status": True, "match": True}
    assert out["build"]["flash_bytes"] > 0 and out["run"]["stack_used_bytes"] > 0
    obj = compile_c([tmp_path / "c" / "omnispin_sliding.c"], kind="executable",
                    flags=(*STRICT_CORTEX_M7_FLAGS, "-c"), libraries=(),
                    compiler="arm-none-eabi-gcc", name="omnispin_sliding.o")  # fmt: skip
    assert obj.stat().st_size > 0


@pytest.mark.parametrize("content, arguments, constraint", [
    ("not json", [], "must be a policy file of StudentPolicy.save (not JSON"),
    ('{"theta": []}', [], "with the keys theta, z_mean, z_scale, hidden"),
    (None, ["--duration", "0"], "--duration: must be at least one control period"),
    (None, ["--duration", "nan"], "and at most 120.0 s (got nan)"),
    (None, ["--duration", "1e12"], "and at most 120.0 s (got 1000000000000.0)"),
])  # fmt: skip
def test_cli_rejects_bad_input_naming_it(policy, tmp_path, content, arguments, constraint):
    path = tmp_path / "policy.json"
    if content is None:
        policy.save(path)
    else:
        path.write_text(content)
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "sliding-codegen",
         "--policy", str(path), *arguments, "--out", str(tmp_path / "c")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and constraint in lines[0]


def test_the_flight_c_flies_the_omav_loop_as_the_casadi_block(params, policy):
    """Software in the loop: the Omav with the default mismatched plant slides along a wall
    with the gain schedule in the compiled flight C, as with the CasADi controller block."""
    from omnispin.symbolic.contact import flat_map
    from omnispin.toolbox.omav import SimulationConfig, simulate
    from omnispin.toolbox.sliding.blocks import (
        ContactDisturbance,
        FlightCodeImpedanceController,
        ImpedanceController,
        sliding_reference,
    )

    sp = params.replace(approach_time=1.0, settle_time=0.5, accel_time=0.5)
    config = SimulationConfig(dt_s=0.002, controller_rate_hz=250.0)
    wall = ContactDisturbance(sp, flat_map(0.3), dt=config.dt_s)
    reference = sliding_reference(sp, duration_s=3.0)
    block = ImpedanceController(sp, policy)
    flight = block.compiled()
    assert isinstance(flight, FlightCodeImpedanceController)
    with pytest.raises(ParameterError, match="policy: must be given"):
        ImpedanceController(sp).compiled()
    logs = [simulate(sp.omav(), reference, plant="default", config=config, controller=c,
                     disturbance=wall) for c in (block, flight)]  # fmt: skip
    assert not logs[0].diverged and not logs[1].diverged
    assert flight.statuses == ["ok"] * logs[1].t.size
    # the same IEEE operations in the C and in CasADi's virtual machine: the same flight
    np.testing.assert_array_equal(logs[1].state, logs[0].state)
    np.testing.assert_array_equal(logs[1].wrench_des, logs[0].wrench_des)
    for name, value in block.state.items():  # the same filters, gains and observer at the end
        np.testing.assert_array_equal(flight.state[name], value)
    assert np.max(np.abs(flight.state["action_f"] - 0.5)) > 0.05  # the schedule moved the gains


def test_cli_refuses_a_check_flight_that_diverged(policy, tmp_path, monkeypatch, capsys):
    from omnispin.toolbox.cli import omav_sliding_codegen

    def diverging(params, policy, surface, steps, seed):
        measurements = np.zeros((steps, 6))
        measurements[150:] = np.nan
        return measurements, np.zeros((steps, 2))

    monkeypatch.setattr(omav_sliding_codegen, "_check_flight", diverging)
    path = tmp_path / "policy.json"
    policy.save(path)
    assert main(["omav", "sliding-codegen", "--policy", str(path), "--duration", "1",
                 "--out", str(tmp_path / "c")]) == 2  # fmt: skip
    assert "diverged after 0.75 s" in capsys.readouterr().err
