import numpy as np
import pytest
from omnispin.symbolic.monospinner import INERTIAL_BLOCKS, inertial_dynamics
from omnispin.symbolic.monospinner_loop import NOISE_BLOCKS, plant_step
from omnispin.toolbox.monospinner.closed_loop import SimulationConfig, simulate_batch
from omnispin.toolbox.monospinner.control import design_controller
from omnispin.toolbox.monospinner.frames import from_c_frame, hover_state, to_c_frame
from omnispin.toolbox.monospinner.noise import (
    noise_samples,
    noise_sequence,
    vehicle_keys,
)
from omnispin.toolbox.monospinner.robustness import monte_carlo, perturbed_vehicles
from omnispin.toolbox.params import ParameterError
from scipy.integrate import solve_ivp


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


def test_hover_without_noise_stays_within_1mm(design, reference):
    x0 = hover_state(design)
    tr = simulate_batch(design, reference, x0, SimulationConfig(duration_s=10.0, noise=False))
    assert tr.alive[0]
    # The ideal hover: the centre of mass circles about the vertical at omega_bar.
    angle = design.lin.omega_bar * tr.t
    c, s = np.cos(angle), np.sin(angle)
    ideal = np.stack([c * x0[0] - s * x0[1], s * x0[0] + c * x0[1], np.full_like(c, x0[2])], 1)
    position = tr.plant[:, 0, INERTIAL_BLOCKS["s"]]
    assert np.max(np.linalg.norm(position - ideal, axis=1)) < 1e-3


def test_compiled_kernel_matches_casadi_and_batching(design, reference):
    rng = np.random.default_rng(4)
    p = perturbed_vehicles(reference, 5, 0.1, rng)
    x0 = np.repeat(hover_state(design)[:, None], 5, axis=1)
    x0[INERTIAL_BLOCKS["s"]] += rng.normal(0.0, 0.2, (3, 5))
    config = SimulationConfig(duration_s=0.4, seed=11)
    reference_steps = [(0.0, np.zeros(3)), (0.2, np.array([0.0, 0.5, 0.0]))]
    batched = simulate_batch(design, p, x0, config, reference=reference_steps)
    vm = simulate_batch(design, p, x0, config.replace(backend="casadi"), reference=reference_steps)
    np.testing.assert_allclose(batched.plant, vm.plant, atol=1e-9)
    np.testing.assert_allclose(batched.estimate, vm.estimate, atol=1e-9)
    for i in (0, 3):
        single = simulate_batch(design, p[:, i], x0[:, i], config, reference=reference_steps,
                                vehicle_ids=[i])  # fmt: skip
        np.testing.assert_array_equal(single.plant[:, 0], batched.plant[:, i])


@pytest.mark.parametrize("record_every_s", [0.03, None])
def test_a_batch_flown_in_chunks_for_its_progress_bar_is_the_same_flight(
    design, reference, record_every_s, monkeypatch, capsys
):
    """Chunks of whole record periods: the same records, states and noise as one run."""
    import omnispin.toolbox.monospinner.closed_loop as closed_loop

    monkeypatch.setattr(closed_loop, "PROGRESS_CHUNK_S", 0.07)  # 0.06 s of records, 3 chunks
    rng = np.random.default_rng(2)
    x0 = np.repeat(hover_state(design)[:, None], 3, axis=1)
    x0[INERTIAL_BLOCKS["omega"]] *= rng.uniform(0.7, 1.3, (3, 3))
    config = SimulationConfig(duration_s=0.21, seed=5, record_every_s=record_every_s)
    steps = [(0.0, np.zeros(3)), (0.12, np.array([0.0, 0.3, 0.0]))]
    one = simulate_batch(design, reference, x0, config, reference=steps)
    chunked = simulate_batch(design, reference, x0, config, reference=steps, progress=True)
    assert "flights" in capsys.readouterr().err  # the bar was shown
    np.testing.assert_array_equal(chunked.t, one.t)
    np.testing.assert_array_equal(chunked.state, one.state)
    np.testing.assert_array_equal(chunked.f_com, one.f_com)
    assert chunked.plant.shape[0] == (8 if record_every_s else 2)


