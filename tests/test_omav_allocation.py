import numpy as np
import pytest
from omnispin.solvers.allocation import (
    NLPAllocator,
    PinvAllocator,
    QPAllocator,
    actuation,
    allocate_pinv,
    decomposed,
    decomposed_from_actuators,
    pinv_allocation,
    polygon_normals,
)
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import ACTUATORS
from scipy.optimize import minimize


def feasible_wrenches(rng, omav, n):
    """Random wrenches whose pseudo-inverse allocation is strictly within the bounds."""
    big_a = decomposed(omav)
    pinv = np.linalg.pinv(big_a)
    out = []
    while len(out) < n:
        force = rng.uniform(-15, 15, 3) + [0, 0, omav.mass * omav.gravity]
        wrench = np.concatenate([force, rng.uniform(-1.5, 1.5, 3)])
        thrust = np.hypot(*(pinv @ wrench).reshape(6, 2).T)
        if np.all(thrust > 2 * omav.thrust_min + 0.5) and np.all(
            thrust < 2 * omav.thrust_max * np.cos(np.pi / 24) - 0.5
        ):
            out.append(wrench)
    return out


def effort(u):
    return float(np.sum(u[:12] ** 2))


def test_pinv_allocation_inverts_the_actuation_map(omav, rng):
    for wrench in feasible_wrenches(rng, omav, 50):
        result = allocate_pinv(wrench, omav)
        assert result.status == "exact"
        np.testing.assert_allclose(actuation(result.u, omav), wrench, atol=1e-9)
        assert result.wrench_error < 1e-9


def test_casadi_pinv_function_matches_numpy(omav, rng):
    for wrench in feasible_wrenches(rng, omav, 10) + [np.array([0, 0, 200.0, 0, 0, 0])]:
        u_ca, status = pinv_allocation()(wrench, omav.vector())
        assert float(status) == 0.0
        u_ca = np.asarray(u_ca).ravel()
        np.testing.assert_allclose(u_ca, allocate_pinv(wrench, omav).u, atol=1e-12)


def test_pinv_saturates_an_infeasible_wrench(omav):
    result = allocate_pinv(np.array([0, 0, 200.0, 0, 0, 0]), omav)
    assert result.status == "saturated"
    np.testing.assert_allclose(result.u[:12], omav.thrust_max)
    np.testing.assert_allclose(result.wrench_achieved, [0, 0, 96.0, 0, 0, 0], atol=1e-9)


def test_qp_equals_pinv_without_active_bounds(omav, rng):
    for wrench in feasible_wrenches(rng, omav, 20):
        fresh = QPAllocator(omav, tilt_weight=5.0)  # first call: reference tilt = pinv tilt
        np.testing.assert_allclose(fresh(wrench).u, allocate_pinv(wrench, omav).u, atol=1e-6)
    # a warm-started sequence of nearby wrenches (so that the half-plane T_i >= 2 f_min about
    # the previous tilt stays inactive), without tilt penalty
    qp = QPAllocator(omav, tilt_weight=0.0)
    wrench = feasible_wrenches(rng, omav, 1)[0]
    for _ in range(20):
        wrench = wrench + rng.normal(0.0, 0.2, 6) * [1, 1, 1, 0.1, 0.1, 0.1]
        result = qp(wrench)
        assert result.status == "exact"
        np.testing.assert_allclose(result.u, allocate_pinv(wrench, omav).u, atol=1e-6)


