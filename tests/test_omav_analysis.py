"""The Omav's analysis: hover linearisation, controllability and the wrench envelope.

Checked against finite differences of the nonlinear model, python-control's controllability
matrix, hand-derived envelope values of the hexagon and the NLP allocation (another
formulation of the same bounds in the 18 actuators).
"""

import json
import math

import control
import numpy as np
import pytest
from omnispin.solvers.allocation import NLPAllocator, actuation
from omnispin.solvers.wrench_envelope import max_wrench_along, sphere_directions
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import (
    ERROR_STATE,
    STATE,
    actuation_map,
    hover_linearization,
    rigid_body,
)
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.omav.analysis import (
    analysis_summary,
    analyze,
    force_envelope,
    hover_allocation,
    hover_attitude,
    hover_wrench,
    linearize,
    torque_in_hover,
)
from omnispin.toolbox.omav.control import quaternion_to_matrix
from omnispin.toolbox.omav.params import OmavParams
from scipy.spatial.transform import Rotation

REFERENCE = OmavParams.reference()
#: Rolled by 60 degrees about x, then pitched by 30 degrees: a hover the thesis's figure-8 passes.
TILTED = Rotation.from_euler("XY", [60.0, 30.0], degrees=True).as_quat(scalar_first=True)


def _rigid_body_deviation(params, q_bar, u_bar, e, d_wrench):
    """The error-state derivative by the nonlinear model, the attitude by the exponential map.

    The linearisation uses another chart (``(1, phi/2)`` normalised); to first order both are
    ``R(q_bar) (I + [phi x])``, so the finite-difference Jacobians must agree with its AD.
    """
    parts = ERROR_STATE.split(e)
    rot_bar = Rotation.from_quat(q_bar, scalar_first=True)
    q = (rot_bar * Rotation.from_rotvec(parts["phi"])).as_quat(scalar_first=True)
    x = STATE.pack(p=parts["p"], v=parts["v"], q=q, omega=parts["omega"])
    wrench = actuation(u_bar, params) + d_wrench
    x_dot = STATE.split(np.asarray(rigid_body()(x, wrench, np.zeros(6), params.vector())).ravel())
    return ERROR_STATE.pack(p=x_dot["p"], v=x_dot["v"], phi=parts["omega"], omega=x_dot["omega"])


@pytest.mark.parametrize("q_bar", [np.array([1.0, 0.0, 0.0, 0.0]), TILTED], ids=["level", "tilted"])
def test_the_linearisation_equals_finite_differences_of_the_nonlinear_model(q_bar):
    hover = hover_allocation(REFERENCE, q_bar)
    assert hover.status == "exact"
    lin = linearize(REFERENCE, hover.u, q_bar)
    zero = np.zeros(12)
    np.testing.assert_allclose(
        _rigid_body_deviation(REFERENCE, q_bar, hover.u, zero, np.zeros(6)), 0.0, atol=1e-9
    )  # the hover solution is an equilibrium of the nonlinear model
    h = 1e-6
    a_fd = np.column_stack([
        (_rigid_body_deviation(REFERENCE, q_bar, hover.u, h * e, np.zeros(6))
         - _rigid_body_deviation(REFERENCE, q_bar, hover.u, -h * e, np.zeros(6))) / (2 * h)
        for e in np.eye(12)
    ])  # fmt: skip
    b_fd = np.column_stack([
        (_rigid_body_deviation(REFERENCE, q_bar, hover.u, zero, h * e)
         - _rigid_body_deviation(REFERENCE, q_bar, hover.u, zero, -h * e)) / (2 * h)
        for e in np.eye(6)
    ])  # fmt: skip
    np.testing.assert_allclose(lin.A, a_fd, atol=1e-6)
    np.testing.assert_allclose(lin.B, b_fd, atol=1e-6)
    h_fd = np.column_stack([
        (actuation(hover.u + h * e, REFERENCE) - actuation(hover.u - h * e, REFERENCE)) / (2 * h)
        for e in np.eye(18)
    ])  # fmt: skip
    np.testing.assert_allclose(lin.H, h_fd, atol=1e-6)
    np.testing.assert_allclose(lin.B_u, lin.B @ lin.H, atol=1e-12)
    np.testing.assert_allclose(lin.W_bar, hover_wrench(REFERENCE, q_bar), atol=1e-12)


def test_the_hover_wrench_carries_the_weight_along_the_body_vertical():
    rot = quaternion_to_matrix(TILTED)
    expected = REFERENCE.mass * REFERENCE.gravity * rot.T @ [0.0, 0.0, 1.0]
    np.testing.assert_allclose(hover_wrench(REFERENCE, TILTED)[:3], expected, atol=1e-12)
    np.testing.assert_allclose(hover_wrench(REFERENCE, TILTED)[3:], 0.0, atol=1e-12)


