"""The Monospinner MPC's generated C: equal to the SX iterations, guarded, flown in the loop."""

import ctypes
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from omnispin.solvers.codegen import HOST_FLAGS, STRICT_CORTEX_M7_FLAGS, compile_c
from omnispin.solvers.monospinner_mpc_codegen import (
    MPC_STATUS,
    CompiledMPC,
    FastGradientMPC,
    build_example,
    example_estimates,
    run_example,
    write_sources,
)
from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.monospinner import (
    MPCController,
    MPCSettings,
    SimulationConfig,
    design_controller,
    hover_state,
    simulate,
)
from omnispin.toolbox.params import ParameterError


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


@pytest.mark.parametrize("block", [10, 1])
def test_generated_c_equals_the_sx_iterations(design, block):
    """Step after step (warm start shifted for ``block = 1``), the C's plan is the SX graph's."""
    mpc = MPCController(design, MPCSettings(horizon=8, block=block, iterations=12))
    spec = mpc.fast_gradient()
    assert spec.shift == (block == 1)
    compiled = CompiledMPC(spec)
    fgm, params = spec.function(), spec.parameters()
    rng = np.random.default_rng(block)
    U = np.zeros(8)
    saturated = 0
    for _ in range(60):
        estimate, reference = rng.normal(0, 0.2, 12), rng.normal(0, 0.02, 12)
        status, u = compiled.step(estimate, reference)
        warm = np.append(U[1:], U[-1]) if spec.shift else U
        U = np.asarray(fgm(estimate - reference, warm, params)).ravel()
        assert status == "ok"
        np.testing.assert_allclose(compiled.U, U, rtol=0, atol=1e-12)
        assert u == pytest.approx(U[0], abs=1e-12)
        saturated += int(np.isclose(u, mpc.upper) or np.isclose(u, mpc.lower))
    assert 0 < saturated < 60  # both regimes were exercised


def test_nonfinite_input_gives_the_previous_command_inside_the_bounds(design):
    mpc = MPCController(design, MPCSettings(horizon=6, iterations=5))
    compiled = CompiledMPC(mpc.fast_gradient())
    estimate = np.zeros(12)
    estimate[2] = -1.0  # below the reference: the upper bound
    status, u = compiled.step(estimate)
    assert status == "ok" and u == pytest.approx(mpc.upper)
    bad = estimate.copy()
    bad[5] = np.nan
    status, fallback = compiled.step(bad)
    assert status == "nonfinite_input" and fallback == u
    assert np.all(compiled.U == 0.0)  # the warm start was reset
    status, fallback = compiled.step(estimate, np.full(12, np.inf))
    assert status == "nonfinite_input" and fallback == 0.0  # after a reset: the hover thrust
    with pytest.raises(ParameterError, match="estimate"):
        compiled.step(np.zeros(11))


@pytest.mark.parametrize("solver", ["fgm", "osqp"])
def test_python_blocks_fall_back_as_the_c_does_on_nonfinite_input(design, solver):
    """The SX block and the OSQP block: the C's fallback command and reset, then recovery."""
    settings = MPCSettings(horizon=6, iterations=5, solver=solver)
    python = MPCController(design, settings)
    compiled = MPCController(design, settings).compiled()
    zero, low, nan = np.zeros(12), np.zeros(12), np.full(12, np.nan)
    low[2] = -1.0  # below the reference: the upper bound
    commands = []
    for estimate, reference in ((low, zero), (nan, zero), (low, np.full(12, np.inf)),
                                (low, zero), (low, zero)):  # fmt: skip
        u = python(reference, estimate, design.dt)
        u_c = compiled(reference, estimate, design.dt)
        commands.append(u)
        assert np.isfinite(u) and u == pytest.approx(u_c, abs=1e-6)
    assert commands[1] == pytest.approx(python.upper)  # the previous command
    assert commands[2] == 0.0  # after the reset: the hover thrust
    assert compiled.status_counts == {"ok": 3, "nonfinite_input": 2}


def test_compiled_controller_flies_the_python_loop_like_the_sx_block(design, reference):
    settings = MPCSettings(horizon=6, block=10, iterations=8, solver="fgm")
    x0 = hover_state(design)
    x0[INERTIAL_BLOCKS["omega"]] *= 1.3  # a throw that saturates the thrust
    config = SimulationConfig(duration_s=0.3, seed=2)
    sx = simulate(reference, design, controller=MPCController(design, settings), config=config,
                  x0=x0)  # fmt: skip
    controller = MPCController(design, settings).compiled()
    c = simulate(reference, design, controller=controller, config=config, x0=x0)
    np.testing.assert_allclose(c.plant, sx.plant, rtol=0, atol=1e-9)
    assert controller.status_counts == {"ok": round(config.duration_s / design.dt)}