def test_qp_tilt_penalty_matches_weighted_pseudo_inverse(omav, rng):
    """With a previous command, the QP's minimiser is the analytic weighted least-norm one."""
    first, second = feasible_wrenches(rng, omav, 2)
    weight = 3.0
    qp = QPAllocator(omav, tilt_weight=weight)
    previous = qp(first).u
    result = qp(second)
    tilt = previous[12:]
    blocks = [
        np.eye(2) + weight * np.outer(m, m) for m in np.column_stack([-np.sin(tilt), np.cos(tilt)])
    ]
    q_mat = np.zeros((12, 12))
    for i, block in enumerate(blocks):
        q_mat[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = block
    big_a = decomposed(omav)
    q_inv_at = np.linalg.solve(q_mat, big_a.T)
    v = q_inv_at @ np.linalg.solve(big_a @ q_inv_at, second)
    np.testing.assert_allclose(decomposed_from_actuators(result.u), v, atol=1e-6)
    assert result.status == "exact"


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_solvers_own_solutions_respect_the_bounds(omav, rng, method):
    """The solver's solution before the final clipping is within the bounds (to 1e-7 N).

    Many of these wrenches are infeasible, so the bounds are active: a wrong polygon or a
    missing constraint shows in the unclipped solution.
    """
    allocator = QPAllocator(omav) if method == "qp" else NLPAllocator(omav)
    active = 0
    for _ in range(30):
        wrench = rng.uniform(-60, 60, 6) * [1, 1, 1, 0.1, 0.1, 0.1] + [0, 0, 40, 0, 0, 0]
        result = allocator(wrench)
        raw = result.unclipped
        assert raw is not None and np.all(np.isfinite(raw))
        thrust = raw[:12]
        assert np.all(thrust >= omav.thrust_min - 1e-7) and np.all(thrust <= omav.thrust_max + 1e-7)
        assert np.all(np.abs(raw[12:]) <= np.pi + 1e-9)
        assert result.status in ("exact", "saturated")
        active += int(np.max(thrust) > omav.thrust_max - 1e-3)
    assert active >= 5  # the test exercised the upper thrust bound


@pytest.mark.parametrize("method", ["qp", "nlp"])
def test_absurd_wrench_is_no_worse_than_the_pseudo_inverse(omav, method):
    allocator = QPAllocator(omav) if method == "qp" else NLPAllocator(omav)
    for wrench in (np.array([1e30, 0, 0, 0, 0, 0]), np.array([0, 0, 1e8, 0, 3e7, 0])):
        result = allocator(wrench)
        assert result.status == "saturated" and np.all(np.isfinite(result.u))
        weights = allocator.wrench_weights
        pinv = allocate_pinv(wrench, omav)

        def cost(u, wrench=wrench, weights=weights):
            r = actuation(u, omav) - wrench
            return r @ (weights * r)

        assert cost(result.u) <= cost(pinv.u) * (1 + 1e-12)


def test_pinv_rate_limit_bounds_every_tilt_change(omav):
    dt = 0.004
    allocator = PinvAllocator(omav, dt=dt)
    hover = np.array([0, 0, omav.mass * omav.gravity, 0, 0, 0])
    first = allocator(hover)
    turn = allocator(hover + [0, 0, 0, 0, 0, 3.0])  # a yaw torque needs a large tilt change
    assert turn.status == "rate_limited"
    step = np.abs(turn.u[12:] - first.u[12:])
    assert np.all(step <= omav.tilt_rate_max * dt + 1e-12) and np.max(step) > 0.9 * 4.8 * dt
    unlimited = PinvAllocator(omav)(hover + [0, 0, 0, 0, 0, 3.0])
    assert unlimited.status == "exact" and np.max(np.abs(unlimited.u[12:])) > 5 * 4.8 * dt


def test_infeasible_wrench_gives_least_error_solution(omav):
    wrench = np.array([40.0, 0.0, 90.0, 0.0, 0.0, 2.0])  # |F| = 98.5 N > 12 * 8 N
    qp = QPAllocator(omav)
    result = qp(wrench)
    assert result.status == "saturated"
    assert "infeasible" in result.message
    # independent solution of the same least-error problem with SciPy (SLSQP)
    big_a = decomposed(omav)
    weights = qp.wrench_weights
    normals = polygon_normals(24)
    radius = 2 * omav.thrust_max * np.cos(np.pi / 24)
    start = decomposed_from_actuators(allocate_pinv(wrench, omav).u) * 0.5

    def cost(v):
        r = big_a @ v - wrench
        return float(r @ (weights * r))

    def inside(v):
        return np.concatenate([radius - normals @ pair for pair in v.reshape(6, 2)])

    ref = minimize(
        cost,
        start,
        constraints=[{"type": "ineq", "fun": inside}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 1000},
    )
    got = cost(decomposed_from_actuators(result.u))
    assert got <= ref.fun * (1 + 1e-4) + 1e-9
    # the NLP's exact thrust circle contains the QP's polygon: its error is not larger
    nlp = NLPAllocator(omav)(wrench)
    assert nlp.status == "saturated"
    r = nlp.wrench_achieved - wrench
    assert r @ (weights * r) <= got * (1 + 1e-6)
    assert np.all(nlp.u[:12] >= omav.thrust_min) and np.all(nlp.u[:12] <= omav.thrust_max)


def test_nlp_agrees_with_qp_on_feasible_wrenches(omav, rng):
    for wrench in feasible_wrenches(rng, omav, 5):
        qp_result = QPAllocator(omav)(wrench)
        same = NLPAllocator(omav, equal_split=True)(wrench)
        assert same.status == "exact"
        np.testing.assert_allclose(same.u, qp_result.u, atol=1e-5)
        free = NLPAllocator(omav)(wrench)  # may also use the pairs' differential thrust
        assert free.status == "exact"
        assert free.wrench_error < 1e-9
        assert effort(free.u) <= effort(qp_result.u) + 1e-9
    sqp = NLPAllocator(omav, equal_split=True, plugin="sqpmethod")(wrench)
    np.testing.assert_allclose(sqp.u, qp_result.u, atol=1e-5)


def test_nlp_respects_tilt_rate_limit(omav):
    dt = 0.004
    nlp = NLPAllocator(omav, dt=dt)
    first = nlp(np.array([0, 0, 39.24, 0, 0, 0.0]))
    second = nlp(np.array([0, 0, 39.24, 0, 0, 3.0]))  # a large yaw torque needs large tilts
    step = np.abs(second.u[12:] - first.u[12:])
    assert np.all(step <= omav.tilt_rate_max * dt + 1e-12)
    assert np.max(step) > 0.5 * omav.tilt_rate_max * dt
    assert second.status == "rate_limited"  # as the pinv allocation reports it
    # a small torque needs no large tilt change: exact, rate bound or not
    assert nlp(np.array([0, 0, 39.24, 0.01, 0, 0.0])).status == "exact"


@pytest.mark.parametrize("allocator", [PinvAllocator, QPAllocator, NLPAllocator])
def test_non_finite_wrench_is_infeasible_without_nan(omav, allocator):
    result = allocator(omav)(np.array([0, 0, np.nan, 0, 0, 0]))
    assert result.status == "infeasible"
    assert np.all(np.isfinite(result.u)) and np.all(np.isfinite(result.wrench_achieved))


@pytest.mark.parametrize("allocator", [PinvAllocator, QPAllocator, NLPAllocator])
def test_a_wrench_of_another_size_is_a_named_error(omav, allocator):
    with pytest.raises(ParameterError, match=r"^wrench: must have the 6 entries .*\(got 5\)"):
        allocator(omav)(np.zeros(5))


@pytest.mark.parametrize("allocator", [PinvAllocator, QPAllocator, NLPAllocator])
def test_overflowing_wrench_saturates_to_the_bounds(omav, allocator):
    """A wrench too large for the solver's arithmetic (OSQP refuses its data) still saturates."""
    result = allocator(omav)(np.array([0, 0, 1e100, 0, 0, 0]))
    assert result.status == "saturated"
    thrusts = result.u[ACTUATORS["f"]]
    assert np.all(np.isfinite(result.u))
    assert np.allclose(thrusts, omav.thrust_max)


def test_qp_reaches_the_envelope_within_its_polygon(omav):
    """Along random torque directions on the hover wrench and force directions, the QP is exact
    at 98 % of the envelope (``max_wrench_along``, an independent convex problem; the 24-gon
    costs 0.86 %) and saturated beyond the envelope's upper bound. Without the heading rounds
    one torque direction of these saturates at 93 % of it."""
    from omnispin.solvers.wrench_envelope import max_wrench_along

    weight = np.r_[0.0, 0.0, omav.mass * omav.gravity, np.zeros(3)]
    directions = np.random.default_rng(0).normal(size=(20, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    reached = []
    for kind in ("force", "torque"):
        for d in directions:
            w = np.r_[d, np.zeros(3)] if kind == "force" else np.r_[np.zeros(3), d]
            base = np.zeros(6) if kind == "force" else weight
            point = max_wrench_along(omav, w, base=base)
            assert QPAllocator(omav)(base + 0.98 * point.scale * w).status == "exact"
            assert QPAllocator(omav)(base + 1.01 * point.relaxed_scale * w).status == "saturated"
            reached.append(QPAllocator(omav, heading_rounds=1)(base + 0.98 * point.scale * w)
                           .status == "exact")  # fmt: skip
    assert not all(reached)  # the rounds are what reaches it
