import numpy as np
import pytest
from omnispin.toolbox.omav.control import (
    Estimate,
    GeometricController,
    Reference,
    attitude_error,
    matrix_to_quaternion,
    quaternion_to_matrix,
    rate_error,
)
from omnispin.toolbox.omav.trajectories import (
    excited,
    figure8_amplitude,
    pitch_period,
    trajectory,
)
from scipy.spatial.transform import Rotation


def test_rate_error_is_the_derivative_of_attitude_error(rng):
    """To first order e_omega = d e_R / dt (the property below (5.7))."""
    rot_d = Rotation.random(random_state=1).as_matrix()
    rot = rot_d @ Rotation.from_rotvec([1e-4, -2e-4, 1.5e-4]).as_matrix()
    omega, omega_d = rng.standard_normal(3), rng.standard_normal(3)
    h = 1e-6
    rot_next = rot @ Rotation.from_rotvec(omega * h).as_matrix()
    rot_d_next = rot_d @ Rotation.from_rotvec(omega_d * h).as_matrix()
    derivative = (attitude_error(rot_next, rot_d_next) - attitude_error(rot, rot_d)) / h
    # the deviation is second order: |e_R| |omega| ~ 1e-3
    np.testing.assert_allclose(derivative, rate_error(rot, omega, rot_d, omega_d), atol=2e-3)
    assert np.linalg.norm(derivative + rate_error(rot, omega, rot_d, omega_d)) > 0.1


def test_quaternion_conversion_round_trips():
    for seed in range(10):
        rot = Rotation.random(random_state=seed).as_matrix()
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(rot)), rot, atol=1e-12)


def test_controller_on_reference_outputs_feedforward_wrench(omav):
    ref = trajectory("figure8").sample(1.7)
    ctrl = GeometricController(omav)
    wrench = ctrl(ref, Estimate(ref.position, ref.velocity, ref.rotation, ref.omega), 0.004)
    force_e = omav.mass * (ref.acceleration + [0, 0, omav.gravity])
    np.testing.assert_allclose(wrench[:3], ref.rotation.T @ force_e, atol=1e-12)
    inertia = omav.inertia
    torque = inertia @ ref.omega_dot + np.cross(ref.omega, inertia @ ref.omega)
    np.testing.assert_allclose(wrench[3:], torque, atol=1e-12)


