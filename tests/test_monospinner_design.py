import numpy as np
import pytest
import scipy.linalg as sl
from hypothesis import example, given, settings
from hypothesis import strategies as st
from omnispin.solvers.hover import (
    classify_roots,
    multistart_function,
    solve_hover,
    starting_points,
)
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.control import design_controller, extended_system
from omnispin.toolbox.monospinner.design import (
    SATURATION_GRID,
    STATUS_NO_HOVER,
    STATUS_OK,
    evaluate_design,
    evaluate_saturation_batch,
)
from omnispin.toolbox.monospinner.mass_model import (
    THESIS_CHOSEN_POSITION,
    MassModel,
    design_vehicle,
    mass_properties,
)
from omnispin.toolbox.params import ParameterError
from scipy.stats import norm


def test_mass_model_closed_form_for_symmetric_layout():
    # electronics on the hub: rods hub-motor and hub-battery, no third rod
    model = MassModel()
    L, lam = model.arm_length, model.rod_density
    mass, centre, inertia = mass_properties(np.array([-L, 0.0]), model)
    expected_mass = model.battery_mass + model.electronics_mass + model.motor_mass + 2 * lam * L
    assert mass[0] == pytest.approx(expected_mass)
    # centre of mass by hand
    hub, bat = np.array([-L, 0.0]), model.battery
    moment = (
        model.battery_mass * bat
        + model.electronics_mass * hub
        + lam * L * (hub / 2)
        + lam * L * (hub + bat) / 2
    )
    assert np.allclose(centre[0], moment / expected_mass)
    # planar body: perpendicular-axis theorem, no out-of-plane products
    assert inertia[0, 2, 2] == pytest.approx(inertia[0, 0, 0] + inertia[0, 1, 1])
    assert inertia[0, 0, 2] == 0.0 and inertia[0, 1, 2] == 0.0


def test_mass_model_parallel_axis_against_sampled_rods():
    # a rod sampled as many point masses gives the same inertia as the thin-rod formula
    model = MassModel(battery_mass=1e-9, electronics_mass=1e-9, motor_mass=1e-9)
    e = np.array([-0.35, -0.05])
    _, centre, inertia = mass_properties(e, model)
    hub, bat = model.hub, model.battery
    pts, ms = [], []
    for a, b in ((hub, np.zeros(2)), (hub, bat), (hub, e)):
        n = 4000
        t = (np.arange(n) + 0.5) / n
        pts.append(a + t[:, None] * (b - a))
        ms.append(np.full(n, model.rod_density * np.linalg.norm(b - a) / n))
    pts, ms = np.vstack(pts), np.concatenate(ms)
    c = (ms[:, None] * pts).sum(0) / ms.sum()
    r = pts - c
    I_xx, I_yy, I_xy = (
        (ms * r[:, 1] ** 2).sum(),
        (ms * r[:, 0] ** 2).sum(),
        -(ms * r[:, 0] * r[:, 1]).sum(),
    )
    assert np.allclose(centre[0], c, atol=1e-6)
    assert np.allclose(
        [inertia[0, 0, 0], inertia[0, 1, 1], inertia[0, 0, 1]], [I_xx, I_yy, I_xy], rtol=1e-4
    )


def test_thesis_choice_resembles_reference(reference):
    v = design_vehicle(THESIS_CHOSEN_POSITION)
    assert 0.15 < v.mass < 0.22
    assert np.allclose(v.prop_position[:2], reference.prop_position[:2], atol=0.01)
    moments = np.diag(v.inertia)
    assert moments[0] < moments[1] < moments[2]  # shape of (4.55)
    assert v.inertia[0, 1] > 0  # as (4.55)
    assert analyze(v).hover.exists


def test_bad_electronics_position_raises():
    with pytest.raises(ParameterError):
        design_vehicle((np.nan, 0.0))


def test_evaluate_design_matches_scipy_lyapunov_and_gaussian_tails():
    """The record's thrust spread and saturation probability, recomputed with SciPy.

    ``u_true = C x + D w`` of the extended loop (4.53), with the stationary covariance of
    ``x`` from SciPy's Lyapunov solver (4.54a); the probability is the Gaussian's mass
    outside ``[0, f_max]``.
    """
    rec = evaluate_design(*THESIS_CHOSEN_POSITION)
    assert rec["status"] == STATUS_OK
    v = design_vehicle(THESIS_CHOSEN_POSITION)
    design = design_controller(v)
    assert rec["f_bar"] == pytest.approx(analyze(v).hover.thrust, rel=1e-12)
    ext = extended_system(design)
    P = sl.solve_discrete_lyapunov(ext.A, ext.B @ ext.P_w @ ext.B.T)
    variance = (ext.C @ P @ ext.C.T + ext.D @ ext.P_w @ ext.D.T).item()
    assert rec["thrust_std"] == pytest.approx(np.sqrt(variance), rel=1e-8)
    std = rec["thrust_std"]
    upper = norm.sf((rec["max_thrust"] - rec["f_bar"]) / std)
    lower = norm.cdf(-rec["f_bar"] / std)
    assert rec["saturation_probability"] == pytest.approx(upper + lower, rel=1e-9)
    assert rec["log10_saturation_probability"] == pytest.approx(np.log10(upper + lower),
                                                                rel=1e-9)  # fmt: skip