def test_sources_have_no_dynamic_memory_and_bounds_are_validated(design, tmp_path):
    mpc = MPCController(design)
    names = {path.name for path in write_sources(mpc.fast_gradient(), tmp_path)}
    assert names == {"omnispin_mpc_config.h", "omnispin_mpc.h", "omnispin_mpc.c",
                     "omnispin_mpc_bench.c", "omnispin_mpc_example.c",
                     "omnispin_mpc_example_inputs.h", "omnispin_example_output.h"}  # fmt: skip
    assert "malloc" not in (tmp_path / "omnispin_mpc.c").read_text()
    with pytest.raises(ParameterError, match="bounds"):
        FastGradientMPC(mpc.qp, 1.0, -1.0, 5)
    with pytest.raises(ParameterError, match="iterations"):
        FastGradientMPC(mpc.qp, -1.0, 1.0, -2)


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_cortex_m7_under_qemu_equals_the_host_and_the_python_binding(design, tmp_path):
    spec = MPCController(design, MPCSettings(horizon=10, iterations=15)).fast_gradient()
    estimates = example_estimates(steps=60, seed=4)
    write_sources(spec, tmp_path, target="cortex-m7", estimates=estimates)
    board = run_example(build_example(tmp_path, "cortex-m7"), "cortex-m7")
    host = run_example(build_example(tmp_path, "host"), "host")
    assert board["done"] and board["returncode"] == 0 and board["stack_used_bytes"] > 0
    assert np.array_equal(board["status"], host["status"]) and np.all(host["status"] == 0)
    np.testing.assert_array_equal(board["u"], host["u"])  # bit for bit
    np.testing.assert_array_equal(board["last_input"], host["last_input"])
    compiled = CompiledMPC(spec)
    np.testing.assert_array_equal([compiled.step(x)[1] for x in estimates], host["u"])
    with pytest.raises(ParameterError, match="target"):
        write_sources(spec, tmp_path, target="avr")


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed")
def test_builds_for_cortex_m7(design, tmp_path):
    write_sources(MPCController(design).fast_gradient(), tmp_path)
    obj = compile_c([tmp_path / "omnispin_mpc.c"], kind="executable",
                    flags=(*STRICT_CORTEX_M7_FLAGS, "-c"), libraries=(),
                    compiler="arm-none-eabi-gcc", name="omnispin_mpc.o")  # fmt: skip
    assert obj.stat().st_size > 0


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed")
def test_example_builds_for_cortex_m7_from_a_relative_folder(design, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the board's linker script given relative to here
    spec = MPCController(design, MPCSettings(horizon=6, iterations=5)).fast_gradient()
    write_sources(spec, "relative", target="cortex-m7", estimates=example_estimates(steps=5))
    assert build_example(Path("relative"), "cortex-m7").stat().st_size > 0


def test_cli_writes_builds_and_checks_the_c(tmp_path, capsys):
    argv = ["monospinner", "codegen", "--horizon", "6", "--iterations", "5", "--out",
            str(tmp_path), "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["horizon"], out["iterations"], out["target"]) == (6, 5, "host")
    assert out["check"]["max_difference"] < 1e-12 and out["check"]["statuses"] == {"ok": 2000}
    assert out["timing"]["median_us"] > 0
    assert (tmp_path / "omnispin_mpc_config.h").exists()
    estimator = out["estimator"]  # the constant-gain EKF's generated C, checked against CasADi
    assert estimator["kind"] == "ekf" and estimator["check"]["max_difference"] < 1e-12
    assert (tmp_path / "monospinner_extended_kalman_filter_params.h").exists()
    assert main(["monospinner", "codegen", "--horizon", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--horizon" in err and "Traceback" not in err


def test_exported_kalman_filter_names_its_parameters_and_equals_casadi(design, tmp_path):
    import casadi as ca
    from omnispin.toolbox.monospinner import KalmanFilter

    block = KalmanFilter(design)
    files = block.export_c(tmp_path)
    header = (tmp_path / "monospinner_kalman_filter_params.h").read_text()
    assert "/* K_f[0] */" in header and "/* M[143] */" in header
    library = compile_c([files[0]], kind="shared", flags=HOST_FLAGS, name="libkf.so")
    compiled = ca.external(block.block.function.name(), str(library))
    measurement = np.linspace(-0.1, 0.1, 10)
    ours = compiled(measurement, block.block.state0, block.block.params)
    theirs = block.block.function(measurement, block.block.state0, block.block.params)
    np.testing.assert_allclose(np.asarray(ours[0]), np.asarray(theirs[0]), rtol=0, atol=1e-15)


def test_null_arguments_give_a_status_and_a_hover_command(design):
    """The flight API's NULL guard, called through the compiled library itself."""
    mpc = MPCController(design, MPCSettings(horizon=6, iterations=5))
    compiled = CompiledMPC(mpc.fast_gradient())
    lib, estimate = compiled._lib, np.zeros(12)
    estimate[2] = -1.0
    assert compiled.step(estimate)[0] == "ok"
    u = np.full(1, np.nan)
    state, work = ctypes.byref(compiled._state), ctypes.byref(compiled._work)
    x = estimate.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    out = u.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    code = lib.omnispin_mpc_step(state, work, None, x, out)
    assert MPC_STATUS[code] == "invalid_argument"
    assert u[0] == pytest.approx(mpc.upper)  # the previous command; the warm start reset
    assert np.all(compiled.U == 0.0)
    u[0] = np.nan
    assert MPC_STATUS[lib.omnispin_mpc_step(None, work, x, x, out)] == "invalid_argument"
    assert u[0] == 0.0  # no state: the hover thrust
    assert MPC_STATUS[lib.omnispin_mpc_step(state, work, x, x, None)] == "invalid_argument"
