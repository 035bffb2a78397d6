"""Aerial sliding (Part C): contact model, impedance steady state, batching, policy export."""

import json

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.codegen import compile_shared
from omnispin.solvers.native import NativeFunction
from omnispin.symbolic.contact import (
    CONTACT,
    MAP,
    contact_force,
    contact_wrench,
    flat_map,
    index,
)
from omnispin.symbolic.impedance import STIFFNESS_AXES, variable_stiffness
from omnispin.symbolic.policy import network
from omnispin.toolbox.omav.control import quaternion_to_matrix
from omnispin.toolbox.params import ParameterError
from omnispin.toolbox.sliding import surfaces
from omnispin.toolbox.sliding.controllers import (
    ConstantGains,
    HandcraftedTeacher,
    StudentPolicy,
)
from omnispin.toolbox.sliding.learning import initial_weights, loss_and_gradient
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import (
    PRIVILEGED,
    SlidingBatch,
    Trajectory,
    env_vector,
    randomisation_factors,
    randomised_env,
)

SIZES = (6, 32, 32, 32, 2)


@pytest.fixture(scope="module")
def params():
    return SlidingParams.reference()


def contact_vector(stiffness=5000.0, damping=0.0, v_eps=0.01):
    c = dict(stiffness=stiffness, damping=damping, v_eps_min=v_eps, inverse_mass_tip=2.5,
             dt=1e-3, beta=0.5)
    return np.array([c[name] for name in CONTACT])


def rough_map(seed):
    return surfaces.rock_training(np.random.default_rng(seed), 1.0)


def test_friction_is_mu_times_normal_force_and_opposes_the_slip(rng):
    for seed in range(5):
        m = rough_map(seed)
        for _ in range(20):
            yz = rng.uniform([-0.3, 1.0], [0.3, 3.0])
            h, n, mu = (np.asarray(v).ravel() for v in _surface(yz, m))
            depth = rng.uniform(1e-4, 3e-3)
            p_c = np.r_[-h[0], yz] - depth * n  # inside the solid, along the normal
            n = np.asarray(_surface(p_c[1:3], m)[1]).ravel()  # the normal at C itself
            tangent = np.cross(n, rng.standard_normal(3))
            v_t = rng.uniform(0.05, 0.4) * tangent / np.linalg.norm(tangent)
            f, f_perp, f_par, pen, n_out, mu_out = (
                np.asarray(v).ravel() for v in contact_force()(p_c, v_t, m, contact_vector())
            )
            assert f_perp[0] > 0.0
            assert np.linalg.norm(f_par) == pytest.approx(mu[0] * f_perp[0], rel=1e-9)
            # opposes the slip: antiparallel to the tangential velocity
            assert np.dot(f_par, v_t) == pytest.approx(
                -np.linalg.norm(f_par) * np.linalg.norm(v_t), rel=1e-9
            )
            assert np.allclose(f, f_perp[0] * n + f_par)


def _surface(yz, m):
    from omnispin.symbolic.contact import surface

    return surface()(yz, m)


def test_normal_force_is_the_spring_and_vanishes_off_the_surface():
    m = flat_map(0.3)
    k = 4000.0
    out = contact_force()([0.002, 0.0, 1.0], [0.0, 0.0, 0.0], m, contact_vector(k, 1e4))
    assert float(out[1]) == pytest.approx(k * 0.002)  # no penetration rate: no damping
    off = contact_force()([-0.001, 0.0, 1.0], [0.5, 0.0, 0.2], m, contact_vector(k, 1e4))
    assert float(off[1]) == 0.0
    assert np.allclose(np.asarray(off[0]), 0.0)


def test_contact_torque_is_lever_cross_force(rng):
    m = rough_map(3)
    c = contact_vector(damping=2e4)
    for _ in range(20):
        q = rng.standard_normal(4) * np.array([1.0, 0.1, 0.1, 0.1]) + np.array([3.0, 0, 0, 0])
        q /= np.linalg.norm(q)
        lever = np.array([0.59, 0.0, 0.03]) + 0.02 * rng.standard_normal(3)
        rot = quaternion_to_matrix(q)
        tip = np.array([0.001, rng.uniform(-0.3, 0.3), rng.uniform(1.0, 3.0)])
        x = np.r_[tip - rot @ lever, rng.standard_normal(3) * 0.1, q, rng.standard_normal(3) * 0.2]
        w, f_perp, f_par, pen, n, mu, p_c = (
            np.asarray(v).ravel() for v in contact_wrench()(x, lever, m, c)
        )
        f_e = np.asarray(contact_force()(p_c, x[3:6] + rot @ np.cross(x[10:13], lever), m, c)[0])
        f_b = rot.T @ f_e.ravel()
        assert np.allclose(w[0:3], f_b, atol=1e-12)
        assert np.allclose(w[3:6], np.cross(lever, f_b), atol=1e-12)


