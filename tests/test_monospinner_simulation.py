import numpy as np
import pytest
from omnispin.symbolic.monospinner import inertial_dynamics
from omnispin.toolbox.monospinner import simulation as sim
from omnispin.toolbox.monospinner.control import design_controller
from scipy.integrate import solve_ivp


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


def test_hover_without_noise_stays_within_1mm(design, reference):
    x0 = sim.hover_state(design)
    tr = sim.simulate_closed_loop(design, reference.vector(), x0, 10.0, noise=False)
    assert tr.alive[0]
    # The ideal hover: the centre of mass circles about the vertical at omega_bar.
    angle = design.lin.omega_bar * tr.t
    c, s = np.cos(angle), np.sin(angle)
    ideal = np.stack([c * x0[0] - s * x0[1], s * x0[0] + c * x0[1], np.full_like(c, x0[2])], 1)
    assert np.max(np.linalg.norm(tr.plant[:, 0, 0:3] - ideal, axis=1)) < 1e-3


def test_compiled_kernel_matches_casadi_and_batching(design, reference):
    rng = np.random.default_rng(4)
    p = sim.perturbed_vehicles(reference, 5, 0.1, rng)
    x0 = np.repeat(sim.hover_state(design)[:, None], 5, axis=1)
    x0[0:3] += rng.normal(0.0, 0.2, (3, 5))
    kwargs = dict(seed=11, reference=[(0.0, np.zeros(3)), (0.2, np.array([0.0, 0.5, 0.0]))])
    batched = sim.simulate_closed_loop(design, p, x0, 0.4, **kwargs)
    vm = sim.simulate_closed_loop(design, p, x0, 0.4, backend="casadi", **kwargs)
    np.testing.assert_allclose(batched.plant, vm.plant, atol=1e-9)
    np.testing.assert_allclose(batched.estimate, vm.estimate, atol=1e-9)
    for i in (0, 3):
        single = sim.simulate_closed_loop(design, p[:, i], x0[:, i], 0.4, vehicle_ids=[i], **kwargs)
        np.testing.assert_array_equal(single.plant[:, 0], batched.plant[:, i])


@pytest.mark.parametrize(("f_P0", "atol"), [(0.9, 1e-7), (0.0, 1e-4)])
def test_rk4_matches_solve_ivp_open_loop(design, reference, f_P0, atol):
    # f_P0 = 0: take-off from zero thrust, where w_P = sqrt(f_P / kappa_f) of (4.5) is not
    # smooth; the step must stay finite and RK4 loses its fourth order there.
    x0 = sim.hover_state(design)
    x0[10:13] *= 1.2
    x0[13] = f_P0 * design.f_bar
    f = inertial_dynamics(reference.drag_law)
    p = reference.vector()
    f_com = 1.1 * design.f_bar
    step = sim.plant_step(reference.drag_law)
    x = x0.copy()
    for _ in range(300):
        x = np.asarray(step(x, f_com, p, 1e-3)).ravel()
    ref = solve_ivp(lambda t, y: np.asarray(f(y, f_com, p)).ravel(), (0, 0.3), x0,
                    rtol=1e-12, atol=1e-13, method="DOP853")
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(x, ref.y[:, -1], rtol=0, atol=atol)


def test_converter_round_trip(design):
    rng = np.random.default_rng(2)
    n = 20
    y = np.append(design.lin.x_bar, design.f_bar)[:, None] + rng.normal(0, 0.3, (13, n))
    psi_L = rng.uniform(-3, 3, n)
    s_ref = rng.normal(0, 1, (3, n))
    x = sim.from_c_frame(y, design.lin.R_CB, psi_L, s_ref)
    np.testing.assert_allclose(np.linalg.norm(x[6:10], axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(sim.to_c_frame(x, design, psi_L, s_ref), y, atol=1e-10)


def test_hover_state_is_equilibrium_in_c_frame(design):
    y = sim.to_c_frame(sim.hover_state(design, psi_L=0.7), design, 0.7)
    np.testing.assert_allclose(y.ravel(), np.append(design.lin.x_bar, design.f_bar), atol=1e-12)


def test_noise_matches_numpy_mirror_statistics():
    keys = sim.vehicle_keys(5, np.arange(4000))
    w = sim.normals(keys, 3, "step")[5:10]
    assert abs(w.mean()) < 0.02 and abs(w.std() - 1.0) < 0.02
    assert np.all(sim.normals(keys, 3, "mocap")[5:] == 0.0)


def test_monte_carlo_reproducible_with_seed(design, reference):
    a = sim.monte_carlo(design, reference, n_vehicles=24, perturbation=0.05, duration=2.0, seed=7)
    b = sim.monte_carlo(design, reference, n_vehicles=24, perturbation=0.05, duration=2.0, seed=7)
    c = sim.monte_carlo(design, reference, n_vehicles=24, perturbation=0.05, duration=2.0, seed=8)
    assert a.failures == b.failures
    np.testing.assert_array_equal(a.final_distance, b.final_distance)
    assert not np.array_equal(a.final_distance, c.final_distance)
    assert not np.array_equal(a.vehicles_p, c.vehicles_p)


def test_divergent_vehicle_is_a_failure_not_an_exception(design, reference):
    x0 = sim.hover_state(design)
    x0[10:13] = [40.0, -40.0, 0.0]  # thrown far outside the region of attraction
    tr = sim.simulate_closed_loop(design, reference.vector(), x0, 5.0, noise=False,
                                  divergence_distance=5.0)
    assert not tr.alive[0]
    assert np.all(np.isfinite(tr.plant))
