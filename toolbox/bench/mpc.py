"""Benchmark of the MPCs' generated C: the Omav NMPC against ipopt, the Monospinner MPC too.

``omnispin bench mpc`` (keys in ``docs/cli.md``):

1. a closed-loop flight of the figure-8 with the default mismatched plant and the nominal NMPC
   (generated C, default :class:`~omnispin.solvers.omav_nmpc.NMPCSettings`) at the 250 Hz
   control rate (``--quick``: 2 s, otherwise the 12 s period) records the solver's inputs of
   every control step: the state estimate and the reference over the horizon;
2. the generated C replays that sequence from a reset, warm-started call to call, every call
   timed inside C; the replay is repeated (deterministic: the same solutions) and each call's
   time is the minimum over the repeats, which removes preemption by other processes (the
   first replay alone is reported as ``raw_``); the CasADi real-time iteration replays it too,
   counting qrqp's iterations per call and checked against the C's commands;
3. ipopt (exact Hessian, tolerance 1e-8, warm-started at the previous solution) solves the same
   NLP at every 10th step of the sequence (every 25th with ``--quick``), timed around the call;
   the sequence of solves is replayed ``IPOPT_REPEATS`` times from a reset (the same
   warm-start chain, so the same solves) and each solve's time is the minimum over them, as
   the C's is; the first wrench command of both solvers is compared there;
4. the GP-NMPC's generated C replays the same sequence the same way: three torque GPs with 100
   k-medoid points fitted (GPy, one restart) to the flight's wrench commands and the known
   mismatch of :func:`omnispin.toolbox.bench.compensation.synthetic_mismatch` (a stand-in for
   a learned model of the same size);
5. the Monospinner: a throw that saturates the thrust (body rates 30 % above hover, 2 s, with
   the constant-gain EKF; ``--quick``: 0.5 s) is flown with the MPC's generated C
   (:meth:`~omnispin.toolbox.monospinner.MPCController.compiled`, default
   :class:`~omnispin.toolbox.monospinner.MPCSettings`) at 1 kHz, recording every estimate; the
   C replays them from a reset, timed inside C (minimum over the repeats), and OSQP (the
   Python loop's solver, one warm-started workspace per replay) solves the same QPs, timed
   around the call, each call's time also the minimum over as many replays.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from omnispin.solvers.monospinner_mpc import OSQPBoxSolver
from omnispin.solvers.monospinner_mpc_codegen import CompiledMPC
from omnispin.solvers.omav_nmpc import NMPCSolver, ipopt_solver, nmpc_problem, rti_solver
from omnispin.solvers.omav_nmpc_codegen import CompiledNMPC
from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
from omnispin.symbolic.omav import STATE
from omnispin.toolbox.bench.compensation import synthetic_mismatch
from omnispin.toolbox.learning import fit_mismatch_gp
from omnispin.toolbox.monospinner import (
    ConstantGainEKF,
    MonospinnerParams,
    MPCController,
    SimulationConfig,
    design_controller,
    hover_state,
)
from omnispin.toolbox.monospinner import simulate as simulate_monospinner
from omnispin.toolbox.omav.control import Estimate
from omnispin.toolbox.omav.mpc import NMPCController, estimate_state
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import simulate
from omnispin.toolbox.omav.trajectories import trajectory

__all__ = ["IPOPT_REPEATS", "TARGET_MEDIAN_MS", "bench_mpc"]

#: Issue target on the median real-time-iteration step.
TARGET_MEDIAN_MS = 2.0

#: Replays of ipopt's solves (fewer than the C's: a full replay takes about 20 s).
IPOPT_REPEATS = 3


def bench_mpc(quick: bool = False) -> dict[str, Any]:
    """Time the generated C RTI step and ipopt on the recorded figure-8 sequence."""
    params = OmavParams.reference()
    eight = trajectory("figure8")
    start = time.perf_counter()
    controller = NMPCController(params, eight, backend="c")
    build_s = time.perf_counter() - start
    duration = 2.0 if quick else eight.duration_s
    log = simulate(params, eight, plant="default", controller=controller, duration_s=duration)
    problem = controller.problem
    settings = problem.settings
    x0s, refs = [], []
    previous = None
    for t, estimate in zip(log.t, log.estimate, strict=True):
        x0 = estimate_state(Estimate.from_vector(estimate), previous)
        previous = x0[STATE["q"]]
        x0s.append(x0)
        refs.append(controller.references(float(t)))
    x0s, refs = np.array(x0s), np.array(refs)

    repeats = 3 if quick else 5
    compiled = CompiledNMPC(problem, controller.solver.library_path)
    per_call, raw, wrenches, statuses = _replay(compiled, x0s, refs, repeats)

    # The same replay through the CasADi RTI from a reset: qrqp's iterations per call (the C
    # does not count them) and the check that the C replays the Python solver.
    python = NMPCSolver(problem, rti_solver(problem))
    python_steps = [python.solve(x0, ref) for x0, ref in zip(x0s, refs, strict=True)]
    qp_iterations = np.array([step.iterations for step in python_steps])
    python_gap = float(np.max(np.abs(np.array([step.wrench for step in python_steps]) - wrenches)))

    every = 25 if quick else 10
    ipopt = NMPCSolver(problem, ipopt_solver(problem, tolerance=1e-8))
    ipopt_runs, solutions = [], []
    for _ in range(IPOPT_REPEATS):  # the same solves each time; the first replay's are kept
        ipopt.reset()
        times = []
        for k in range(0, len(x0s), every):
            start = time.perf_counter()
            solution = ipopt.solve(x0s[k], refs[k])
            times.append(time.perf_counter() - start)
            if not ipopt_runs:
                solutions.append(solution)
        ipopt_runs.append(times)
    ipopt_times = np.min(np.array(ipopt_runs), axis=0)
    successes = sum(int(solution.success) for solution in solutions)
    gaps = [float(np.max(np.abs(solution.wrench - wrenches[k])))
            for solution, k in zip(solutions, range(0, len(x0s), every), strict=True)]
    median_ms = float(np.median(per_call) * 1e3)

    noise = 0.02 * np.random.default_rng(0).normal(size=log.wrench_cmd.shape)
    model = fit_mismatch_gp(log.wrench_cmd, synthetic_mismatch(log.wrench_cmd) + noise,
                            n_points=100, restarts=1, seed=0)  # fmt: skip
    start = time.perf_counter()
    gp_compiled = CompiledNMPC(nmpc_problem(params, settings, model))
    gp_build_s = time.perf_counter() - start
    gp_per_call, _, _, gp_statuses = _replay(gp_compiled, x0s, refs, repeats)
    return {
        "benchmark": "mpc",
        "horizon_steps": settings.horizon_steps,
        "nodes": settings.horizon_steps + 1,
        "step_s": settings.step_s,
        "horizon_s": settings.horizon_s,
        "variables": problem.n_variables,
        "constraints": int(problem.lbg.size),
        "calls": int(len(x0s)),
        "repeats": repeats,
        "rti_c_median_ms": median_ms,
        "rti_c_p99_ms": float(np.percentile(per_call, 99) * 1e3),
        "rti_c_max_ms": float(np.max(per_call) * 1e3),
        "raw_rti_c_median_ms": float(np.median(raw) * 1e3),
        "raw_rti_c_max_ms": float(np.max(raw) * 1e3),
        "rti_status_ok": int(np.sum(statuses == 0)),
        "qp_iterations_median": float(np.median(qp_iterations)),
        "qp_iterations_max": int(np.max(qp_iterations)),
        "qp_max_iter": settings.qp_max_iter,
        "python_rti_max_difference": python_gap,
        "replay_max_difference": float(np.max(np.abs(wrenches - log.wrench_des))),
        "ipopt_calls": int(ipopt_times.size),
        "ipopt_repeats": IPOPT_REPEATS,
        "raw_ipopt_median_ms": float(np.median(ipopt_runs[0]) * 1e3),
        "ipopt_successes": successes,
        "ipopt_median_ms": float(np.median(ipopt_times) * 1e3),
        "ipopt_max_ms": float(np.max(ipopt_times) * 1e3),
        "speedup_median": float(np.median(ipopt_times) * 1e3 / median_ms),
        "rti_ipopt_wrench_gap_median": float(np.median(gaps)),
        "rti_ipopt_wrench_gap_max": float(np.max(gaps)),
        "gp_rti_c_median_ms": float(np.median(gp_per_call) * 1e3),
        "gp_rti_c_p99_ms": float(np.percentile(gp_per_call, 99) * 1e3),
        "gp_rti_c_max_ms": float(np.max(gp_per_call) * 1e3),
        "gp_rti_status_ok": int(np.sum(gp_statuses == 0)),
        "gp_points": int(model.n_points),
        "gp_variables": gp_compiled.problem.n_variables,
        "build_and_compile_s": build_s,
        "gp_build_and_compile_s": gp_build_s,
        "duration_s": duration,
        "target_median_ms": TARGET_MEDIAN_MS,
        "meets_target": bool(median_ms <= TARGET_MEDIAN_MS),
        "monospinner": _monospinner(quick, repeats),
    }


def _monospinner(quick: bool, repeats: int) -> dict[str, Any]:
    """Step 5 of the module docstring: the Monospinner MPC's C and OSQP on a throw's QPs."""
    vehicle = MonospinnerParams.reference()
    design = design_controller(vehicle)
    mpc = MPCController(design)
    controller = mpc.compiled()
    x0 = hover_state(design)
    x0[INERTIAL_BLOCKS["omega"]] *= 1.3
    config = SimulationConfig(duration_s=0.5 if quick else 2.0, seed=0, record_every_s=design.dt)
    flight = simulate_monospinner(vehicle, design, controller=controller, config=config, x0=x0,
                                  estimator=ConstantGainEKF(design, vehicle))  # fmt: skip
    estimates = flight.estimate[1:, 0]
    compiled = CompiledMPC(mpc.fast_gradient(), controller.solver.library_path)
    runs = []
    for _ in range(repeats):
        compiled.reset()
        seconds, u, status = compiled.time_sequence(estimates)
        runs.append(seconds)
    per_call = np.min(np.array(runs), axis=0)
    # OSQP timed as the C is: each call the minimum over the replays, each replay from a new
    # workspace (the same warm-start chain, so the same solves)
    osqp_runs = []
    for _ in range(repeats):
        osqp = OSQPBoxSolver(mpc.qp, mpc.lower, mpc.upper, mpc.settings.tolerance)
        osqp_times, osqp_u, U = [], [], None
        for x in estimates:
            start = time.perf_counter()
            U = osqp(x, U)
            osqp_times.append(time.perf_counter() - start)
            osqp_u.append(float(U[0]))
        osqp_runs.append(osqp_times)
    osqp_per_call = np.min(np.array(osqp_runs), axis=0)
    gaps = np.abs(np.array(osqp_u) - np.asarray(u, dtype=float).ravel())
    upper = np.isclose(u, mpc.upper)
    return {
        "horizon": mpc.settings.horizon,
        "block": mpc.settings.block,
        "iterations": mpc.settings.iterations,
        "calls": int(estimates.shape[0]),
        "c_median_us": float(np.median(per_call) * 1e6),
        "c_max_us": float(np.max(per_call) * 1e6),
        "c_status_ok": int(np.sum(status == 0)),
        "c_at_upper_bound": int(np.sum(upper)),
        "osqp_median_us": float(np.median(osqp_per_call) * 1e6),
        "osqp_max_us": float(np.max(osqp_per_call) * 1e6),
        "speedup_median": float(np.median(osqp_per_call) / np.median(per_call)),
        "c_osqp_command_gap_median": float(np.median(gaps)),
        "c_osqp_command_gap_max": float(np.max(gaps)),
        "flight_alive": bool(flight.alive[0]),
    }


def _replay(
    compiled: CompiledNMPC, x0s: np.ndarray, refs: np.ndarray, repeats: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-call minimum and first-run seconds, and the commands and statuses, of the replays."""
    runs, wrenches, statuses = [], None, None
    for _ in range(repeats):
        compiled.reset()
        seconds, wrenches, statuses = compiled.time_sequence(x0s, refs)
        runs.append(seconds)
    return np.min(np.array(runs), axis=0), runs[0], wrenches, statuses