def test_steady_contact_force_is_stiffness_times_penetration(params):
    """(7.10): on a frictionless wall the normal force settles at m k_perp delta."""
    sp = params.replace(slide_speed=0.0, force_noise=0.0, gyro_noise=0.0)
    env = env_vector(sp, Trajectory(0.0, 1.0, 1.0))
    batch = SlidingBatch(sp, 1)
    k_t = 12.0
    rollout = batch.rollout(env, flat_map(0.0), np.array([0]), int(8.0 / sp.control_period),
                            ConstantGains(sp, k_t, 50.0))
    force = rollout.series("normal_force")[-200:, 0]
    error = rollout.series("e_normal")[-200:, 0]  # steady error along the normal, about delta
    assert -np.mean(error) == pytest.approx(sp.penetration, rel=0.05)
    assert np.mean(force) == pytest.approx(-sp.mass * k_t * np.mean(error), rel=1e-3)


def test_batch_equals_single_instance_runs(params):
    sp = params.replace(approach_time=0.6, settle_time=0.2)
    rng = np.random.default_rng(5)
    envs = np.column_stack([randomised_env(sp, rng, Trajectory(0.1 * j, 1.0, 1.0))
                            for j in range(3)])
    maps = np.column_stack([surfaces.flat_training(rng, 1.0), surfaces.rock_training(rng, 1.0),
                            surfaces.step_training(rng, 1.0, 0.02)])
    seeds = np.array([11, 12, 13])
    steps = 300
    teacher = HandcraftedTeacher(sp)
    both = SlidingBatch(sp, 3).rollout(envs, maps, seeds, steps, teacher)
    single = SlidingBatch(sp, 1)
    for j in range(3):
        teacher.reset(1)
        one = single.rollout(envs[:, j], maps[:, j], seeds[j : j + 1], steps, teacher)
        assert np.array_equal(one.log[:, 0], both.log[:, j])
    assert np.max(both.series("normal_force")) > 0.0  # the runs reach the surface


def test_numpy_network_and_gradient_match_casadi(rng):
    theta = initial_weights(SIZES, rng)
    zn = rng.standard_normal((6, 7))
    y = rng.uniform(size=(2, 7))
    loss, grad = loss_and_gradient(theta, zn, y, SIZES)
    f = network()
    t = ca.SX.sym("t", theta.size)
    expr = sum(ca.sumsqr(f(zn[:, j], t) - y[:, j]) for j in range(7)) / 7
    ref = ca.Function("ref", [t], [expr, ca.gradient(expr, t)])
    loss_ad, grad_ad = ref(theta)
    assert loss == pytest.approx(float(loss_ad), rel=1e-12)
    assert np.allclose(grad, np.asarray(grad_ad).ravel(), rtol=1e-9, atol=1e-14)
    policy = StudentPolicy(theta, np.zeros(6), np.ones(6))
    assert np.allclose(policy(zn), np.asarray(f.map(7)(zn, theta)), atol=1e-14)


def test_exported_c_policy_equals_python_policy(tmp_path, rng):
    theta = initial_weights(SIZES, rng)
    policy = StudentPolicy(theta, rng.standard_normal(6), rng.uniform(0.5, 2.0, 6))
    source = policy.export_c(tmp_path, "sliding_policy_test")[0]
    library = compile_shared(
        source, tmp_path / "policy.so", ("-std=c99", "-Wall", "-Wextra", "-Werror")
    )
    function = policy.casadi("sliding_policy_test")
    native = NativeFunction(function, library)
    z = rng.standard_normal((6, 50)) * 3.0
    c_out = np.column_stack([native(z[:, j])[0].ravel() for j in range(50)])
    assert np.allclose(c_out, policy(z), rtol=1e-12, atol=1e-15)
    assert np.all((c_out > 0.0) & (c_out < 1.0))