def test_controllability_agrees_with_python_control():
    analysis = analyze(REFERENCE, resolution_deg=45.0)
    lin = analysis.linearization
    for b, verdict in ((lin.B, analysis.wrench_pbh), (lin.B_u, analysis.actuator_pbh)):
        rank = np.linalg.matrix_rank(control.ctrb(lin.A, b))
        assert verdict.controllable == (rank == 12) and rank == 12
    # Without the thrusts only the tilts act: their Jacobian at zero tilt has rank 3 (lateral
    # force about the hexagon: two forces and the yaw torque), so the vertical and the roll
    # and pitch are out of reach and the PBH test must say so.
    tilts = lin.B_u[:, 12:]
    assert np.linalg.matrix_rank(lin.H[:, 12:]) == 3
    from omnispin.toolbox.controllability import pbh_test

    assert not pbh_test(lin.A, tilts).controllable
    assert np.linalg.matrix_rank(control.ctrb(lin.A, tilts)) < 12


def test_the_force_envelope_has_the_hexagons_values():
    weight = REFERENCE.mass * REFERENCE.gravity
    up = max_wrench_along(REFERENCE, np.r_[0.0, 0.0, 1.0, np.zeros(3)])
    down = max_wrench_along(REFERENCE, np.r_[0.0, 0.0, -1.0, np.zeros(3)])
    assert up.scale == pytest.approx(12 * REFERENCE.thrust_max, rel=1e-7)
    assert down.scale == pytest.approx(12 * REFERENCE.thrust_max, rel=1e-7)
    # Along an arm (azimuth 0) four arms push with cos 30 deg of their 16 N, the two along it
    # idle; between two arms (azimuth 30 deg) all six push, with 1, 1/2 and 1/2 of it, in pairs
    # whose yaw torques cancel: 16 (1 + 1 + 4 / 2) = 64 N.
    along = max_wrench_along(REFERENCE, np.r_[1.0, 0.0, 0.0, np.zeros(3)])
    between = max_wrench_along(
        REFERENCE, np.r_[math.cos(math.pi / 6), math.sin(math.pi / 6), 0.0, np.zeros(3)]
    )
    arm = 2 * REFERENCE.thrust_max
    assert along.relaxed_scale == pytest.approx(4 * arm * math.cos(math.pi / 6), rel=1e-7)
    assert between.relaxed_scale == pytest.approx(4 * arm, rel=1e-7)
    # Keeping the two idle arms at the idle thrust costs little, and every bound holds.
    assert along.relaxed_scale - 0.02 < along.scale <= along.relaxed_scale
    assert np.all(along.arm_thrust >= 2 * REFERENCE.thrust_min - 1e-6)
    assert np.all(along.arm_thrust <= arm + 1e-6)
    envelope = force_envelope(REFERENCE, resolution_deg=30.0)
    assert envelope.minimum[0] == pytest.approx(along.scale, rel=1e-6)
    assert envelope.hovers_at_any_attitude and envelope.minimum[0] > weight


@pytest.mark.parametrize("seed", [0, 1])
def test_the_nlp_allocation_achieves_the_envelope_and_not_more(seed):
    rng = np.random.default_rng(seed)
    weight = np.r_[0.0, 0.0, REFERENCE.mass * REFERENCE.gravity, np.zeros(3)]
    cases = [(np.r_[d / np.linalg.norm(d), np.zeros(3)], np.zeros(6))
             for d in rng.normal(size=(3, 3))]  # fmt: skip
    cases += [(np.r_[np.zeros(3), d / np.linalg.norm(d)], weight) for d in rng.normal(size=(3, 3))]
    for direction, base in cases:
        point = max_wrench_along(REFERENCE, direction, base=base)
        assert point.success
        np.testing.assert_allclose(
            actuation(_actuators(point.decomposed), REFERENCE), base + point.scale * direction,
            atol=1e-6,
        )  # fmt: skip
        # The allocation NLP in the actuators (thrusts, tilts; every bound exact, equal split).
        inside = _nlp(base + 0.98 * point.scale * direction)
        outside = _nlp(base + 1.02 * point.relaxed_scale * direction)
        assert inside.status == "exact"
        assert outside.status == "saturated"


def _nlp(wrench):
    return NLPAllocator(REFERENCE, equal_split=True)(wrench)


