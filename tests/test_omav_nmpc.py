"""The Omav NMPC: RTI against ipopt, generated C against CasADi, bounds, the GP term, the block."""

import ctypes
import json
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.codegen import CORTEX_M7_FLAGS, STRICT_CORTEX_M7_FLAGS, compile_c
from omnispin.solvers.omav_nmpc import (
    QRQP_OPTIONS,
    NMPCSettings,
    NMPCSolver,
    default_wrench_bounds,
    ipopt_solver,
    nmpc_problem,
    rti_solver,
)
from omnispin.solvers.omav_nmpc_codegen import NMPC_STATUS, CompiledNMPC, write_sources
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.omav import STATE
from omnispin.symbolic.omav_loop import REFERENCE
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.omav import (
    NMPCController,
    OmavParams,
    simulate,
    tracking_errors,
    trajectory,
)
from omnispin.toolbox.omav.control import matrix_to_quaternion
from scipy.spatial.transform import Rotation

SMALL = NMPCSettings(horizon_steps=6, step_s=0.05)


@pytest.fixture(scope="module")
def problem(omav):
    return nmpc_problem(omav, SMALL)


@pytest.fixture(scope="module")
def compiled(problem):
    return CompiledNMPC(problem)


def _references(settings, t=2.0):
    eight = trajectory("figure8")
    return np.array([eight.sample(t + k * settings.step_s).vector()
                     for k in range(settings.horizon_steps + 1)])


def _off_reference(refs, rotation_deg=(4.0, -3.0, 2.0)):
    """A state 10 cm, 0.2 m/s, a few degrees and 0.3 rad/s off the first reference sample."""
    ref = REFERENCE.split(refs[0])
    rot = ref["R"].reshape(3, 3, order="F") @ Rotation.from_euler(
        "xyz", rotation_deg, degrees=True).as_matrix()
    return STATE.pack(p=ref["p"] + [0.1, -0.05, 0.08], v=ref["v"] + [0.2, 0.0, -0.1],
                      q=matrix_to_quaternion(rot), omega=[0.3, -0.2, 0.1])


def test_settings_are_validated():
    with pytest.raises(ParameterError, match="horizon_steps"):
        NMPCSettings(horizon_steps=0)
    with pytest.raises(ParameterError, match="step_s"):
        NMPCSettings(step_s=-0.1)
    with pytest.raises(ParameterError, match="attitude_weight"):
        NMPCSettings(attitude_weight=(1.0, -1.0, 1.0))
    with pytest.raises(ParameterError, match="wrench_min"):
        NMPCSettings(wrench_min=(0.0,) * 6)
    with pytest.raises(ParameterError, match="qp_max_iter"):
        NMPCSettings(qp_max_iter=0)
    with pytest.raises(ParameterError, match="expand_gp"):
        NMPCSettings(expand_gp="no")
    with pytest.raises(ParameterError, match="wrench_max"):
        NMPCSettings(wrench_min=(0.0,) * 6, wrench_max=(1.0, 1.0, 1.0, 1.0, 1.0, -1.0))


def test_rti_converges_to_ipopt(problem):
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    reference = NMPCSolver(problem, ipopt_solver(problem)).solve(x0, refs)
    assert reference.success
    rti = NMPCSolver(problem, rti_solver(problem))
    gaps = []
    for _ in range(12):
        gaps.append(np.max(np.abs(rti.solve(x0, refs).w - reference.w)))
    assert gaps[0] > 1e-3  # the first step is far from the solution
    assert gaps[-1] < 1e-7
    assert gaps[6] < 1e-2 * gaps[0]