def test_variable_stiffness_spans_the_ranges_on_the_normal_and_pitch_axes_only():
    k = np.arange(1.0, 7.0)
    k_min, k_max = np.array([2.0, 10.0]), np.array([50.0, 200.0])

    def adapted(action):
        return np.asarray(ca.DM(variable_stiffness(ca.DM(k), ca.DM(action), ca.DM(k_min),
                                                   ca.DM(k_max)))).ravel()  # fmt: skip

    others = [i for i, name in enumerate(STIFFNESS_AXES.names) if name not in ("x", "pitch")]
    x, pitch = STIFFNESS_AXES.index("x"), STIFFNESS_AXES.index("pitch")
    for action, expected in (([0.0, 1.0], (2.0, 200.0)), ([1.0, 0.0], (50.0, 10.0)),
                             ([0.25, 0.5], (2.0 + 0.25 * 48.0, 10.0 + 0.5 * 190.0))):
        out = adapted(action)
        assert (out[x], out[pitch]) == pytest.approx(expected, rel=1e-15)
        assert np.array_equal(out[others], k[others])


def test_saved_policy_loads_to_the_same_outputs_and_refuses_another_activation(tmp_path, rng):
    policy = StudentPolicy(initial_weights(SIZES, rng), rng.standard_normal(6),
                           rng.uniform(0.5, 2.0, 6))  # fmt: skip
    path = tmp_path / "policy.json"
    policy.save(path)
    z = rng.standard_normal((6, 20)) * 3.0
    assert np.array_equal(StudentPolicy.load(path)(z), policy(z))
    data = json.loads(path.read_text())
    data["leaky_slope"] = 0.2
    path.write_text(json.dumps(data))
    with pytest.raises(ParameterError, match="leaky_slope: must be"):
        StudentPolicy.load(path)


def test_teacher_softens_translation_and_stiffens_pitch_on_high_friction(params):
    teacher = HandcraftedTeacher(params)
    priv = np.zeros((len(PRIVILEGED), 2))
    priv[PRIVILEGED.index("mu")] = [0.1, 0.6]
    priv[PRIVILEGED.index("n_x")] = -1.0
    priv[PRIVILEGED.index("penetration")] = 0.001
    priv[PRIVILEGED.index("normal_force")] = 3.0
    a = teacher(np.zeros((6, 2)), priv)
    assert a[0, 1] < a[0, 0] and a[1, 1] > a[1, 0]


def test_surface_patches_have_their_friction_and_height():
    m = surfaces.step_evaluation(1.0, start=0.6, step=0.02)
    from omnispin.symbolic.contact import surface

    h_before, _, mu_before = surface()([0.0, 1.3], m)
    h_on, n_on, mu_on = surface()([0.0, 1.8], m)
    h_edge, n_edge, _ = surface()([0.0, 1.6], m)
    assert float(h_before) == 0.0 and float(h_on) == pytest.approx(0.02)
    assert float(mu_before) == 0.1 and float(mu_on) == 0.3
    assert float(n_edge[2]) < -0.5  # the step's face turns the normal against the slide
    assert m[index(MAP, "step_width")] == 0.02


@pytest.mark.parametrize(
    ("changes", "field"),
    [({"translational_gain_range": [20.0, 5.0]}, "controller.translational_gain_range_1_s2"),
     ({"delay": 1.0}, "actuators.delay_s"),
     # a spread of one period around no delay would draw a delay of -1: no wrench at all
     ({"delay": 0.0}, "randomisation.random_delay_steps"),
     ({"random_delay_steps": 0.5}, "randomisation.random_delay_steps"),
     # F_z saturated below the weight (44 N; 46 N for the heaviest randomised vehicle)
     ({"force_limit": [20.0, 20.0, 30.0]}, "actuators.force_limit_N"),
     ({"force_limit": [20.0, 20.0, 50.0]}, "actuators.force_limit_N"),
     ({"translational_gains": [30.0, 10.0, 10.0]}, "controller.translational_gains_1_s2"),
     ({"angular_gains": [50.0, 120.0, 50.0]}, "controller.angular_gains_1_s2")],
)  # fmt: skip
def test_bad_parameters_name_the_field(params, changes, field):
    with pytest.raises(ParameterError) as info:
        params.replace(**changes)
    assert info.value.field == field


def test_no_delay_without_a_spread_is_accepted(params):
    assert params.replace(delay=0.0, random_delay_steps=0).delay_steps == 0


