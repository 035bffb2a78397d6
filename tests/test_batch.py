"""The compiled batched step runner against CasADi's virtual machine."""

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.batch import BatchStep, NoiseGroup, flight_keys, normals


@pytest.fixture(scope="module")
def oscillator():
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 1)
    w = ca.SX.sym("w", 3)
    k = ca.SX.sym("k")
    x_next = ca.vertcat(x[0] + 0.01 * x[1], x[1] - 0.01 * p * x[0] + 1e-3 * w[0] + 1e-4 * w[2])
    step = ca.Function(
        "oscillator", [x, p, w, k], [x_next, ca.vertcat(w[1], k), ca.norm_2(x_next) < 1.5],
        {"cse": True, "live_variables": False},
    )
    groups = [NoiseGroup("fast", 1), NoiseGroup("slow", 2, 4, 3, 10, salt=0x5BD1E9955BD1E995)]
    return BatchStep(step, groups, "test_oscillator")


def test_compiled_equals_virtual_machine_and_splitting_is_seamless(oscillator):
    keys = flight_keys(3, np.arange(11))
    state = np.tile([1.0, 0.0], (11, 1))
    par = np.linspace(1, 2, 11)[:, None]
    whole = oscillator.run(state, par, keys, 100)
    reference = oscillator.run(state, par, keys, 100, backend="casadi")
    np.testing.assert_allclose(whole.records, reference.records, rtol=0, atol=1e-12)
    first = oscillator.run(state, par, keys, 40)
    rest = oscillator.run(first.state, par, keys, 60, tick0=40)
    np.testing.assert_array_equal(np.concatenate([first.records, rest.records]), whole.records)
    alone = oscillator.run(state, par, keys, 100, record_state=False)
    np.testing.assert_array_equal(alone.records, whole.records[:, :, 2:])
    # the tick counter reaches the step; a slow group holds its sample between draws
    np.testing.assert_array_equal(whole.records[:, 0, 3], np.arange(100))
    slow = whole.records[:, 0, 2]
    index = (np.arange(100) * 4 + 3) // 10
    for s in np.unique(index):
        assert np.all(slow[index == s] == slow[index == s][0])
        assert slow[index == s][0] == pytest.approx(normals(keys[:1], oscillator.noise[1], s)[0, 0])


def test_a_flight_stops_when_unhealthy_and_others_go_on(oscillator):
    keys = flight_keys(0, np.arange(2))
    state = np.array([[1.0, 0.0], [1.49, 1.0]])  # the second leaves the healthy ball
    run = oscillator.run(state, np.ones((2, 1)), keys, 50)
    assert run.alive.tolist() == [True, False]
    assert np.isnan(run.records[-1, 1, 2:]).all() and np.isfinite(run.records[-1, 0]).all()


def test_normals_are_standard_normal():
    keys = flight_keys(7, np.arange(20000))
    samples = normals(keys, NoiseGroup("g", 3), 5).ravel()
    assert abs(samples.mean()) < 0.02 and abs(samples.std() - 1.0) < 0.02


def test_structural_zeros_in_the_record_are_written():
    x = ca.SX.sym("x", 1)
    p = ca.SX.sym("p", 1)
    w = ca.SX.sym("w", 0)
    k = ca.SX.sym("k")
    y = ca.vertcat(x, ca.SX(1, 1), 2 * x)  # a structural zero between two entries
    step = ca.Function("sparse_record", [x, p, w, k], [x + p, y, ca.SX(1)])
    assert not step.sparsity_out(1).is_dense()
    run = BatchStep(step, [], "test_sparse_record").run(np.ones((2, 1)), np.ones((2, 1)),
                                                        flight_keys(0, np.arange(2)), 3,
                                                        record_state=False)  # fmt: skip
    np.testing.assert_array_equal(run.records[:, 0, :], [[1, 0, 2], [2, 0, 4], [3, 0, 6]])


def test_loading_a_fast_math_library_keeps_the_process_floating_point_environment(tmp_path):
    # a library linked with -ffast-math would switch the process to flush-to-zero on load
    import ctypes
    import subprocess
    import sys

    from omnispin.solvers.codegen import CFLAGS, LIBS, compile_c

    source = tmp_path / "scale.c"
    source.write_text("double scale(double x) { return 2.0 * x; }\n")
    library = compile_c([source], flags=CFLAGS, libraries=LIBS, cache_dir=tmp_path / "cache")
    ctypes.CDLL(str(library))
    # in a fresh process too: loading is what would change the state
    check = ("import ctypes, sys; ctypes.CDLL(sys.argv[1]); "
             "sys.exit(0 if 5e-324 * 1.0 > 0 else 1)")  # fmt: skip
    assert subprocess.run([sys.executable, "-c", check, str(library)]).returncode == 0
    assert 5e-324 * 1.0 > 0