def test_rti_step_is_the_step_of_casadis_sqpmethod(problem):
    """The explicit Gauss-Newton step against CasADi's own SQP, one iteration, the same QP."""
    sqp = ca.nlpsol("sqp", "sqpmethod", problem.nlp, {
        "max_iter": 1, "max_iter_ls": 0, "hess_lag": problem.hessian, "qpsol": "qrqp",
        "qpsol_options": QRQP_OPTIONS, "print_header": False, "print_iteration": False,
        "print_status": False, "print_time": False, "error_on_fail": False,
        "calc_lam_p": False, "tol_pr": 1e-10, "tol_du": 1e-10,
    })  # fmt: skip
    rti = rti_solver(problem)
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    p = problem.parameter_vector(x0, refs)
    w, lam_x, lam_g = problem.initial_guess(x0, refs), np.zeros(problem.n_variables), np.zeros(
        problem.lbg.size)
    for _ in range(4):
        out = sqp(x0=w, p=p, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg,
                  lam_x0=lam_x, lam_g0=lam_g)  # fmt: skip
        step = rti.step(w, p, lam_x, lam_g)
        assert step.success
        for mine, theirs in ((step.w, out["x"]), (step.lam_x, out["lam_x"]),
                             (step.lam_g, out["lam_g"])):  # fmt: skip
            np.testing.assert_allclose(mine, np.asarray(theirs).ravel(), rtol=0, atol=1e-9)
        w, lam_x, lam_g = step.w, step.lam_x, step.lam_g