def test_design_without_hover_recorded_as_such():
    # the electronics close to the motor arm: every hover solution exceeds the thrust limit
    rec = evaluate_design(-0.23, -0.05)
    assert rec["status"] == STATUS_NO_HOVER
    assert rec["saturation_probability"] is None and rec["f_bar"] is None
    assert "maximum thrust" in rec["reason"] or "no root" in rec["reason"]
    batch = evaluate_saturation_batch(np.array([[-0.23, -0.05]]))[0]
    assert batch["status"] == STATUS_NO_HOVER and batch["reason"] == rec["reason"]


def test_batch_path_equals_reference_path():
    xs = np.linspace(-0.42, -0.22, 6)
    ys = np.linspace(-0.12, 0.08, 6)
    statuses = set()
    for x in xs:
        batch = evaluate_saturation_batch(np.column_stack([np.full(ys.size, x), ys]))
        for y, b in zip(ys, batch, strict=True):
            r = evaluate_design(x, y)
            assert b["status"] == r["status"]
            statuses.add(r["status"])
            if r["status"] == STATUS_OK:
                assert b["f_bar"] == pytest.approx(r["f_bar"], rel=1e-9)
                assert b["thrust_std"] == pytest.approx(r["thrust_std"], rel=1e-6)
                assert b["log10_saturation_probability"] == pytest.approx(
                    r["log10_saturation_probability"], rel=1e-6
                )
    assert statuses == {STATUS_OK, STATUS_NO_HOVER}  # the grid covers both outcomes


def _random_start_hover_thrust(p: np.ndarray, drag_law: str, max_thrust: float,
                               n_starts: int = 2000) -> float | None:
    """The smallest usable hover thrust that Newton reaches from random starts.

    Body-rate directions uniform on the upper hemisphere, magnitudes log-uniform from 0.2 to 4
    times the yaw-balance estimate, propeller speeds within a factor e of the weight's.
    """
    rng = np.random.default_rng(0)
    fixed = starting_points(p)
    magnitude = np.linalg.norm(fixed[1:, -1])  # the start about the propeller axis
    directions = rng.normal(size=(3, n_starts))
    directions /= np.linalg.norm(directions, axis=0)
    directions[2] = np.abs(directions[2])
    rates = directions * magnitude * np.exp(rng.uniform(np.log(0.2), np.log(4.0), n_starts))
    w_p = (fixed[0, -1] - fixed[3, -1]) * np.exp(rng.uniform(-1.0, 1.0, n_starts))
    starts = np.vstack([rates[2] + w_p, rates])
    z, res = (np.asarray(a) for a in multistart_function(drag_law, n_starts)(starts, p))
    converged, physical, within, thrust = classify_roots(z, res, p, max_thrust)
    usable = converged & physical & within
    return float(thrust[usable].min()) if usable.any() else None


_X, _Y = SATURATION_GRID.axes()


@settings(max_examples=12, deadline=None)
@given(x=st.floats(float(_X[0]), float(_X[-1])), y=st.floats(float(_Y[0]), float(_Y[-1])))
@example(x=-0.238, y=0.072)  # two hovers 0.1 mN apart in thrust, at quite different rates
@example(x=-0.244, y=0.066)  # just past the fold where the smallest-thrust branch ends
def test_hover_search_finds_the_smallest_thrust_of_many_random_starts(x, y):
    # The 37 fixed starts of the hover search against 2000 random ones, anywhere on the grid of
    # Fig. 4.6: the chosen hover is the smallest usable thrust either finds (or neither finds one).
    vehicle = design_vehicle((x, y))
    p = vehicle.vector()
    hover = solve_hover(p, vehicle.drag_law, vehicle.max_thrust)
    best = _random_start_hover_thrust(p, vehicle.drag_law, vehicle.max_thrust)
    if best is None:
        assert not hover.exists
    else:
        assert hover.exists
        # 1e-6: near a fold the same root, converged from elsewhere, differs by ~1e-9 (the
        # relative gap of the two closest distinct hovers above is 6e-5)
        assert hover.thrust <= best * (1.0 + 1e-6)


