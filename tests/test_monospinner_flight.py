import numpy as np
import pytest
from omnispin.toolbox.monospinner import flight as fl
from omnispin.toolbox.monospinner.control import NoiseModel, design_controller
from omnispin.toolbox.monospinner.roa import region_of_attraction
from omnispin.toolbox.params import ParameterError


@pytest.fixture(scope="module")
def design(reference):
    return design_controller(reference)


def test_platform_spins_up_to_hover_rate(design, reference):
    phase = fl.platform_phase(design, reference)
    assert phase.release_time < 14.0
    assert abs(phase.spin_rate[-1] - design.lin.omega_bar) < 0.01 * design.lin.omega_bar
    # On the platform n_a stays vertical: the body z-axis keeps its hover tilt.
    np.testing.assert_allclose(phase.plant[:, 0:6], 0.0)


def test_takeoff_recovers_and_follows_the_step(design, reference):
    result = fl.takeoff(design, reference, end_time=22.0)
    assert result.recovered
    y = result.flight.plant[-1, 0, 1]
    assert abs(y - 1.0) < 0.1


def test_integral_action_removes_height_offset(design, reference):
    heavy = reference.replace(mass=reference.mass * 1.01)
    plain = fl.takeoff(design, heavy, end_time=25.0)
    integral = fl.takeoff(design, heavy, end_time=25.0, integral_weight=0.3)
    assert plain.height_offset < -0.03  # the steady offset of Fig. 4.8
    assert abs(integral.height_offset) < 0.5 * abs(plain.height_offset)


def test_thesis_hand_launch_recovers(design, reference):
    """Section 7.2: body rates about 30 % off, roll and pitch about 20 degrees off."""
    result = fl.hand_launch(design, reference, rate_fraction=0.3, tilt_deg=20.0, duration=8.0)
    assert result.recovered
    assert result.final_position_error < fl.RECOVERY_POSITION_M


def test_filter_without_model_error_loses_the_throw(reference):
    """The filter designed for the actuator noise alone ignores the gyro away from hover."""
    noise = NoiseModel(model_error_attitude=0.0, model_error_rates=0.0)
    design = design_controller(reference, noise=noise)
    result = fl.hand_launch(design, reference, rate_fraction=0.3, tilt_deg=20.0, duration=8.0)
    assert not result.recovered


def test_euler_123_of_hover_is_constant_tilt(design):
    from omnispin.toolbox.monospinner.frames import hover_state

    angles = fl.euler_123(hover_state(design)[None])[0]
    n_P_tilt = np.arccos(design.lin.n_P_C[2])
    assert abs(np.arccos(np.cos(angles[0]) * np.cos(angles[1])) - n_P_tilt) < 1e-9


def test_roa_small_deviations_recover_large_do_not(design, reference):
    roa = region_of_attraction(
        design, reference, n_samples=160, seed=1, duration=6.0, bins=(3, 3)
    )
    assert roa.probability[0, 0] > 0.8
    assert np.nanmax(roa.probability[-1, -2:]) < 0.5
    assert roa.counts.sum() == 160


def test_roa_recovery_time_agrees_with_the_verdict_and_a_shorter_flight(design, reference):
    kwargs = dict(n_samples=40, seed=1, bins=(1, 1), noise=False)
    long = region_of_attraction(design, reference, duration=6.0, **kwargs)
    short = region_of_attraction(design, reference, duration=4.0, **kwargs)
    for roa, duration in ((long, 6.0), (short, 4.0)):
        # a throw recovers when it is inside the criteria at every record (0.1 s apart)
        # after duration - 1 s
        np.testing.assert_array_equal(roa.recovered,
                                      roa.recovery_time <= duration - 0.9 + 1e-9)
        assert np.all(roa.final_distance[roa.recovered] < fl.RECOVERY_POSITION_M)
        assert not np.any(roa.returning & roa.recovered)
    assert 0 < long.recovered.sum() < 40 and long.returning.any()
    # the same throws without noise: inside from t to 6 s means inside from t to 4 s
    early = long.recovery_time <= 3.0
    assert early.any() and np.all(short.recovered[early])
    np.testing.assert_allclose(short.recovery_time[early], long.recovery_time[early])
    assert np.all(long.recovery_time[early] > 0.0)