def test_unsolved_qp_is_reported_and_discarded(omav):
    """A QP stopped at qp_max_iter: status qp_failure, the start's W0, the next call cold-starts
    with the unfinished QP's multipliers (C, Python)."""
    refs = _references(SMALL)
    x0 = _off_reference(refs, (20.0, -15.0, 10.0))
    capped = nmpc_problem(omav, NMPCSettings(horizon_steps=6, step_s=0.05, qp_max_iter=2))
    start = capped.initial_guess(x0, refs)
    p = capped.parameter_vector(x0, refs)
    zeros_x, zeros_g = np.zeros(capped.n_variables), np.zeros(capped.lbg.size)
    solved = rti_solver(nmpc_problem(omav, SMALL)).step(start, p, zeros_x, zeros_g)
    assert solved.success and solved.iterations > 2  # the cap is what fails it
    unfinished = rti_solver(capped).step(start, p, zeros_x, zeros_g)
    assert not unfinished.success and np.abs(unfinished.lam_g).max() > 0.0
    python = NMPCSolver(capped, rti_solver(capped))
    compiled = CompiledNMPC(capped)
    compiled.set_warm_start(start, zeros_x, zeros_g)
    solution = python.solve(x0, refs)
    status, wrench = compiled.solve(x0, refs)
    assert solution.status == status == "qp_failure" and not solution.success
    assert solution.iterations == 2  # stopped at the cap
    expected = np.clip(capped.wrench(start), capped.wrench_min, capped.wrench_max)
    np.testing.assert_allclose(solution.wrench, expected, rtol=0, atol=0)
    np.testing.assert_allclose(wrench, expected, rtol=0, atol=1e-12)
    assert python.w is None and not compiled.warm  # the iterate cold-starts
    for carried in (python, compiled):
        np.testing.assert_allclose(carried.lam_x, unfinished.lam_x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(carried.lam_g, unfinished.lam_g, rtol=0, atol=1e-9)


def test_carried_multipliers_let_a_capped_qp_finish_over_calls(omav):
    """One qrqp iteration per call from a state far off: the active-set search goes on across
    calls until a QP is solved, in Python and C alike; a cold start at every call never gets
    there."""
    refs = _references(SMALL)
    x0 = _off_reference(refs, (20.0, -15.0, 10.0))
    capped = nmpc_problem(omav, NMPCSettings(horizon_steps=6, step_s=0.05, qp_max_iter=1))
    python, compiled = NMPCSolver(capped, rti_solver(capped)), CompiledNMPC(capped)
    statuses, compiled_statuses, fresh = [], [], []
    always_cold = NMPCSolver(capped, rti_solver(capped))
    for _ in range(8):
        solution = python.solve(x0, refs)
        statuses.append(solution.status)
        status, wrench = compiled.solve(x0, refs)
        compiled_statuses.append(status)
        np.testing.assert_allclose(wrench, solution.wrench, rtol=0, atol=1e-9)
        always_cold.reset()
        fresh.append(always_cold.solve(x0, refs).status)
    assert statuses == compiled_statuses
    assert statuses[0] == "qp_failure" and "ok" in statuses
    assert set(fresh) == {"qp_failure"}


def _constant_gp(torque):
    """A GP whose data equal its prior mean: the posterior mean is ``torque`` everywhere."""
    X = np.random.default_rng(0).normal(size=(20, 6))
    return GPModel.from_data(X, np.tile(torque, (20, 1)), output_index=[3, 4, 5],
                             lengthscale=np.ones((3, 6)), signal_variance=[0.1] * 3,
                             noise_variance=[1e-4] * 3, mean=torque)


def test_generated_c_equals_casadi(problem, compiled):
    _same_steps(problem, compiled)


def test_generated_c_equals_casadi_with_the_gp_term(omav):
    problem = nmpc_problem(omav, SMALL, gp_model=_constant_gp(np.array([0.2, -0.1, 0.3])))
    _same_steps(problem, CompiledNMPC(problem))


def _same_steps(problem, compiled):
    rti = NMPCSolver(problem, rti_solver(problem))
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    compiled.reset()  # both cold-start: the C through the generated omav_nmpc_cold_start
    for k in range(5):
        refs = _references(SMALL, 2.0 + 0.004 * k)
        solution = rti.solve(x0, refs)
        status, wrench = compiled.solve(x0, refs)
        assert status == "ok"
        np.testing.assert_allclose(compiled.w, solution.w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(wrench, solution.wrench, rtol=0, atol=1e-9)
        x0 = problem.states(solution.w)[1]


def test_bounds_never_violated(omav):
    low, high = default_wrench_bounds(omav)
    low[3:], high[3:] = -0.3, 0.3  # torques tight enough to be active
    settings = NMPCSettings(horizon_steps=6, step_s=0.05, wrench_min=tuple(low),
                            wrench_max=tuple(high))
    prob = nmpc_problem(omav, settings)
    refs = _references(settings)
    solvers = [NMPCSolver(prob, rti_solver(prob)), NMPCSolver(prob, ipopt_solver(prob))]
    compiled = CompiledNMPC(prob)
    active = 0
    for angles in ((20.0, -15.0, 10.0), (-25.0, 5.0, -20.0), (0.0, 30.0, 0.0)):
        x0 = _off_reference(refs, angles)
        for solver in solvers:
            solver.reset()
            for _ in range(3):
                w = solver.solve(x0, refs).w
                wrenches = np.array([prob.wrench(w, k) for k in range(settings.horizon_steps)])
                assert np.all(wrenches >= low - 1e-9) and np.all(wrenches <= high + 1e-9)
                active += int(np.any(np.isclose(np.abs(wrenches[:, 3:]), 0.3, atol=1e-6)))
        compiled.reset()
        for _ in range(3):
            status, wrench = compiled.solve(x0, refs)
            assert status == "ok"
            assert np.all(wrench >= low) and np.all(wrench <= high)
    assert active > 0  # the torque box was reached, so the check can fail


def test_nonfinite_input_gives_a_finite_command(problem, compiled):
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    compiled.reset()
    compiled.solve(x0, refs)
    bad = x0.copy()
    bad[0] = np.nan
    status, wrench = compiled.solve(bad, refs)
    assert status == "nonfinite_input"
    assert np.all(np.isfinite(wrench))
    assert np.all(wrench >= problem.wrench_min) and np.all(wrench <= problem.wrench_max)
    assert not compiled.warm
    refs_bad = refs.copy()
    refs_bad[3, REFERENCE["v"].start] = np.inf
    assert compiled.solve(x0, refs_bad)[0] == "nonfinite_input"


def test_python_rti_fails_as_the_c_does_on_nonfinite_input(problem, compiled):
    """Good, NaN state, infinite reference, good again: same statuses, same commands."""
    python = NMPCSolver(problem, rti_solver(problem))
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    nan_state = x0.copy()
    nan_state[0] = np.nan
    inf_refs = refs.copy()
    inf_refs[3, REFERENCE["v"].start] = np.inf
    compiled.reset()
    statuses = []
    for state, references in ((nan_state, refs), (x0, refs), (nan_state, refs),
                              (x0, inf_refs), (x0, refs), (x0, refs)):  # fmt: skip
        solution = python.solve(state, references)
        status, wrench = compiled.solve(state, references)
        statuses.append(solution.status)
        assert solution.status == status
        np.testing.assert_allclose(solution.wrench, wrench, rtol=0, atol=1e-9)
        assert np.all((wrench >= problem.wrench_min) & (wrench <= problem.wrench_max))
    # before any command the fallback is the hover wrench; after a failure the warm start is
    # dropped and the next good call cold-starts
    assert statuses == ["nonfinite_input", "ok", "nonfinite_input", "nonfinite_input", "ok",
                        "ok"]  # fmt: skip
    np.testing.assert_allclose(NMPCSolver(problem, rti_solver(problem)).solve(
        nan_state, refs).wrench, problem.hover_wrench)  # fmt: skip


def test_null_arguments_give_a_status_and_a_finite_command(problem, compiled):
    """The flight API's NULL guard, called through the compiled library itself."""
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    compiled.reset()
    status, previous = compiled.solve(x0, refs)
    assert status == "ok"
    p = problem.parameter_vector(x0, refs)
    x_hat = np.ascontiguousarray(p[: STATE.size])
    lib, double_p = compiled._lib, ctypes.POINTER(ctypes.c_double)
    state, work = ctypes.byref(compiled._state), ctypes.byref(compiled._work)
    wrench = np.full(6, np.nan)
    out = wrench.ctypes.data_as(double_p)
    code = lib.omnispin_nmpc_solve(state, work, x_hat.ctypes.data_as(double_p), None, out)
    assert NMPC_STATUS[code] == "invalid_argument"
    np.testing.assert_array_equal(wrench, previous)  # the previous command; warm start reset
    assert not compiled.warm
    wrench[:] = np.nan
    code = lib.omnispin_nmpc_solve(None, work, x_hat.ctypes.data_as(double_p), None, out)
    assert NMPC_STATUS[code] == "invalid_argument"
    assert np.all(np.isfinite(wrench))  # no state: the hover wrench
    assert np.all(wrench >= problem.wrench_min) and np.all(wrench <= problem.wrench_max)
    assert NMPC_STATUS[lib.omnispin_nmpc_solve(state, work, None, None, None)] == "invalid_argument"


def test_gp_term_is_the_learned_wrench_in_the_prediction(omav):
    torque = np.array([0.2, -0.1, 0.3])
    model = _constant_gp(torque)
    nominal = nmpc_problem(omav, SMALL)
    learned = nmpc_problem(omav, SMALL, gp_model=model)
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    wrench = np.array([1.0, -2.0, 40.0, 0.1, 0.0, -0.2])
    np.testing.assert_allclose(
        np.asarray(learned.interval(x0, wrench)).ravel(),
        np.asarray(nominal.interval(x0, wrench + np.r_[0.0, 0.0, 0.0, torque])).ravel(),
        rtol=0, atol=1e-12,
    )
    # The GP-NMPC commands the torque that, with the learned offset, gives the nominal's.
    w_nom = NMPCSolver(nominal, ipopt_solver(nominal)).solve(x0, refs).wrench
    w_gp = NMPCSolver(learned, ipopt_solver(learned)).solve(x0, refs).wrench
    np.testing.assert_allclose(w_gp[3:] + torque, w_nom[3:], atol=1e-6)


def test_cold_start_is_the_clipped_feedforward_and_the_gp_mean(omav):
    model = _constant_gp(np.array([0.2, -0.1, 0.3]))
    problem = nmpc_problem(omav, SMALL, gp_model=model)
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    w = problem.initial_guess(x0, refs)
    for k in range(SMALL.horizon_steps):
        wrench = np.clip(np.asarray(problem.feedforward(refs[k])).ravel(), problem.wrench_min,
                         problem.wrench_max)  # fmt: skip
        np.testing.assert_allclose(problem.wrench(w, k), wrench, rtol=0, atol=1e-12)
        np.testing.assert_allclose(w[problem.variables[f"m{k}"]],
                                   model.predict(wrench)[0].ravel(), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(problem.states(w), np.tile(x0, (SMALL.horizon_steps + 1, 1)))


def test_write_sources_builds_a_self_contained_package(problem, tmp_path):
    names = {path.name for path in write_sources(problem, tmp_path)}
    assert {"omav_nmpc_rti.c", "omnispin_nmpc.c", "omnispin_nmpc_config.h"} <= names
    text = (tmp_path / "omav_nmpc_rti.c").read_text() + (tmp_path / "omnispin_nmpc.c").read_text()
    assert "malloc" not in text


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed")
def test_builds_for_cortex_m7(problem, tmp_path):
    """CasADi's solver with the flight flags, the hand-written wrapper with the strict ones."""
    write_sources(problem, tmp_path)
    for name, flags in (("omav_nmpc_rti.c", CORTEX_M7_FLAGS),
                        ("omnispin_nmpc.c", STRICT_CORTEX_M7_FLAGS)):
        obj = compile_c([tmp_path / name], kind="executable", flags=(*flags, "-c"),
                        libraries=(), compiler="arm-none-eabi-gcc", name=name[:-2] + ".o")
        assert obj.stat().st_size > 0


def test_controller_block_tracks_and_restarts_its_clock(omav):
    eight = trajectory("figure8")
    nmpc = NMPCController(omav, eight, SMALL, backend="casadi", solve_every=2)
    log = simulate(omav, eight, controller=nmpc, duration_s=0.2)
    assert nmpc.steps == log.t.size
    assert len(nmpc.solve_times) == (log.t.size + 1) // 2
    np.testing.assert_array_equal(log.wrench_des[1], log.wrench_des[0])  # held
    assert max(tracking_errors(log)["attitude_rms_deg"]) < 0.5
    simulate(omav, eight, controller=nmpc, duration_s=0.1)
    assert nmpc.steps == 25  # reset at the flight's start
    with pytest.raises(ParameterError, match="backend"):
        NMPCController(omav, eight, SMALL, backend="acados")


@pytest.mark.slow
def test_figure8_comparison_gp_nmpc_beats_nominal_nmpc(omav):
    from omnispin.toolbox.omav.nmpc_comparison import figure8_comparison

    result = figure8_comparison(omav, quick=True)
    assert set(result) == {"solve_median_ms", "solve_max_ms", "nominal_attitude_rms_deg",
                           "gp_attitude_rms_deg", "pid_attitude_rms_deg",
                           "gp_pid_attitude_rms_deg"}
    assert all(len(result[key]) == 3 for key in result if key.endswith("_deg"))
    assert np.all(np.array(result["gp_attitude_rms_deg"])
                  < np.array(result["nominal_attitude_rms_deg"]))


@pytest.mark.slow
def test_bench_mpc_replays_the_flight_exactly():
    from omnispin.toolbox.bench.mpc import bench_mpc

    result = bench_mpc(quick=True)
    assert result["replay_max_difference"] == 0.0  # the replay is the flight's solver
    assert result["python_rti_max_difference"] < 1e-9  # the C replays the CasADi RTI
    assert 1 <= result["qp_iterations_median"] <= result["qp_iterations_max"] < result[
        "qp_max_iter"]
    assert result["rti_status_ok"] == result["calls"] == result["gp_rti_status_ok"]
    assert result["ipopt_successes"] == result["ipopt_calls"]
    assert result["ipopt_median_ms"] <= result["raw_ipopt_median_ms"]  # the minimum over replays
    assert result["nodes"] == result["horizon_steps"] + 1
    for key in ("rti_c_median_ms", "rti_c_max_ms", "ipopt_median_ms", "gp_rti_c_median_ms"):
        assert np.isfinite(result[key]) and result[key] > 0.0
    mono = result["monospinner"]
    assert mono["c_status_ok"] == mono["calls"] == 500 and mono["flight_alive"]
    assert mono["c_at_upper_bound"] > 0  # the throw saturates the thrust
    assert mono["c_osqp_command_gap_max"] < 1e-4  # both solve the same QPs


def test_cli_host_build_equals_the_casadi_rti(tmp_path, capsys):
    """``omav nmpc-codegen``: the C replays the CasADi RTI's own-model flight exactly."""
    code = main(["omav", "nmpc-codegen", "--horizon", "6", "--step", "0.05", "--steps", "12",
                 "--run", "--json", "--out", str(tmp_path)])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["check"]["max_difference"] <= 1e-12 and out["check"]["same_status"]
    assert out["check"]["statuses"] == {"ok": 12}
    assert out["run"]["done"] and out["run"]["steps"] == 12 and out["run"]["returncode"] == 0
    assert out["run"]["workspace_bytes"] > 8 * (out["variables"] + out["constraints"])


@pytest.mark.parametrize("arrays", [[], ["--gp-arrays"]])
def test_cli_gp_model_file_gives_the_gp_nmpc(tmp_path, capsys, arrays):
    path = _constant_gp(np.array([0.2, -0.1, 0.3])).save(tmp_path / "model.npz")
    code = main(["omav", "nmpc-codegen", "--horizon", "6", "--step", "0.05", "--steps", "8",
                 "--model", str(path), *arrays, "--json", "--out", str(tmp_path / "c")])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["model"]["n_points"] == 20 and out["expand_gp"] == (not arrays)
    assert out["variables"] == nmpc_problem(OmavParams.reference(), SMALL).n_variables + 6 * 3
    assert out["check"]["max_difference"] <= 1e-12 and out["check"]["statuses"] == {"ok": 8}


def test_gp_kept_on_its_arrays_takes_the_expanded_gps_steps(omav):
    """expand_gp changes how the GP is written, not what the RTI computes."""
    rng = np.random.default_rng(3)
    X = rng.normal(size=(15, 6)) * [1, 1, 5, 0.3, 0.3, 0.3] + [0, 0, 44, 0, 0, 0]
    model = GPModel.from_data(X, 0.1 * rng.normal(size=(15, 3)), output_index=[3, 4, 5],
                              lengthscale=np.full((3, 6), 3.0), signal_variance=[0.05] * 3,
                              noise_variance=[1e-3] * 3, mean=[0.0] * 3)  # fmt: skip
    refs = _references(SMALL)
    x0 = _off_reference(refs)
    solvers = [NMPCSolver(prob, rti_solver(prob)) for prob in (
        nmpc_problem(omav, SMALL, model),
        nmpc_problem(omav, NMPCSettings(horizon_steps=6, step_s=0.05, expand_gp=False), model))]
    for _ in range(3):
        expanded, arrays = (solver.solve(x0, refs) for solver in solvers)
        assert expanded.status == arrays.status == "ok"
        np.testing.assert_allclose(arrays.w, expanded.w, rtol=0, atol=1e-9)


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_cli_cortex_m7_under_qemu_equals_the_host(tmp_path, capsys):
    code = main(["omav", "nmpc-codegen", "--horizon", "6", "--step", "0.05", "--steps", "12",
                 "--target", "cortex-m7", "--run", "--json", "--out", str(tmp_path)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["run"]["host_comparison"] == {"steps": 12, "max_difference": 0.0,
                                             "same_status": True, "match": True}
    assert out["build"]["flash_bytes"] > 0 and out["run"]["stack_used_bytes"] > 0


@pytest.mark.parametrize("option, value, constraint", [
    ("--steps", "0", "--steps: must be an integer >= 1"),
    ("--horizon", "0", "--horizon: must be within 1-100"),
    ("--step", "-0.1", "--step: must be"),
    ("--qp-max-iter", "0", "--qp-max-iter: must be within 1-100000"),
    ("--model", "no-such-model.npz", "no-such-model.npz: file not found"),
])  # fmt: skip
def test_cli_rejects_bad_settings_naming_the_option(tmp_path, option, value, constraint):
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "nmpc-codegen", option,
         value, "--out", str(tmp_path)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and constraint in lines[0]


def test_the_controller_takes_the_estimate_as_an_object_or_its_vector(omav):
    from omnispin.toolbox.omav.control import Estimate
    from omnispin.toolbox.params import ParameterError

    estimate = Estimate.from_vector(np.r_[0.01, 0.0, -0.02, np.zeros(3), np.eye(3).ravel(),
                                          0.0, 0.1, 0.0])  # fmt: skip
    pitch = trajectory("pitch")
    as_object = NMPCController(omav, pitch, SMALL, backend="casadi")(None, estimate, 0.004)
    as_vector = NMPCController(omav, pitch, SMALL, backend="casadi")(None, estimate.vector(),
                                                                      0.004)  # fmt: skip
    np.testing.assert_array_equal(as_object, as_vector)
    with pytest.raises(ParameterError, match=r"^estimate: must be an Estimate or its 18"):
        NMPCController(omav, pitch, SMALL, backend="casadi")(None, np.zeros(17), 0.004)