def _actuators(v):
    pairs = v.reshape(6, 2)
    thrust = np.hypot(pairs[:, 0], pairs[:, 1])
    return np.r_[np.repeat(thrust / 2, 2), np.arctan2(pairs[:, 1], pairs[:, 0])]


def test_torque_in_hover_is_what_the_nlp_allocation_reaches():
    torque = torque_in_hover(REFERENCE)
    weight = hover_wrench(REFERENCE)
    for k, axis in enumerate("xyz"):
        for sign, name in ((-1.0, "negative"), (1.0, "positive")):
            scale = torque[axis][name].scale
            assert scale > 1.0
            wrench = weight.copy()
            wrench[3 + k] = sign * 0.98 * scale
            assert _nlp(wrench).status == "exact"
            wrench[3 + k] = sign * 1.02 * torque[axis][name].relaxed_scale
            assert _nlp(wrench).status == "saturated"


def test_the_hover_fraction_agrees_with_uniform_samples_of_the_sphere():
    heavy = REFERENCE.replace(mass=7.0)  # 68.7 N: more than sideways, less than up or down
    envelope = force_envelope(heavy, resolution_deg=10.0)
    assert not envelope.hovers_at_any_attitude
    rng = np.random.default_rng(3)
    samples = rng.normal(size=(300, 3))
    samples /= np.linalg.norm(samples, axis=1, keepdims=True)
    carried = [max_wrench_along(heavy, np.r_[d, np.zeros(3)]).scale >= envelope.weight_N
               for d in samples]  # fmt: skip
    # 300 samples: a standard error of 0.03 on a fraction near one half.
    assert envelope.hover_fraction == pytest.approx(np.mean(carried), abs=0.09)
    assert 0.3 < envelope.hover_fraction < 0.7


def test_hover_at_any_attitude_is_an_exact_allocation_and_an_equilibrium():
    q = Rotation.from_euler("XY", [90.0, 45.0], degrees=True).as_quat(scalar_first=True)
    hover = hover_allocation(REFERENCE, q)
    assert hover.status == "exact"
    x = STATE.pack(p=np.zeros(3), v=np.zeros(3), q=q, omega=np.zeros(3))
    wrench = np.asarray(actuation_map()(hover.u, REFERENCE.vector())).ravel()
    x_dot = np.asarray(rigid_body()(x, wrench, np.zeros(6), REFERENCE.vector())).ravel()
    np.testing.assert_allclose(x_dot, 0.0, atol=1e-8)


def test_a_tilt_range_of_half_a_turn_cannot_push_down_and_a_wider_one_is_refused():
    half = REFERENCE.replace(tilt_min=-math.pi / 2, tilt_max=math.pi / 2)
    down = max_wrench_along(half, np.r_[0.0, 0.0, -1.0, np.zeros(3)])
    assert down.relaxed_scale == pytest.approx(0.0, abs=1e-6)
    assert max_wrench_along(half, np.r_[0.0, 0.0, 1.0, np.zeros(3)]).scale == pytest.approx(96.0)
    wide = REFERENCE.replace(tilt_min=-2.0, tilt_max=2.0)
    with pytest.raises(ParameterError, match="actuators.tilt_max_rad"):
        max_wrench_along(wide, np.r_[1.0, 0.0, 0.0, np.zeros(3)])


def test_bad_directions_and_grids_are_named():
    with pytest.raises(ValueError, match="direction"):
        max_wrench_along(REFERENCE, np.zeros(6))
    with pytest.raises(ValueError, match="resolution_deg"):
        sphere_directions(7.0)
    assert hover_linearization().name() == "omav_hover_linearization"


def test_cli_json_equals_the_summary_and_writes_the_figure(capsys, tmp_path):
    assert main(["omav", "analyze", "--resolution-deg", "30", "--json", "--out",
                 str(tmp_path)]) == 0  # fmt: skip
    printed = json.loads(capsys.readouterr().out)
    summary = analysis_summary(analyze(REFERENCE, resolution_deg=30.0))
    assert printed == json.loads(json.dumps(summary))
    assert printed["wrench_controllable"] and printed["actuation_rank"] == 6
    assert (tmp_path / "omav_analysis.png").read_bytes()[1:4] == b"PNG"
    assert main(["omav", "analyze", "--resolution-deg", "30"]) == 0
    text = capsys.readouterr().out
    assert "hovers at any attitude             yes" in text


@pytest.mark.parametrize("value", ["7", "0", "-10", "180", "1e308", "nan"])
def test_cli_names_a_bad_resolution(capsys, value):
    assert main(["omav", "analyze", "--resolution-deg", value]) == 2
    err = capsys.readouterr().err
    assert "--resolution-deg: must divide 90" in err and "Traceback" not in err


