"""The vehicle flown is not the one modelled: ``true_params`` drives the rigid body and plant."""

import json

import numpy as np
import pytest
from omnispin.symbolic.omav import WRENCH
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.omav import (
    OmavParams,
    SimulationConfig,
    simulate,
    simulate_batch,
    trajectory,
)
from omnispin.toolbox.params import ParameterError

OMAV = OmavParams.reference()
HEAVY = OMAV.replace(mass=1.1 * OMAV.mass)


def test_the_accelerometer_reads_the_true_vehicles_specific_force():
    """Without accelerometer noise, on the nominal plant (the wrench held over each control
    period), the IMU's specific force is the plant's force over the *flown* vehicle's mass,
    10 % less than over the model's."""
    config = SimulationConfig(accel_noise_m_s2=0.0)
    log = simulate(OMAV, trajectory("pitch"), config=config, duration_s=1.0, true_params=HEAVY)
    force = log.wrench_true[:-1, WRENCH["F"]]
    np.testing.assert_allclose(log.accel_meas[1:], force / HEAVY.mass, rtol=1e-12, atol=1e-12)
    assert not np.allclose(log.accel_meas[1:], force / OMAV.mass, rtol=0.05)


def test_the_heavier_vehicle_flies_its_own_flight_in_both_loops():
    """The modelled vehicle passed as the flown one changes nothing; the heavier one sags
    below the reference (the controller asks for the model's weight); the compiled batch
    flies the Python loop's flight, on the default plant (built from the flown vehicle) too."""
    pitch = trajectory("pitch")
    same = simulate(OMAV, pitch, duration_s=1.0, true_params=OMAV)
    assert np.array_equal(same.state, simulate(OMAV, pitch, duration_s=1.0).state)
    heavy = simulate(OMAV, pitch, duration_s=1.0, true_params=HEAVY)
    assert heavy.position_error()[-50:, 2].mean() < -0.02 < -abs(same.position_error()[:, 2]).max()
    for plant in ("nominal", "default"):
        python = simulate(OMAV, pitch, plant=plant, duration_s=1.0, true_params=HEAVY)
        batch = simulate_batch(OMAV, pitch, plant=plant, duration_s=1.0, true_params=HEAVY)
        np.testing.assert_allclose(batch.state[0], python.state, atol=1e-9)
    with pytest.raises(ParameterError, match="true_params: must be OmavParams"):
        simulate(OMAV, pitch, duration_s=0.1, true_params="heavy")


def test_fly_plant_params_flies_the_other_vehicle(tmp_path, capsys):
    path = tmp_path / "heavy.toml"
    assert main(["omav", "params", "--set", f"vehicle.mass_kg={HEAVY.mass}", "--out",
                 str(path)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["omav", "fly", "--trajectory", "pitch", "--duration", "1", "--plant-params",
                 str(path), "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    expected = simulate(OMAV, trajectory("pitch"), duration_s=1.0, true_params=HEAVY)
    assert out["plant_params"] == str(path)
    np.testing.assert_allclose(out["position_rms_m"][2],
                               np.sqrt(np.mean(expected.position_error()[:, 2] ** 2)), rtol=1e-9)


def test_a_mass_error_is_learned_as_force_mismatch():
    """Flown heavier than modelled on the nominal actuation, the IMU (read with the model's
    mass) measures ``m / m_true`` of the commanded force: the training data's force mismatch
    is ``(m / m_true - 1) W_cmd`` on average (the smoothing spreads each command's noise over
    its neighbours; no accelerometer noise here)."""
    from omnispin.toolbox.omav.mismatch_learning import training_data

    data = training_data(OMAV, trajectory("pitch"), plant="nominal", seeds=(0,),
                         config=SimulationConfig(accel_noise_m_s2=0.0), true_params=HEAVY)
    expected = (OMAV.mass / HEAVY.mass - 1.0) * data.wrench_cmd[:, WRENCH["F"]]
    error = np.abs(data.mismatch[:, WRENCH["F"]].mean(axis=0) - expected.mean(axis=0))
    assert np.all(error < 0.01) and abs(expected[:, 2].mean()) > 3.0  # [N]