def test_constant_gains_outside_the_ranges_are_refused(params):
    from omnispin.toolbox.sliding.blocks import ImpedanceController

    with pytest.raises(ParameterError) as info:
        ImpedanceController(params, gains=(40.0, 50.0))
    assert info.value.field == "gains.k_t"
    with pytest.raises(ParameterError) as info:
        ConstantGains(params, k_t=10.0, k_a=10.0)
    assert info.value.field == "ConstantGains.k_a"


def test_policy_and_environment_arguments_are_checked(rng):
    from omnispin.toolbox.sliding.gym import SlidingVectorEnv

    theta = initial_weights(SIZES, rng)
    for bad in (theta[:-1], np.append(theta, 0.0)):
        with pytest.raises(ParameterError) as info:
            StudentPolicy(bad, np.zeros(6), np.ones(6))
        assert info.value.field == "theta"
    for kwargs, field in (({"num_envs": 0}, "num_envs"), ({"kind": "ice"}, "kind"),
                          ({"duration": -1.0}, "duration")):  # fmt: skip
        with pytest.raises(ParameterError) as info:
            SlidingVectorEnv(**kwargs)
        assert info.value.field == field


def test_the_omav_loop_slides_along_a_wall_in_simulate_and_the_compiled_batch(params):
    """Contact as the disturbance block, impedance control as the controller block, with the
    pseudo-inverse allocation and the mismatched true plant: the Python loop and the compiled
    batch fly the same slide (to 1e-9), the tip stays on the wall and friction is mu F."""
    from omnispin.toolbox.omav import SimulationConfig, simulate, simulate_batch
    from omnispin.toolbox.omav.control import quaternion_to_matrix as rotation
    from omnispin.toolbox.sliding.blocks import (
        CONTACT_PARAMETERS,
        ContactDisturbance,
        ImpedanceController,
        sliding_reference,
    )

    sp = params.replace(approach_time=1.0, settle_time=0.5, accel_time=0.5)
    config = SimulationConfig(dt_s=0.002, controller_rate_hz=250.0)
    mu = 0.3
    wall = ContactDisturbance(sp, flat_map(mu), dt=config.dt_s)
    reference = sliding_reference(sp, duration_s=3.5)
    theta = initial_weights(SIZES, np.random.default_rng(2)) * 0.1
    policy = StudentPolicy(theta, np.zeros(6), np.ones(6))
    omav = sp.omav()
    log = simulate(omav, reference, plant="default", config=config,
                   controller=ImpedanceController(sp, policy), disturbance=wall)
    batch = simulate_batch(omav, reference, seeds=[0], plant="default", config=config,
                           controller=ImpedanceController(sp, policy), disturbance=wall)
    assert not log.diverged and batch.alive.all()
    np.testing.assert_allclose(batch.state[0], log.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.u_cmd[0], log.u_cmd, rtol=0, atol=1e-9)
    # sliding: the tip is on the wall and moves up at the reference speed
    tips = np.array([x[0:3] + rotation(x[6:10]) @ sp.lever for x in log.state])
    sliding = log.t > 2.5
    assert np.all(np.abs(tips[sliding, 0]) < 0.003)
    speed = np.diff(tips[sliding, 2]) / np.diff(log.t[sliding])
    assert np.mean(speed) == pytest.approx(sp.slide_speed, rel=0.1)
    c = CONTACT_PARAMETERS.split(wall.casadi_block().params)["contact"]
    out = [contact_wrench()(x, sp.lever, flat_map(mu), c) for x in log.state[sliding]]
    normal = np.array([float(o[1]) for o in out])
    friction = np.array([np.linalg.norm(np.asarray(o[2])) for o in out])
    assert normal.min() > 0.5  # never off the wall
    np.testing.assert_allclose(friction, mu * normal, rtol=1e-6)  # slipping: Coulomb (7.3)


def test_teacher_search_moves_towards_the_thesis_rule_on_high_friction(params):
    """CMA-ES on the reward (7.12), started from stiff translation and soft pitch in contact,
    lowers the translational and raises the angular stiffness (section 3.5's rule)."""
    from omnispin.toolbox.sliding.learning import HANDCRAFTED_SCHEDULE, search_teacher

    sp = params.replace(approach_time=1.0, settle_time=0.5, accel_time=0.5)
    start = HANDCRAFTED_SCHEDULE | {"t_contact": 0.8, "t_mu": 0.0, "a_contact": 0.2, "a_mu": 0.0}
    found = search_teacher(sp, "flat", popsize=6, scenarios_per_candidate=3, generations=6,
                           duration=4.0, seed=1, start=start, sigma=0.3)
    assert found.schedule["t_contact"] < start["t_contact"] - 0.2
    assert found.schedule["a_contact"] > start["a_contact"] + 0.2
    assert found.final_reward > found.initial_reward
    assert found.evaluations == 36