@pytest.mark.parametrize(("f_P0", "atol"), [(0.9, 1e-7), (0.0, 1e-4)])
def test_rk4_matches_solve_ivp_open_loop(design, reference, f_P0, atol):
    # f_P0 = 0: take-off from zero thrust, where w_P = sqrt(f_P / kappa_f) of (4.5) is not
    # smooth; the step must stay finite and RK4 loses its fourth order there.
    x0 = hover_state(design)
    x0[INERTIAL_BLOCKS["omega"]] *= 1.2
    x0[INERTIAL_BLOCKS["f_P"]] = f_P0 * design.f_bar
    f = inertial_dynamics(reference.drag_law)
    p = reference.vector()
    f_com = 1.1 * design.f_bar
    step = plant_step(reference.drag_law)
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
    x = from_c_frame(y, design.lin.R_CB, psi_L, s_ref)
    np.testing.assert_allclose(np.linalg.norm(x[INERTIAL_BLOCKS["q"]], axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(to_c_frame(x, design, psi_L, s_ref), y, atol=1e-10)


def test_hover_state_is_equilibrium_in_c_frame(design):
    y = to_c_frame(hover_state(design, psi_L=0.7), design, 0.7)
    np.testing.assert_allclose(y.ravel(), np.append(design.lin.x_bar, design.f_bar), atol=1e-12)


def test_noise_statistics_and_the_held_motion_capture_sample():
    keys = vehicle_keys(5, np.arange(4000))
    w = noise_samples(keys, 3, 20)
    step_rows = slice(NOISE_BLOCKS["gyro"].start, NOISE_BLOCKS.size)
    assert abs(w[step_rows].mean()) < 0.02 and abs(w[step_rows].std() - 1.0) < 0.02
    mocap = slice(0, NOISE_BLOCKS["attitude"].stop)
    # the 50 Hz motion-capture sample is held for 20 steps, the others change every step
    assert np.array_equal(noise_samples(keys, 19, 20)[mocap], w[mocap])
    assert not np.array_equal(noise_samples(keys, 20, 20)[mocap], w[mocap])
    assert not np.any(noise_samples(keys, 4, 20)[step_rows] == w[step_rows])
    # the per-step mocap samples of the white model are independent of the held ones
    assert not np.array_equal(noise_samples(keys, 3, 1)[mocap], w[mocap])


def test_noise_sequence_equals_the_samples_of_each_tick():
    key = vehicle_keys(9, np.array([4]))
    for div in (20, 1):
        sequence = noise_sequence(int(key[0]), 33, 90, div)
        each = np.array([noise_samples(key, t, div)[:, 0] for t in range(33, 123)])
        np.testing.assert_array_equal(sequence, each)


def test_monte_carlo_reproducible_with_seed(design, reference):
    a = monte_carlo(design, reference, n_vehicles=24, perturbation=0.05, duration=2.0, seed=7)
    b = monte_carlo(design, reference, n_vehicles=24, perturbation=0.05, duration=2.0, seed=7)
    c = monte_carlo(design, reference, n_vehicles=24, perturbation=0.05, duration=2.0, seed=8)
    assert a.failures == b.failures
    np.testing.assert_array_equal(a.final_distance, b.final_distance)
    assert not np.array_equal(a.final_distance, c.final_distance)
    assert not np.array_equal(a.vehicles_p, c.vehicles_p)


def test_divergent_vehicle_is_a_failure_not_an_exception(design, reference):
    x0 = hover_state(design)
    x0[INERTIAL_BLOCKS["omega"]] = [40.0, -40.0, 0.0]  # thrown far outside the region of attraction
    config = SimulationConfig(duration_s=5.0, noise=False, divergence_distance_m=5.0)
    tr = simulate_batch(design, reference, x0, config)
    assert not tr.alive[0]
    assert np.all(np.isfinite(tr.plant))
    assert np.isnan(tr.f_com[-1, 0])


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"duration_s": 0.0}, "config.duration_s"),
        ({"seed": -1}, "config.seed"),
        ({"mocap": "pink"}, "config.mocap"),
        ({"record_every_s": -0.1}, "config.record_every_s"),
        ({"backend": "gpu"}, "config.backend"),
        ({"divergence_rate_rad_s": float("nan")}, "config.divergence_rate_rad_s"),
    ],
)
def test_simulation_config_names_the_bad_field(change, field):
    with pytest.raises(ParameterError, match=field):
        SimulationConfig(**change)
    with pytest.raises(ParameterError, match=field):
        SimulationConfig().replace(**change)


@pytest.mark.parametrize("bad, field", [
    ({"n_vehicles": 0}, "n_vehicles"), ({"perturbation": -0.1}, "perturbation"),
    ({"perturbation": 1.0}, "perturbation"), ({"failure_distance": 0.0}, "failure_distance"),
])  # fmt: skip
def test_monte_carlo_names_a_setting_out_of_range(design, reference, bad, field):
    with pytest.raises(ParameterError) as info:
        monte_carlo(design, reference, **{"n_vehicles": 2, "duration": 0.1, **bad})
    assert info.value.field == field