@pytest.mark.parametrize("bad, field", [({"n_samples": 0}, "n_samples"),
                                        ({"max_rate_fraction": -0.1}, "max_rate_fraction"),
                                        ({"max_angle_deg": 90.0}, "max_angle_deg"),
                                        ({"bins": (6, 0)}, "bins")])  # fmt: skip
def test_roa_names_a_throw_argument_out_of_range(design, reference, bad, field):
    from omnispin.toolbox.params import ParameterError

    with pytest.raises(ParameterError) as info:
        region_of_attraction(design, reference, **{"n_samples": 4, **bad})
    assert info.value.field == field


def test_hand_launch_flies_the_given_blocks(design, reference):
    """The controller and estimator given are flown: the MPC with the extended filter keeps a
    throw the clipped LQR with the Kalman filter (4.49) loses, and with the LQR's own blocks
    given explicitly the flight is the default one, bit for bit."""
    from omnispin.toolbox.monospinner import ConstantGainEKF, LQRController, MPCController

    throw = {"rate_fraction": 0.5, "tilt_deg": 35.0, "duration": 10.0}
    lqr = fl.hand_launch(design, reference, **throw)
    mpc = fl.hand_launch(design, reference, **throw, controller=MPCController(design),
                         estimator=ConstantGainEKF(design, reference))  # fmt: skip
    assert not lqr.recovered and mpc.recovered
    explicit = fl.hand_launch(design, reference, **throw, controller=LQRController(design))
    np.testing.assert_array_equal(explicit.flight.plant, lqr.flight.plant)


def test_takeoff_flies_the_given_controller(design, reference):
    from omnispin.toolbox.monospinner import LQRController

    heavy = reference.replace(mass=reference.mass * 1.01)
    integral = fl.takeoff(design, heavy, end_time=17.0, integral_weight=0.3)
    given = fl.takeoff(design, heavy, end_time=17.0,
                       controller=LQRController.with_integral(design, 0.3))  # fmt: skip
    np.testing.assert_array_equal(given.flight.plant, integral.flight.plant)
    with pytest.raises(ParameterError, match="integral_weight: .*not both"):
        fl.takeoff(design, heavy, integral_weight=0.3, controller=LQRController(design))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"rate_fraction": 1.0}, "rate_fraction"), ({"rate_fraction": -1.5}, "rate_fraction"),
     ({"tilt_deg": 90.0}, "tilt_deg"), ({"tilt_deg": -1.0}, "tilt_deg"),
     ({"duration": 1.0}, "duration"), ({"height": float("nan")}, "height")],
)  # fmt: skip
def test_hand_launch_names_a_throw_out_of_range(design, reference, kwargs, field):
    with pytest.raises(ParameterError, match=f"^{field}: "):
        fl.hand_launch(design, reference, **kwargs)


def test_takeoff_names_an_end_before_the_step_settles(design, reference):
    with pytest.raises(ParameterError, match="^end_time: must be at least 17 s"):
        fl.takeoff(design, reference, end_time=16.0)


def test_flight_summary_counts_the_saturated_commands(design, reference):
    result = fl.hand_launch(design, reference, duration=3.0)
    summary = fl.flight_summary(result, design)
    f_com = result.flight.f_com[1:, 0]
    on_bound = np.isclose(f_com, 0.0) | np.isclose(f_com, design.max_thrust)
    assert summary["thrust_saturated_fraction"] == pytest.approx(on_bound.mean())
    assert 0.0 < summary["thrust_saturated_fraction"] < 1.0
    assert summary["max_distance_m"] >= summary["final_position_error_m"]
    assert summary["duration_s"] == pytest.approx(3.0)