def test_cli_analyses_the_hover_at_a_roll_and_a_pitch(capsys):
    assert main(["omav", "analyze", "--resolution-deg", "45", "--roll-deg", "63",
                 "--pitch-deg", "20", "--json"]) == 0  # fmt: skip
    printed = json.loads(capsys.readouterr().out)
    q = hover_attitude(math.radians(63.0), math.radians(20.0))
    expected = analysis_summary(analyze(REFERENCE, resolution_deg=45.0, q_bar=q))
    assert printed == json.loads(json.dumps(expected))
    rot = quaternion_to_matrix(np.array(printed["hover"]["attitude_quaternion"]))
    weight = REFERENCE.mass * REFERENCE.gravity
    np.testing.assert_allclose(printed["hover"]["wrench"][:3], weight * rot.T @ [0, 0, 1.0],
                               atol=1e-6)  # fmt: skip
    # The trajectories' roll and pitch: R = R_ypr(roll, pitch, 0)^T tilts e_z by both.
    assert rot[2, 2] == pytest.approx(math.cos(math.radians(63.0)) * math.cos(math.radians(20.0)))
    assert main(["omav", "analyze", "--roll-deg", "nan"]) == 2
    assert "--roll-deg" in capsys.readouterr().err


def test_the_feedforward_wrench_flies_the_reference_open_loop():
    """Integrated by the rigid body (5.1), the feedforward wrench reproduces the reference."""
    from omnispin.symbolic.omav import rk4_step
    from omnispin.toolbox.omav import trajectory
    from omnispin.toolbox.omav.control import attitude_error
    from omnispin.toolbox.omav.simulation import initial_state

    reference = trajectory("figure8")
    dt, steps = 0.001, 1500
    t = np.arange(steps) * dt
    wrench = reference.feedforward_wrench(REFERENCE, t + dt / 2)  # held at the step's middle
    step = rk4_step()
    x = initial_state(reference)
    for k in range(steps):
        x = np.asarray(step(x, wrench[k], np.zeros(6), REFERENCE.vector(), dt)).ravel()
    end = reference.sample(steps * dt)
    state = STATE.split(x)
    assert np.linalg.norm(state["p"] - end.position) < 1e-5  # 1 % more torque: 8e-3
    assert np.linalg.norm(attitude_error(quaternion_to_matrix(state["q"]), end.rotation)) < 1e-5


def test_trajectory_demand_against_the_bounds():
    from omnispin.toolbox.omav import trajectory
    from omnispin.toolbox.omav.analysis import trajectory_demand, trajectory_summary

    eight = trajectory_demand(REFERENCE, trajectory("figure8"), margin_every=50)
    assert eight.within_bounds
    np.testing.assert_allclose(
        np.array([actuation(u, REFERENCE) for u in eight.u[::100]]), eight.wrench[::100],
        atol=1e-9,
    )  # the allocation achieves the feedforward wrench  # fmt: skip
    k = int(np.argmin(eight.margin))
    wrench = eight.wrench[50 * k]
    assert _nlp(0.98 * eight.margin[k] * wrench).status == "exact"
    assert _nlp(1.02 * eight.margin[k] * wrench).status == "saturated"
    # A step of 40 degrees asks the servos for a jump: beyond their rate.
    step = trajectory_summary(trajectory_demand(REFERENCE, trajectory("roll-step"),
                                                margin_every=100))  # fmt: skip
    assert not step["within_bounds"]
    assert step["tilt_rate_max_rad_s"] > REFERENCE.tilt_rate_max
    assert step["tilt_rate_max_at_s"] == pytest.approx(1.0, abs=0.01)
    slow = REFERENCE.replace(tilt_rate_max=2.0)  # the figure-8 asks 3.2 rad/s
    assert not trajectory_demand(slow, trajectory("figure8"), margin_every=300).within_bounds


def test_cli_reports_the_trajectory(capsys):
    from omnispin.toolbox.omav import trajectory
    from omnispin.toolbox.omav.analysis import trajectory_demand, trajectory_summary

    assert main(["omav", "analyze", "--resolution-deg", "45", "--trajectory", "pitch",
                 "--json"]) == 0  # fmt: skip
    printed = json.loads(capsys.readouterr().out)
    expected = trajectory_summary(trajectory_demand(REFERENCE, trajectory("pitch")))
    assert printed["trajectory"] == json.loads(json.dumps(expected))
    assert main(["omav", "analyze", "--resolution-deg", "45", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["trajectory"] is None