def test_teacher_search_refuses_a_rollout_that_ends_in_the_approach(params):
    from omnispin.toolbox.sliding.learning import search_teacher

    with pytest.raises(ParameterError, match="duration: must be longer than the approach"):
        search_teacher(params, "flat", popsize=2, scenarios_per_candidate=1, generations=1,
                       duration=params.approach_time)  # fmt: skip


def test_scheduled_teacher_releases_after_an_edge_and_after_contact_loss(params):
    from omnispin.toolbox.sliding.controllers import SCHEDULE, ScheduledTeacher

    theta = dict.fromkeys(SCHEDULE, 0.0) | {
        "t_contact": 0.2, "a_contact": 0.9, "t_edge": 0.05, "a_edge": 1.0,
        "release_time": 0.0175, "t_release": 0.7, "a_release": 0.1, "t_free": 0.5, "a_free": 0.5,
    }  # fmt: skip
    teacher = ScheduledTeacher(params, np.array(list(theta.values())))

    def priv(n_x, pen):
        p = np.zeros((len(PRIVILEGED), 1))
        p[PRIVILEGED.index("mu")] = 0.35
        p[PRIVILEGED.index("n_x")] = n_x
        p[PRIVILEGED.index("penetration")] = pen
        p[PRIVILEGED.index("normal_force")] = 3.0 if pen > 0 else 0.0
        return p

    flat, face = -1.0, -np.cos(0.5)
    sequence = [(flat, 1e-3)] * 2 + [(face, 1e-3)] * 2 + [(flat, 1e-3)] * 6 + [(flat, -0.01)] * 6
    actions = [teacher(np.zeros((6, 1)), priv(*s))[:, 0].round(6).tolist() for s in sequence]
    assert actions[0] == [0.2, 0.9]  # contact
    assert actions[2] == [0.05, 1.0]  # blocked by the edge
    # released from the edge: release gains for release_time (4 control periods), then contact
    assert actions[4:8] == [[0.7, 0.1]] * 4 and actions[8] == [0.2, 0.9]
    # the tip leaves the surface: release gains again, then free flight
    assert actions[10:14] == [[0.7, 0.1]] * 4 and actions[15] == [0.5, 0.5]


def test_student_gradient_benchmark_compares_equal_gradients():
    from omnispin.toolbox.bench.sliding import bench_student_gradient

    result = bench_student_gradient(n_samples=300, repeats=1)
    assert result["samples"] == 300
    assert result["gradient_max_difference"] < 1e-12  # NumPy backpropagation == CasADi AD


def test_same_step_autoreset_reports_the_final_observation_and_info():
    from gymnasium.vector import AutoresetMode
    from omnispin.toolbox.sliding.gym import SlidingVectorEnv

    env = SlidingVectorEnv(num_envs=2, duration=0.02, autoreset_mode=AutoresetMode.SAME_STEP)
    obs, _ = env.reset(seed=1)
    for _ in range(env.max_steps):
        obs, _, terminated, truncated, info = env.step(np.full((2, 2), 0.5))
    assert truncated.all() and not terminated.any()
    assert info["_final_obs"].all() and info["_final_info"].all() and info["final_info"] == {}
    final = np.stack(info["final_obs"])
    assert env.observation_space.contains(obs) and not np.allclose(final, obs)


