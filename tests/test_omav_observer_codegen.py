"""The Omav's wrench observer as flight C (``omnispin omav codegen --flight --observer``).

Checks: the generated C against the CasADi filter (with and without a GP, in flight and on a
recorded sequence); the guards (non-finite and out-of-range input, a corrupted state, NULL
arguments, a refused command); the local variance of its GP against the compensation's; the
flight code with the observer's C between its halves against the blocks; the example program
on the host and on the Cortex-M7 under qemu.
"""

from __future__ import annotations

import ctypes
import json
import shutil

import numpy as np
import pytest
from omnispin.solvers.codegen import STRICT_CORTEX_M7_FLAGS, STRICT_HOST_FLAGS, compile_c
from omnispin.solvers.compensation import GPCompensator, local_variance
from omnispin.solvers.omav_observer_codegen import (
    CompiledWrenchObserver,
    build_example,
    check_parameters,
    run_example,
)
from omnispin.symbolic.gp import posterior_variance
from omnispin.symbolic.omav_loop import ESTIMATE
from omnispin.symbolic.omav_observer import OBSERVER_PARAMETERS, OBSERVER_STATE
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.omav import OmavFlightCode, simulate, trajectory
from omnispin.toolbox.omav.control import Estimate
from omnispin.toolbox.omav.observer import ObserverSettings, WrenchObserver, wind_gust
from omnispin.toolbox.params import ParameterError

GUST = dict(gust_N=[6.0, -3.0, 2.0], start_s=0.3, duration_s=0.6)
LOCAL = ObserverSettings(variance="local")


def _flight_code(omav):
    start = trajectory("pitch").sample(0.0)
    return OmavFlightCode.geometric(omav, initial=Estimate(start.position, start.velocity,
                                                           start.rotation, start.omega))


def _fly(omav, observer, **extra):
    return simulate(omav, trajectory("pitch"), plant="default", duration_s=1.5,
                    compensator=observer, disturbance=wind_gust(**GUST), **extra)  # fmt: skip


