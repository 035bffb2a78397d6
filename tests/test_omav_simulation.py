import dataclasses

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.allocation import actuation
from omnispin.symbolic.omav import WRENCH, actuation_map
from omnispin.toolbox.omav.batch import fly, simulate_batch
from omnispin.toolbox.omav.control import ControllerGains
from omnispin.toolbox.omav.params import SEVERE, MismatchParams
from omnispin.toolbox.omav.plant import CommandHistory, DefaultMismatch, as_plant
from omnispin.toolbox.omav.simulation import SimulationConfig, simulate, tracking_errors
from omnispin.toolbox.omav.trajectories import trajectory
from omnispin.toolbox.params import ParameterError

COARSE = SimulationConfig(dt_s=0.002, controller_rate_hz=250.0)


@pytest.fixture(scope="module")
def nominal_figure8(omav):
    return tracking_errors(simulate(omav, trajectory("figure8"), config=COARSE))


def test_figure8_nominal_plant_tracks_within_half_a_degree(nominal_figure8):
    """The full 12 s figure-8 tilting up to 63 degrees, closed loop with sensor noise."""
    assert max(nominal_figure8["attitude_rms_deg"]) < 0.5
    assert max(nominal_figure8["position_rms_m"]) < 0.01
    assert nominal_figure8["saturated_samples"] == 0


def test_figure8_default_mismatch_degrades_tracking(omav, nominal_figure8):
    errors = tracking_errors(simulate(omav, trajectory("figure8"), plant="default", config=COARSE))
    for axis in range(3):
        assert errors["attitude_rms_deg"][axis] > 5 * nominal_figure8["attitude_rms_deg"][axis]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["figure8", "pitch", "attitude8", "attitude8-wide"])
def test_nominal_tracking_at_fine_step(omav, name):
    errors = tracking_errors(
        simulate(omav, trajectory(name), config=SimulationConfig(dt_s=0.001))
    )
    assert max(errors["attitude_rms_deg"]) < 0.5


def test_user_plants_match_the_nominal_plant(omav):
    """A Python callable of u, a three-argument callable and a CasADi Function giving h(u)."""
    traj = trajectory("attitude8")
    base = simulate(omav, traj, config=COARSE, duration_s=1.0)
    p = omav.vector()
    seen = []

    def dynamic(u, history, state):
        seen.append((history.commands.shape, state.shape, history.t))
        np.testing.assert_array_equal(history.commands[-1], u)
        return actuation(u, omav)

    u = ca.SX.sym("u", 18)
    big_u = ca.SX.sym("U", 18, 4)
    x = ca.SX.sym("x", 13)
    static_fn = ca.Function("h", [u], [actuation_map()(u, p)])
    dynamic_fn = ca.Function("h3", [u, big_u, x], [actuation_map()(big_u[:, -1], p)])
    for plant in (lambda u: actuation(u, omav), dynamic, static_fn, dynamic_fn):
        log = simulate(omav, traj, plant=plant, config=COARSE, duration_s=1.0)
        np.testing.assert_allclose(log.state, base.state, atol=1e-9)
    assert seen[0][0] == (1, 18) and seen[-1][0] == (COARSE.history_length, 18)
    assert seen[-1][1] == (13,)


def test_plant_interface_rejects_bad_specifications(omav):
    with pytest.raises(ValueError):
        as_plant("unknown", omav)
    with pytest.raises(ValueError):
        as_plant(ca.Function("f", [ca.SX.sym("u", 3)], [ca.SX.zeros(6)]), omav)


def history(t, dt, u):
    return CommandHistory(t, dt, np.array([0.0]), u[None, :])


def test_default_mismatch_without_causes_is_the_nominal_map(omav, rng):
    zero = MismatchParams(
        thrust_coefficient_spread=0.0, lower_rotor_thrust_ratio=1.0, interference_gain=0.0,
        servo_offset_std=0.0, servo_backlash=0.0, servo_time_constant=0.0, motor_time_constant=0.0,
        thrust_scale=1.0, servo_offset_common=0.0,
    )
    params = dataclasses.replace(omav, mismatch=zero)
    plant = DefaultMismatch(params, seed=3)
    for k in range(5):
        u = np.concatenate([rng.uniform(1, 7, 12), rng.uniform(-2, 2, 6)])
        # dt = 1 s: the servo rate limit (4.8 rad/s) covers any tilt jump of this test
        np.testing.assert_allclose(
            plant(u, history(k * 1.0, 1.0, u), np.zeros(13)), actuation(u, params), atol=1e-12
        )