def test_attitude_error_dynamics_follow_the_second_order_law(omav):
    """With the desired wrench applied exactly, e_R obeys (5.7) (integral off)."""
    from omnispin.toolbox.omav.control import ControllerGains

    gains = ControllerGains(attitude_integral_gain=0.0)
    ctrl = GeometricController(omav, gains)
    still = Reference(np.zeros(3), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
    rot = Rotation.from_rotvec([0.02, 0.0, 0.0]).as_matrix()
    wrench = ctrl(still, Estimate(np.zeros(3), np.zeros(3), rot, np.zeros(3)), 0.004)
    alpha = np.linalg.solve(omav.inertia, wrench[3:])
    np.testing.assert_allclose(alpha[0], -(3.5**2) * attitude_error(rot, np.eye(3))[0], rtol=1e-12)


@pytest.mark.parametrize("name", ["figure8", "tilt-sweep", "pitch-excited"])
def test_trajectory_rates_match_finite_differences(name):
    traj = excited(trajectory("pitch")) if name == "pitch-excited" else trajectory(name)
    h = 1e-6
    for t in (0.3, 2.9, 7.1):
        a, b = traj.sample(t), traj.sample(t + h)
        omega_fd = Rotation.from_matrix(a.rotation.T @ b.rotation).as_rotvec() / h
        np.testing.assert_allclose(omega_fd, a.omega, atol=1e-4)
        np.testing.assert_allclose((b.omega - a.omega) / h, a.omega_dot, atol=1e-4)
        np.testing.assert_allclose((b.position - a.position) / h, a.velocity, atol=1e-5)


def test_trajectories_reach_the_thesis_angles():
    ts = np.linspace(0.0, trajectory("figure8").duration_s, 3001)
    tilts = [np.degrees(np.arccos(trajectory("figure8").sample(t).rotation[2, 2])) for t in ts]
    assert abs(max(tilts) - 63.0) < 0.05
    pitch = trajectory("pitch")
    ts = np.linspace(0.0, pitch.duration_s, 3001)
    samples = [pitch.sample(t) for t in ts]
    angles = [np.degrees(np.arcsin(-s.rotation[2, 0])) for s in samples]
    assert abs(max(angles) - 60.0) < 0.01 and abs(angles[-1]) < 1e-9
    assert abs(max(np.abs(s.omega_dot[1]) for s in samples) - 1.0) < 1e-3
    assert pitch_period(np.pi / 3, 1.0) > 0 and 0 < figure8_amplitude(63.0) < np.radians(63)
    for name, limit in (("attitude8", 26.0), ("attitude8-wide", 43.0)):
        traj = trajectory(name)
        ts = np.linspace(0.0, traj.duration_s, 2001)
        euler = np.array(
            [
                Rotation.from_matrix(traj.sample(t).rotation).as_euler("ZYX", degrees=True)
                for t in ts
            ]
        )
        assert abs(np.max(np.abs(euler[:, 2])) - limit) < 0.01  # roll
        assert abs(np.max(np.abs(euler[:, 1])) - limit) < 0.01  # pitch
        np.testing.assert_allclose(traj.sample(3.0).position, 0.0)


def test_pitching_reference_is_twice_continuously_differentiable():
    """Angle, rate and angular acceleration have no jumps (minimum-jerk segments)."""
    pitch = trajectory("pitch")
    h = 1e-4
    for t0 in (1.0, 1.0 + 0.5 * (pitch.duration_s - 2.0), pitch.duration_s - 1.0):
        before, after = pitch.sample(t0 - h), pitch.sample(t0 + h)
        assert abs(after.omega_dot[1] - before.omega_dot[1]) < 1e-3
        assert abs(after.omega[1] - before.omega[1]) < 1e-6
    ts = np.linspace(0.0, pitch.duration_s, 20001)
    accel = np.array([pitch.sample(t).omega_dot[1] for t in ts])
    assert np.max(np.abs(np.diff(accel))) < 1e-2  # no jump anywhere on the grid


def test_training_trajectories_reach_their_tilts():
    sweep = trajectory("tilt-sweep")
    ts = np.linspace(0.0, sweep.duration_s, 4001)
    tilts = [np.degrees(np.arccos(sweep.sample(t).rotation[2, 2])) for t in ts]
    assert abs(max(tilts) - 70.0) < 0.05
    step = trajectory("roll-step")
    assert np.degrees(np.arccos(step.sample(0.99).rotation[2, 2])) < 1e-9
    assert abs(np.degrees(np.arccos(step.sample(1.01).rotation[2, 2])) - 40.0) < 1e-9
    base, shaken = trajectory("pitch"), excited(trajectory("pitch"))
    angle = Rotation.from_matrix(base.sample(2.0).rotation.T @ shaken.sample(2.0).rotation)
    assert 0.0 < np.linalg.norm(angle.as_rotvec()) < np.sqrt(3) * 0.06 + 1e-12


def test_geometric_controller_takes_the_signals_as_objects_or_vectors(omav):
    from omnispin.symbolic.errors import ParameterError

    rng = np.random.default_rng(3)
    reference = Reference.from_vector(np.r_[rng.normal(size=9), np.eye(3).ravel(),
                                            rng.normal(size=12)])  # fmt: skip
    estimate = Estimate.from_vector(np.r_[rng.normal(size=6), np.eye(3).ravel(),
                                          rng.normal(size=3)])  # fmt: skip
    objects = GeometricController(omav)(reference, estimate, 0.004)
    vectors = GeometricController(omav)(reference.vector(), estimate.vector(), 0.004)
    np.testing.assert_array_equal(objects, vectors)
    with pytest.raises(ParameterError, match=r"^estimate: must have 18 entries \(got 3\)"):
        GeometricController(omav)(reference, np.zeros(3), 0.004)