@pytest.mark.parametrize("with_model", [False, True])
def test_c_flies_as_the_casadi_filter(omav, mismatch_model, with_model):
    """The C observer (with the GP's local variance when it has a model) in the loop flies as
    the CasADi block, to rounding, every call ``ok``."""
    model = mismatch_model if with_model else None
    observers = {backend: WrenchObserver(omav, 0.004, model=model, settings=LOCAL,
                                         backend=backend) for backend in ("casadi", "c")}
    logs = {backend: _fly(omav, observer) for backend, observer in observers.items()}
    for key in ("state", "wrench_cmd", "u_cmd"):
        np.testing.assert_allclose(getattr(logs["c"], key), getattr(logs["casadi"], key),
                                   rtol=0, atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(observers["c"].estimates, observers["casadi"].estimates,
                               rtol=0, atol=1e-9)  # fmt: skip
    assert observers["c"].statuses == {"ok": logs["c"].t.size}
    assert np.abs(observers["c"].estimates[-1][:3]).max() > 0.5  # it did see the gust


def test_local_variance_is_the_compensations(mismatch_model, rng):
    """The CasADi local variance picks the points the compensation's NumPy version picks."""
    variance = posterior_variance(mismatch_model, 8)
    for xi in mismatch_model.X[rng.integers(0, mismatch_model.n_points, 20)] + rng.normal(
            scale=0.3, size=(20, 6)):
        expected = [local_variance(mismatch_model, j, mismatch_model.kernel(j, xi,
                                                                            mismatch_model.X)[0], 8)
                    for j in range(mismatch_model.n_outputs)]  # fmt: skip
        np.testing.assert_allclose(np.asarray(variance(xi)).ravel(), expected, rtol=1e-10)
    with pytest.raises(ParameterError, match="local_points"):
        posterior_variance(mismatch_model, 0)


def test_flight_code_with_the_observer_c_flies_as_the_blocks(omav, mismatch_model):
    """The flight code's C with the observer's C and the GP compensation's C between its halves
    flies as the blocks with the same observer and compensation."""
    compensation = {kind: GPCompensator(mismatch_model, backend="c") for kind in ("c", "blocks")}
    c = _fly(omav, WrenchObserver(omav, 0.004, model=mismatch_model, settings=LOCAL,
                                  compensator=compensation["c"], backend="c"),
             flight_code=_flight_code(omav).compiled())  # fmt: skip
    blocks = _fly(omav, WrenchObserver(omav, 0.004, model=mismatch_model, settings=LOCAL,
                                       compensator=compensation["blocks"], backend="c"))
    assert c.t.size == blocks.t.size == 375 and c.status == blocks.status
    for key in ("u_cmd", "wrench_des", "wrench_cmd", "estimate"):
        np.testing.assert_allclose(getattr(c, key), getattr(blocks, key), rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def compiled(omav):
    observer = WrenchObserver(omav, 0.004)
    return CompiledWrenchObserver(observer.function, observer.parameters)


def _started(compiled, omav, steps=20):
    compiled.reset()
    hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    rest = ESTIMATE.pack(p=np.zeros(3), v=[0.01, 0.0, 0.0], R=np.eye(3).ravel(),
                         omega=[0.0, 0.02, 0.0])  # fmt: skip
    for _ in range(steps):
        assert compiled.step(hover, rest)[0] == "ok"
    return hover, rest


def _restarted(sent):
    state = np.zeros(OBSERVER_STATE.size)
    state[OBSERVER_STATE["W_prev"]] = sent
    state[OBSERVER_STATE["W_lag"]] = sent
    return state


def test_a_bad_input_restarts_the_filter_and_passes_the_wrench_through(compiled, omav):
    hover, rest = _started(compiled, omav)
    for bad, status in ((np.nan, "nonfinite_input"), (np.inf, "nonfinite_input"),
                        (2e6, "out_of_range")):
        estimate = rest.copy()
        estimate[ESTIMATE["omega"].start] = bad
        code, wrench = compiled.step(hover + 1.0, estimate)
        assert code == status
        np.testing.assert_array_equal(wrench, hover + 1.0)
        np.testing.assert_array_equal(compiled.state, _restarted(hover + 1.0))
        assert compiled.step(hover, rest)[0] == "ok"  # and it starts again
    sent = compiled.state[OBSERVER_STATE["W_prev"]]
    code, wrench = compiled.step(np.full(6, np.nan), rest)  # no wrench to pass: the last held
    assert code == "nonfinite_input"
    np.testing.assert_array_equal(wrench, sent)


def test_a_corrupted_state_restarts_and_null_arguments_are_refused(compiled, omav):
    hover, rest = _started(compiled, omav)
    corrupted = compiled.state
    corrupted[OBSERVER_STATE["P"].start + 13] = np.nan
    compiled.state = corrupted
    code, wrench = compiled.step(hover, rest)
    assert code == "numerical_failure"
    np.testing.assert_array_equal(wrench, hover)
    np.testing.assert_array_equal(compiled.state, _restarted(hover))
    lib, out = compiled._lib, np.full(6, -1.0)
    double_p = ctypes.POINTER(ctypes.c_double)
    out_p, hover_p = out.ctypes.data_as(double_p), hover.ctypes.data_as(double_p)
    assert lib.omnispin_observer_step(None, None, hover_p, None, out_p) == -3
    np.testing.assert_array_equal(out, hover)  # the desired wrench passed through
    assert lib.omnispin_observer_step(ctypes.byref(compiled._state), ctypes.byref(compiled._work),
                                      hover_p, rest.ctypes.data_as(double_p), None) == -3
    out[:] = -1.0
    assert lib.omnispin_observer_step(None, None, None, None, out_p) == -3
    np.testing.assert_array_equal(out, np.zeros(6))
    assert compiled.sent(np.full(6, np.nan)) == "nonfinite_input"
    assert lib.omnispin_observer_sent(None, hover_p) == -3


def test_sent_replaces_the_command_the_prediction_uses(compiled, omav):
    """After ``sent`` the next prediction is the CasADi filter's with that command."""
    observer = WrenchObserver(omav, 0.004)
    hover, rest = _started(compiled, omav, steps=1)
    state = _restarted(np.zeros(6))
    state = np.asarray(observer.function(hover, rest, 0.0, state, observer.parameters)[1]).ravel()
    command = hover + [2.0, 0.0, 0.0, 0.0, 0.1, 0.0]
    assert compiled.sent(command) == "ok"
    state[OBSERVER_STATE["W_prev"]] = command
    _, wrench = compiled.step(hover, rest)
    expected, state = (np.asarray(v).ravel()
                       for v in observer.function(hover, rest, 0.0, state, observer.parameters))
    np.testing.assert_allclose(wrench, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled.state, state, rtol=0, atol=1e-12)
    assert np.abs(compiled.external_wrench).max() > 0.01  # the command changed the estimate


def test_bad_settings_and_parameters_are_named(omav):
    with pytest.raises(ParameterError, match="^variance: must be 'exact' or 'local'"):
        ObserverSettings(variance="fast")
    with pytest.raises(ParameterError, match="^local_points: must be a positive integer"):
        ObserverSettings(local_points=0)
    with pytest.raises(ParameterError, match="^backend: must be one of"):
        WrenchObserver(omav, 0.004, backend="fortran")
    params = WrenchObserver(omav, 0.004).parameters.copy()
    params[OBSERVER_PARAMETERS["reject"]] = 0.5
    with pytest.raises(ParameterError, match=r"^parameters.reject: must be 0 or 1"):
        check_parameters(params)


def test_example_program_replays_the_casadi_filter(omav, mismatch_model, tmp_path):
    """The example program, fed a flight's desired wrenches, estimates and sent commands,
    prints the CasADi filter's wrench and estimate along them."""
    observer = WrenchObserver(omav, 0.004, model=mismatch_model, settings=LOCAL, backend="c",
                              compensator=GPCompensator(mismatch_model, backend="c"))
    log = _fly(omav, observer)
    inputs = (log.wrench_des[:150], log.estimate[:150], log.wrench_cmd[:150])
    files = observer.write_c(tmp_path, example=inputs)
    assert "malloc" not in "".join(p.read_text() for p in files if p.suffix in (".c", ".h"))
    compile_c([tmp_path / "omnispin_observer.c"], kind="executable",
              flags=(*STRICT_HOST_FLAGS, "-c"), libraries=(), name="omnispin_observer.o")
    out = run_example(build_example(tmp_path))
    wrench, external = observer.replay(*inputs)
    assert out["done"] and out["returncode"] == 0 and np.all(out["status"] == 0)
    np.testing.assert_allclose(out["wrench"], wrench, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["external_wrench"], external, rtol=0, atol=1e-12)
    np.testing.assert_allclose(external, observer.estimates[:150], rtol=0, atol=1e-12)


def test_cli_fly_with_the_observer_in_the_flight_code(capsys):
    """``omav fly --observer --flight-code`` flies the observer's C between the flight code's
    halves, as the blocks with the CasADi observer fly."""
    args = ["omav", "fly", "--trajectory", "pitch", "--duration", "1.0", "--plant", "default",
            "--gust", "6", "0", "0", "--gust-start", "0.2", "--gust-duration", "0.5", "--json",
            "--observer"]  # fmt: skip
    outs = []
    for extra in ([], ["--flight-code"]):
        assert main([*args, *extra]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    blocks, c = outs
    assert (blocks["observer"]["backend"], c["observer"]["backend"]) == ("casadi", "c")
    assert c["observer"]["statuses"] == {"ok": 250} and blocks["observer"]["statuses"] is None
    np.testing.assert_allclose(c["attitude_rms_deg"], blocks["attitude_rms_deg"], rtol=1e-9)
    for key in ("force_N", "torque_N_m"):
        np.testing.assert_allclose(c["observer"]["external_wrench_error_rms"][key],
                                   blocks["observer"]["external_wrench_error_rms"][key],
                                   rtol=1e-9)  # fmt: skip
    assert c["flight_code"]["calls"] == 250


def test_cli_codegen_checks_the_observer_in_the_flight_code(tmp_path, capsys):
    code = main(["omav", "codegen", "--flight", "--observer", "--run", "--json",
                 "--out", str(tmp_path)])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["observer"] is True
    check = out["check"]
    assert check["match"] and check["steps"] == 3000 and check["max_difference"] <= 1e-9
    assert check["observer"]["match"] and check["observer"]["statuses"] == {"ok": 3000}
    assert 0 < check["observer"]["median_us"] <= check["observer"]["max_us"]
    assert out["run"]["done"] and out["run"]["steps"] == 200
    assert {"omnispin_observer.h", "omav_wrench_observer.c"} <= {
        name.rsplit("/", 1)[-1] for name in out["files"]}
    assert main(["omav", "codegen", "--observer", "--out", str(tmp_path / "a")]) == 2
    assert "--observer: applies to --flight only" in capsys.readouterr().err


def test_cli_codegen_with_a_model_and_the_exact_variance(mismatch_model, tmp_path, capsys):
    path = mismatch_model.save(tmp_path / "model.npz")
    code = main(["omav", "codegen", "--flight", "--observer", "--model", str(path),
                 "--variance", "exact", "--json", "--out", str(tmp_path / "c")])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["variance"] == "exact" and out["check"]["match"]
    assert out["check"]["observer"]["statuses"] == {"ok": 3000}
    assert main(["omav", "codegen", "--flight", "--variance", "exact",
                 "--out", str(tmp_path / "d")]) == 2  # fmt: skip
    assert "--variance: applies to --model only" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_cli_cortex_m7_under_qemu_equals_the_host(tmp_path, capsys):
    code = main(["omav", "codegen", "--flight", "--observer", "--target", "cortex-m7", "--run",
                 "--json", "--out", str(tmp_path)])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    comparison = out["run"]["host_comparison"]
    assert comparison["match"] and comparison["same_status"] and comparison["steps"] == 200
    assert out["build"]["flash_bytes_by_object"]["omav_wrench_observer.o"] > 0
    assert out["run"]["stack_used_bytes"] > 0
    compile_c([tmp_path / "omnispin_observer.c"], kind="executable",
              flags=(*STRICT_CORTEX_M7_FLAGS, "-c"), libraries=(),
              compiler="arm-none-eabi-gcc", name="omnispin_observer.o")  # fmt: skip


def test_extreme_inputs_keep_every_output_finite(compiled, omav, rng):
    """Random desired wrenches and estimates up to the input limit, with NaN, infinities and
    huge entries among them: every output and state stays finite, every status is named."""
    compiled.reset()
    hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    statuses = set()
    for k in range(600):
        scale = 10.0 ** rng.integers(-3, 7)
        wrench = hover + scale * rng.standard_normal(6)
        estimate = scale * rng.standard_normal(ESTIMATE.size)
        if k % 7 == 0:
            estimate[rng.integers(ESTIMATE.size)] = rng.choice([np.nan, np.inf, -np.inf])
        if k % 11 == 0:
            wrench[rng.integers(6)] = np.nan
        status, out = compiled.step(wrench, estimate)
        statuses.add(status)
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(compiled.state)), (k, status)
        assert np.all(np.isfinite(compiled.external_wrench))
    assert statuses <= {"ok", "nonfinite_input", "out_of_range", "numerical_failure"}
    assert {"ok", "nonfinite_input", "out_of_range"} <= statuses


def test_a_sequence_of_unequal_lengths_is_refused(compiled):
    with pytest.raises(ParameterError, match="^estimates: must be one per desired wrench"):
        compiled.time_sequence(np.zeros((5, 6)), np.zeros((4, ESTIMATE.size)))