@pytest.mark.slow
def test_quick_study_interrupted_and_resumed_gives_identical_tables(tmp_path):
    from omnispin.studies.monospinner_design import run

    full = run(tmp_path / "full", quick=True, progress=False, seed=2)
    assert full["designs"] >= 50 and full["no_hover"] > 0
    partial = tmp_path / "partial"
    run(partial, quick=True, progress=False, seed=2)
    # simulate an interruption: keep a third of the finished tasks, cut the next line short
    for name in ("saturation.jsonl", "monte_carlo.jsonl"):
        lines = (partial / name).read_text().splitlines(keepends=True)
        keep = len(lines) // 3
        (partial / name).write_text("".join(lines[:keep]) + lines[keep][:25])
    for name in ("saturation.csv", "monte_carlo.csv", "summary.json"):
        (partial / name).unlink()
    resumed = run(partial, quick=True, progress=False, seed=2, resume=True)
    for name in ("saturation.csv", "monte_carlo.csv"):
        assert (partial / name).read_text() == (tmp_path / "full" / name).read_text()
    for key in ("designs", "no_hover", "best", "failures_min", "saturation_probability_min"):
        assert resumed[key] == full[key]


def test_monte_carlo_counts_reproducible_with_seed(tmp_path):
    from omnispin.studies.monospinner_design import monte_carlo_task
    from omnispin.toolbox.monospinner.design import DesignSettings
    from omnispin.toolbox.study_runner import Task, run_tasks

    payload = {"settings": DesignSettings(), "vehicles": 30, "perturbation": 0.1,
               "duration_s": 3.0, "failure_distance_m": 0.5}  # fmt: skip
    tasks = [Task(f"d{x}", {**payload, "x": x, "y": -0.03}) for x in (-0.36, -0.32, -0.28)]
    a = run_tasks(monte_carlo_task, tasks, tmp_path / "a.jsonl", seed=11, workers=1,
                  progress=False)  # fmt: skip
    b = run_tasks(monte_carlo_task, tasks, tmp_path / "b.jsonl", seed=11, workers=2,
                  progress=False)  # fmt: skip
    c = run_tasks(monte_carlo_task, tasks, tmp_path / "c.jsonl", seed=12, workers=1,
                  progress=False)  # fmt: skip
    assert a == b
    assert [r["median_final_distance"] for r in a.values()] != [
        r["median_final_distance"] for r in c.values()
    ]
    assert all(0 <= r["failures"] <= 30 for r in a.values())


def test_stacked_riccati_and_lyapunov_match_scipy(reference):
    import scipy.linalg as sl
    from omnispin.toolbox.monospinner.control import (
        design_controller,
        filter_process_covariance,
        measurement_matrix,
    )
    from omnispin.toolbox.monospinner.design import stacked_dare, stacked_dlyap

    rng = np.random.default_rng(7)
    d = design_controller(reference)
    scale = 1.0 + 0.05 * rng.standard_normal((3, 1, 1))
    A, B = np.repeat(d.A_d[None], 3, axis=0), d.B_d[None] * scale
    Q, R = d.costs.Q() * d.dt, d.costs.R() * d.dt
    X, ok = stacked_dare(A, B, Q, R)
    assert ok.all()
    C = measurement_matrix()
    Qf = filter_process_covariance(B, d.noise)
    P, ok_f = stacked_dare(
        np.swapaxes(A, 1, 2), np.broadcast_to(C.T, (3, *C.T.shape)), Qf,
        d.noise.measurement_covariance(),
    )
    assert ok_f.all()
    for i in range(3):
        X_ref = sl.solve_discrete_are(A[i], B[i], Q, R)
        assert np.linalg.norm(X[i] - X_ref) <= 1e-9 * np.linalg.norm(X_ref)
        P_ref = sl.solve_discrete_are(A[i].T, C.T, Qf[i], d.noise.measurement_covariance())
        assert np.linalg.norm(P[i] - P_ref) <= 1e-9 * np.linalg.norm(P_ref)
    A_cl = A - B @ np.linalg.solve(R + np.swapaxes(B, 1, 2) @ X @ B, np.swapaxes(B, 1, 2) @ X @ A)
    W = np.broadcast_to(np.eye(12), A.shape)
    V, ok_l = stacked_dlyap(A_cl, W)
    assert ok_l.all()
    for i in range(3):
        V_ref = sl.solve_discrete_lyapunov(A_cl[i], np.eye(12))
        assert np.linalg.norm(V[i] - V_ref) <= 1e-8 * np.linalg.norm(V_ref)
    # an unstable matrix is reported as not converged, not as a number
    _, ok_u = stacked_dlyap(1.01 * np.eye(2)[None], np.eye(2)[None])
    assert not ok_u.any()