def test_default_mismatch_motor_lag_is_first_order(omav):
    mismatch = MismatchParams(
        thrust_coefficient_spread=0.0, lower_rotor_thrust_ratio=1.0, interference_gain=0.0,
        servo_offset_std=0.0, servo_backlash=0.0, servo_time_constant=0.0, motor_time_constant=0.03,
        thrust_scale=1.0, servo_offset_common=0.0,
    )
    params = dataclasses.replace(omav, mismatch=mismatch)
    plant = DefaultMismatch(params)
    u0 = np.concatenate([np.full(12, 2.0), np.zeros(6)])
    u1 = np.concatenate([np.full(12, 5.0), np.zeros(6)])
    plant(u0, history(0.0, 0.001, u0), np.zeros(13))
    for k in range(1, 31):
        lift = plant(u1, history(k * 0.001, 0.001, u1), np.zeros(13))[2]
    expected = 12 * (5.0 - 3.0 * np.exp(-0.030 / 0.03))
    assert abs(lift - expected) < 1e-9


def test_default_mismatch_is_reproducible_and_seeded(omav):
    u = np.concatenate([np.full(12, 3.3), np.full(6, 0.2)])
    severe = omav.replace(mismatch=SEVERE)
    a = DefaultMismatch(severe, seed=1)(u, history(0.0, 0.001, u), np.zeros(13))
    b = DefaultMismatch(severe, seed=1)(u, history(0.0, 0.001, u), np.zeros(13))
    c = DefaultMismatch(severe, seed=2)(u, history(0.0, 0.001, u), np.zeros(13))
    np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(a - c) > 1e-3
    assert a[2] < actuation(u, omav)[2]
    # the coaxial loss alone scales the force of equal rotors by (1 + ratio) / 2 (not the
    # torque: the counter-rotating pair's drag torques no longer cancel)
    coaxial_only = MismatchParams(
        thrust_coefficient_spread=0.0, lower_rotor_thrust_ratio=0.7, thrust_scale=1.0,
        interference_gain=0.0, servo_offset_std=0.0, servo_offset_common=0.0, servo_backlash=0.0,
        servo_time_constant=0.0, motor_time_constant=0.0,
    )  # fmt: skip
    lossy = omav.replace(mismatch=coaxial_only)
    w = DefaultMismatch(lossy, seed=3)(u, history(0.0, 0.001, u), np.zeros(13))
    nominal = actuation(u, lossy)
    assert w[WRENCH["F"]] == pytest.approx(nominal[WRENCH["F"]] * (1.0 + 0.7) / 2.0, rel=1e-12)
    assert abs(w[WRENCH["M"]][2] - nominal[WRENCH["M"]][2]) > 0.05


def test_a_flight_shorter_than_one_control_period_is_refused_by_name(omav):
    for flights in (simulate, simulate_batch):
        with pytest.raises(ParameterError, match="duration_s: must be at least one control"):
            flights(omav, trajectory("pitch"), config=COARSE, duration_s=0.001)


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"dt_s": -1.0}, "dt_s"),
        ({"controller_rate_hz": 50.0}, "controller_rate_hz"),
        ({"gyro_noise_rad_s": -0.1}, "gyro_noise_rad_s"),
        ({"divergence_rate_rad_s": 0.0}, "divergence_rate_rad_s"),
        ({"filter_alpha": 2.0}, "filter_alpha"),
        ({"filter_alpha": 1.5, "filter_beta": 1.0}, "filter_beta"),  # 4 - 2 alpha = 1
        ({"allocation": "lsq"}, "allocation"),
    ],
)
def test_bad_simulation_settings_name_their_field(settings, field):
    with pytest.raises(ParameterError, match=f"^{field}: "):
        SimulationConfig(**settings)


def test_the_alpha_beta_filter_bounds_are_its_stability_region():
    """Jury's test against the eigenvalues of the error dynamics at a mocap sample."""
    rng = np.random.default_rng(0)
    for alpha, beta in rng.uniform([0.0, 0.0], [2.5, 4.5], (400, 2)):
        T = 0.01  # noqa: N806 (the sample period)
        error = np.array([[1 - alpha, (1 - alpha) * T], [-beta / T, 1 - beta]])
        stable = bool(np.max(np.abs(np.linalg.eigvals(error))) < 1.0)
        try:
            SimulationConfig(filter_alpha=alpha, filter_beta=beta)
            accepted = True
        except ParameterError:
            accepted = False
        assert accepted == stable, (alpha, beta)


def test_fly_names_a_bad_seed(omav):
    with pytest.raises(ParameterError, match=r"^seeds: .*\(got -1\)"):
        fly(omav, trajectory("pitch"), seeds=[-1], config=COARSE, duration_s=0.01)


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"position_damping": 0.0}, "position_damping"),
        ({"attitude_frequency_rad_s": (10.0, np.nan, 10.0)}, "attitude_frequency_rad_s"),
        ({"attitude_integral_gain": -1.0}, "attitude_integral_gain"),
        ({"integral_limit": 0.0}, "integral_limit"),
    ],
)
def test_bad_controller_gains_name_their_field(settings, field):
    with pytest.raises(ParameterError, match=f"^{field}: "):
        ControllerGains(**settings)