def test_ppo_study_without_the_rl_extra_refuses_before_training(tmp_path, capsys, monkeypatch):
    import importlib.util

    from omnispin.toolbox.cli.main import main

    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *args: None)  # not installed
    assert main(["study", "omav-sliding-ppo", "--quick", "--no-progress",
                 "--out", str(tmp_path)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.startswith("omnispin: error: PPO refinement needs the optional extra")
    assert not list(tmp_path.rglob("*.json"))  # no training ran


def test_step_metric_times_every_controller_from_the_step_not_the_far_edge(params, tmp_path):
    """The baseline's tip stays on through the step and leaves only at the block's far edge:
    its window starts at its release from the step, as the thesis's disturbance does."""
    from omnispin.studies.omav_sliding import step_section

    out = step_section(params, HandcraftedTeacher(params), HandcraftedTeacher(params), tmp_path)
    for name in ("baseline", "policy", "teacher"):
        detached = out["detached_at_step"][name]
        assert (out["detach_time_s"][name] is None) == (not detached)
        assert (out["pitch_rate_rms_after_detach"][name] is None) == (not detached)
        assert out["pitch_rate_rms_after_release"][name] > 0.0
    # it leaves the surface 2 cm lower at the block's far edge, 9.1 s: not the step's event
    assert out["detached_at_step"]["baseline"] is False
    assert (tmp_path / "step.png").exists()


def test_randomised_evaluations_fly_every_controller_on_the_same_instances(params):
    """Common random numbers: two copies of one controller give the same metrics instance by
    instance, while the instances themselves differ (the randomisation acts)."""
    from omnispin.studies.omav_sliding import (
        fly_on_common_instances,
        randomised_instances,
        spread,
        step_metrics,
    )

    traj = Trajectory(0.0, 1.0, 1.0)
    envs, seeds = randomised_instances(params, [traj], 4, np.random.default_rng(5))
    surface = surfaces.step_evaluation(traj.tip_z0, start=0.6, length=0.4)
    gains = ConstantGains(params, params.translational_gains[0], params.angular_gains[1])
    r, owner = fly_on_common_instances(params, envs, surface, seeds, 12.0, [gains, gains])
    np.testing.assert_array_equal(owner, [0, 0, 0, 0, 1, 1, 1, 1])
    rms = step_metrics(r, traj.tip_z0)["pitch_rate_rms_after_release"].reshape(2, 4)
    np.testing.assert_array_equal(rms[0], rms[1])  # nan (unstable) at the same instances
    np.testing.assert_array_equal(r.alive[:4], r.alive[4:])
    finite = rms[0][np.isfinite(rms[0])]
    assert finite.size >= 2 and np.ptp(finite) > 1e-3
    stats = spread(rms[0])
    assert stats["n"] == finite.size and stats["min"] <= stats["median"] <= stats["max"]


def test_randomisation_factors_recover_the_draws_of_randomised_env(params):
    """The factors read back from the parameter vectors are the uniform draws of
    randomised_env, replayed from the same generator state; the nominal vector gives ones."""
    traj = Trajectory(0.0, 1.0, 1.0)
    envs = np.column_stack([randomised_env(params, np.random.default_rng(k), traj)
                            for k in range(3)])  # fmt: skip
    factors = randomisation_factors(params, envs)
    for k in range(3):
        rng = np.random.default_rng(k)
        mass = rng.uniform(1 - params.random_mass, 1 + params.random_mass)
        inertia = rng.uniform(1 - params.random_inertia, 1 + params.random_inertia, 3)
        lever = [rng.uniform(-params.random_lever, params.random_lever) for _ in range(3)]
        saturation = rng.uniform(1 - params.random_saturation, 1 + params.random_saturation)
        assert factors["mass"][k] == pytest.approx(mass, rel=1e-12)
        assert [factors[f"I_{a}"][k] for a in ("xx", "yy", "zz")] == pytest.approx(inertia)
        assert [factors[f"lever_{a}"][k] for a in "xyz"] == pytest.approx(lever, abs=1e-15)
        assert factors["saturation"][k] == pytest.approx(saturation, rel=1e-12)
        assert abs(factors["delay_steps"][k] - params.delay_steps) <= params.random_delay_steps
    nominal = randomisation_factors(params, env_vector(params, traj)[:, None])
    assert {k: v[0] for k, v in nominal.items()} == pytest.approx(
        {"mass": 1, "I_xx": 1, "I_yy": 1, "I_zz": 1, "lever_x": 0, "lever_y": 0, "lever_z": 0,
         "saturation": 1, "delay_steps": params.delay_steps, "contact_stiffness": 1,
         "noise": 1})


def test_the_omav_loop_blocks_of_sliding_name_a_bad_argument(params):
    from omnispin.symbolic.errors import ParameterError
    from omnispin.toolbox.sliding.blocks import ContactDisturbance, ImpedanceController

    with pytest.raises(ParameterError, match=r"^map: must have \d+ entries \(got 3\)"):
        ContactDisturbance(params, np.zeros(3), 0.001)
    with pytest.raises(ParameterError, match=r"^gains: must be the two stiffnesses"):
        ImpedanceController(params, gains=(10.0,))
