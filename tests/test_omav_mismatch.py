"""The mismatch presets and the measured wrench."""

import numpy as np
import pytest
from omnispin.toolbox.omav import OmavParams, simulate, trajectory
from omnispin.toolbox.omav.calibration import mismatch_signature
from omnispin.toolbox.omav.measured_wrench import measured_wrench
from omnispin.toolbox.omav.params import MISMATCH_PRESETS


@pytest.fixture(scope="module")
def omav():
    return OmavParams.reference()


def test_default_preset_has_the_thesis_signature_and_severe_does_not(omav):
    """Table 5.1: torque mismatch largest about body z, force error small (section 6.1)."""
    default = mismatch_signature(omav, MISMATCH_PRESETS["default"], draws=4)
    torque = np.array(default["torque_mean_N_m"])
    assert torque[2] > 1.5 * max(torque[0], torque[1])
    assert 0.3 < torque[2] < 0.7 and np.all(torque[:2] > 0.1)
    assert max(default["force_mean_N"]) < 1.0  # under 2.5 % of the 39 N weight
    severe = mismatch_signature(omav, MISMATCH_PRESETS["severe"], draws=4)
    assert severe["force_mean_N"][2] > 3.0 and severe["torque_mean_N_m"][2] < torque[2] / 2


def test_measured_wrench_recovers_the_true_wrench(omav):
    log = simulate(omav, trajectory("pitch"), plant="default", duration_s=4.0)
    measured = measured_wrench(log, omav)
    error = np.abs(measured.wrench_meas - measured.wrench_true).mean(axis=0)
    assert np.all(error[3:] < 0.03) and np.all(error[:3] < 0.1)
    # raw gyro differences are far noisier than the mismatch's torque differences
    dt = float(np.median(np.diff(log.t)))
    raw = np.diff(log.omega_meas, axis=0) / dt @ omav.inertia.T
    clean = np.diff(log.state[:, 10:13], axis=0) / dt @ omav.inertia.T
    assert np.mean(np.abs(raw - clean)) > 5 * np.mean(error[3:])
    assert np.allclose(measured.residual(), measured.wrench_meas - measured.wrench_cmd)
