"""The mismatch presets and the measured wrench."""

import casadi as ca
import numpy as np
from omnispin.solvers.allocation import pinv_allocation
from omnispin.symbolic.omav import ACTUATORS
from omnispin.symbolic.omav_plant import MISMATCH_PARAMETERS, true_actuation_map
from omnispin.toolbox.omav import simulate, trajectory
from omnispin.toolbox.omav.calibration import mismatch_signature
from omnispin.toolbox.omav.measured_wrench import measured_wrench
from omnispin.toolbox.omav.params import MISMATCH_PRESETS
from omnispin.toolbox.omav.plant import DefaultMismatch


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


def test_partb2_preset_varies_with_the_command_and_keeps_the_torque_authority(omav):
    """``partb2``: no constant yaw bias; along the pitching flight its torque mismatch about the
    moving axis (y) and about z varies more, relative to its mean, than the ``default``'s
    (less of it is a constant offset); and its static torque gain is close to the identity
    (the map the compensation inverts is not near singular, whatever a learned model says)."""
    default = mismatch_signature(omav, MISMATCH_PRESETS["default"], draws=4)
    partb2 = mismatch_signature(omav, MISMATCH_PRESETS["partb2"], draws=4)
    assert partb2["torque_mean_N_m"][2] < 0.5 * default["torque_mean_N_m"][2]
    relative = [np.array(s["draw0"]["torque_std_N_m"]) / np.array(s["draw0"]["torque_mean_N_m"])
                for s in (default, partb2)]  # fmt: skip
    assert np.all(relative[1][1:] > 2 * relative[0][1:]), relative

    vehicle = omav.replace(mismatch=MISMATCH_PRESETS["partb2"])
    c = MISMATCH_PARAMETERS.split(DefaultMismatch(vehicle, seed=0).casadi_block().params)
    w = ca.SX.sym("W", 6)
    u = pinv_allocation()(w, vehicle.vector())[0]
    wrench = true_actuation_map()(u[ACTUATORS["f"]], u[ACTUATORS["alpha"]] + c["servo_offsets"],
                                  c["thrust_factors"], c["interference_gain"], c["vehicle"])
    gain = ca.Function("gain", [w], [ca.jacobian(wrench[3:], w[3:])])
    weight = vehicle.mass * vehicle.gravity
    for tilt in np.deg2rad([0.0, 15.0, 30.0]):  # the body force of a hover at that roll
        command = np.array([0.0, weight * np.sin(tilt), weight * np.cos(tilt), 0.1, -0.1, 0.05])
        sigma = np.linalg.svd(np.array(gain(command)), compute_uv=False)
        assert 0.8 < sigma[-1] <= sigma[0] < 1.2, (tilt, sigma)


def test_partb2_static_preset_is_a_function_of_the_command_alone(omav):
    """``partb2-static``: the same command gives the same wrench whatever came before it (no
    lag, no backlash; tilt changes within one step of the servos' rate limit), where
    ``partb2`` remembers its history; its static imperfections are ``partb2``'s."""
    rng = np.random.default_rng(4)
    u_hover = np.array(pinv_allocation()(
        [0.0, 0.0, omav.mass * omav.gravity, 0, 0, 0], omav.vector())[0]).ravel()
    commands = [u_hover + np.r_[rng.normal(0, 1.0, 12), rng.uniform(-0.008, 0.008, 6)]
                for _ in range(3)]  # fmt: skip
    assert 0.016 < omav.tilt_rate_max * 0.004  # the largest tilt change above is in reach
    x = np.zeros(13)
    produced = {}
    for name in ("partb2", "partb2-static"):
        plant = DefaultMismatch(omav.replace(mismatch=MISMATCH_PRESETS[name]), seed=1)
        block = plant.casadi_block()
        wrenches = []
        for before in (commands[0], commands[2]):  # two histories, then the same command
            _, state = block.function(before, x, 0.004, block.state0, block.params)
            wrench, _ = block.function(commands[1], x, 0.004, state, block.params)
            wrenches.append(np.array(wrench).ravel())
        produced[name] = wrenches
    static = MISMATCH_PRESETS["partb2-static"]
    assert static.interference_gain == MISMATCH_PRESETS["partb2"].interference_gain > 0
    np.testing.assert_allclose(*produced["partb2-static"], rtol=0, atol=1e-12)
    assert np.max(np.abs(produced["partb2"][0] - produced["partb2"][1])) > 1e-3
