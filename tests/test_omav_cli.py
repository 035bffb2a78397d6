import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from omnispin.solvers.allocation import PinvAllocator, actuation, make_allocator, pinv_allocation
from omnispin.solvers.codegen import compile_c
from omnispin.solvers.omav_allocation_codegen import build_example, run_example
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.cli.omav_codegen import EXAMPLE_STEPS, wrench_commands
from omnispin.toolbox.omav.params import OmavParams


@pytest.mark.parametrize("method", ["pinv", "qp", "nlp"])
def test_allocate_json(capsys, method):
    wrench = [1.0, -2.0, 40.0, 0.2, -0.1, 0.3]
    assert (
        main(["omav", "allocate", "--wrench", *map(str, wrench), "--method", method, "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert len(out["u"]) == 18 and len(out["wrench_achieved"]) == 6
    assert out["status"] == "exact"
    achieved = actuation(np.array(out["u"]), OmavParams.reference())
    np.testing.assert_allclose(achieved, wrench, atol=1e-8)
    assert out["wrench_error"] < 1e-8


def test_allocate_rejects_bad_input(capsys, tmp_path):
    assert main(["omav", "allocate", "--wrench", "0", "0", "nan", "0", "0", "0"]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = -1\n")
    assert (
        main(["omav", "allocate", "--wrench", "0", "0", "1", "0", "0", "0", "--params", str(bad)])
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err


def test_fly_with_user_plant_module(capsys, tmp_path, monkeypatch):
    (tmp_path / "my_omav_plant.py").write_text(
        "from omnispin.solvers.allocation import actuation\n"
        "from omnispin.toolbox.omav.params import OmavParams\n"
        "P = OmavParams.reference()\n"
        "def weak(u):\n"
        "    return 0.9 * actuation(u, P)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    args = [
        "omav",
        "fly",
        "--trajectory",
        "attitude8",
        "--duration",
        "1.0",
        "--dt",
        "0.002",
        "--json",
    ]
    assert main([*args, "--plant", "nominal"]) == 0
    nominal = json.loads(capsys.readouterr().out)
    assert main([*args, "--plant", "my_omav_plant:weak", "--out", str(tmp_path / "plots")]) == 0
    weak = json.loads(capsys.readouterr().out)
    for key in ("attitude_rms_deg", "attitude_max_deg", "position_rms_m", "position_max_m"):
        assert len(weak[key]) == 3
    assert weak["position_rms_m"][2] > 10 * nominal["position_rms_m"][2]
    assert all(
        (tmp_path / "plots" / name).stat().st_size > 0
        for name in ("omav_fly_errors.png", "omav_fly_actuators.png")
    )
    assert main([*args, "--plant", "my_omav_plant:missing"]) == 2
    # a callable of the wrong signature is one clear error, not a traceback
    capsys.readouterr()
    assert main([*args, "--plant", "os:getcwd"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "plant" in err and err.count("\n") == 1


def test_plant_seed_changes_the_plant_not_the_noise(capsys):
    args = ["omav", "fly", "--trajectory", "pitch", "--duration", "0.5", "--dt", "0.002",
            "--plant", "default", "--json"]  # fmt: skip
    runs = {}
    for seed, plant_seed in ((0, 0), (0, 1), (1, 0)):
        assert main([*args, "--seed", str(seed), "--plant-seed", str(plant_seed)]) == 0
        runs[seed, plant_seed] = json.loads(capsys.readouterr().out)["attitude_rms_deg"]
    assert runs[0, 0] != runs[0, 1] and runs[0, 0] != runs[1, 0]
    with pytest.raises(SystemExit) as info:
        main([*args, "--plant-seed", "-3"])
    assert info.value.code == 2
    assert main([*args, "--plant", "nocolon"]) == 2


def test_codegen_writes_c_that_compiles_and_matches_python(tmp_path, capsys):
    assert main(["omav", "codegen", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    source, header, param_header = (Path(f) for f in out["files"])
    assert header.exists() and "omav_pinv_allocation_params" in param_header.read_text()
    library = compile_c([source])
    compiled = ca.external(out["function"], str(library))
    params = OmavParams.reference()
    allocator = PinvAllocator(params)
    rng = np.random.default_rng(0)
    for _ in range(5):
        wrench = np.array([0, 0, params.mass * params.gravity, 0, 0, 0])
        wrench = wrench + rng.uniform(-3, 3, 6) * np.array([1, 1, 1, 0.2, 0.2, 0.2])
        u_c = np.asarray(compiled(wrench, params.vector())[0]).ravel()
        assert np.allclose(u_c, allocator(wrench).u, rtol=0, atol=1e-10)


def test_codegen_c_builds_strictly_and_guards_non_finite_and_huge_commands(tmp_path, capsys):
    from omnispin.solvers.codegen import CORTEX_M7_FLAGS, HOST_FLAGS

    assert main(["omav", "codegen", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["outputs"] == ["u", "status"]
    source = Path(out["files"][0])
    if shutil.which("arm-none-eabi-gcc") is not None:
        subprocess.run(["arm-none-eabi-gcc", *CORTEX_M7_FLAGS, "-c", str(source), "-o",
                        str(tmp_path / "arm.o")], check=True)  # fmt: skip
    # -Wall -Wextra -Werror, no -ffast-math (which would drop the NaN test)
    compiled = ca.external(out["function"], str(compile_c([source], flags=HOST_FLAGS)))
    params = OmavParams.reference()
    idle = np.r_[np.full(12, params.thrust_min), np.zeros(6)]
    hover = [0.0, 0.0, params.mass * params.gravity, 0.0, 0.0, 0.0]
    for wrench, status in ((hover, 0), ([0, 0, np.nan, 0, 0, 0], -1), ([np.inf] * 6, -1),
                           ([0, 0, -np.inf, 0, 0, 1], -1), ([0, 0, 1e155, 0, 0, 0], 0),
                           ([0, 0, 1e308, 1e308, 0, 0], 0), ([0.0] * 6, 0)):  # fmt: skip
        u, code = compiled(wrench, params.vector())
        u = np.asarray(u).ravel()
        assert float(code) == status
        assert np.all(np.isfinite(u))
        assert np.all((u[:12] >= params.thrust_min) & (u[:12] <= params.thrust_max))
        if status == -1:
            np.testing.assert_array_equal(u, idle)
    # above the limit the command keeps its direction: full thrust upwards, no tilt
    u = np.asarray(compiled([0, 0, 1e155, 0, 0, 0], params.vector())[0]).ravel()
    np.testing.assert_allclose(u, PinvAllocator(params)(np.array([0, 0, 1e6, 0, 0, 0])).u,
                               atol=1e-12)
    np.testing.assert_allclose(u[:12], params.thrust_max)


def test_codegen_builds_checks_and_runs_the_allocation(tmp_path, capsys):
    argv = ["omav", "codegen", "--out", str(tmp_path), "--run", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["function"], out["target"]) == ("omav_pinv_allocation", "host")
    check = out["check"]  # the compiled C against the CasADi Function, non-finite commands too
    assert check["match"] and check["max_difference"] < 1e-12
    assert check["statuses"] == {"ok": check["steps"] - 20, "nonfinite_input": 20}
    assert out["run"]["done"] and out["run"]["steps"] == 200 and out["run"]["returncode"] == 0


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_codegen_runs_the_allocation_on_the_cortex_m7_as_on_the_host(tmp_path, capsys):
    argv = ["omav", "codegen", "--out", str(tmp_path), "--target", "cortex-m7", "--run",
            "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["build"]["flash_bytes"] is None or out["build"]["flash_bytes"] > 0
    comparison = out["run"]["host_comparison"]
    assert comparison["match"] and comparison["same_status"]
    assert comparison["max_difference"] <= 1e-12  # atan2 of newlib against glibc's
    # the example's commands are those of the CasADi Function
    host = run_example(build_example(tmp_path, "host"), "host")
    params = OmavParams.reference()
    wrenches = wrench_commands(params, EXAMPLE_STEPS, 1)  # the example's, of --seed 0
    u_ref = np.asarray(pinv_allocation().map(EXAMPLE_STEPS)(wrenches.T, params.vector())[0]).T
    np.testing.assert_allclose(host["u"], u_ref, rtol=0, atol=1e-12)


def test_allocators_scale_a_huge_command_and_report_it_saturated():
    params = OmavParams.reference()
    for method in ("pinv", "qp", "nlp"):
        result = make_allocator(method, params)(np.array([0, 0, 1e155, 0, 0, 0]))
        assert result.status == "saturated"
        assert result.wrench_error == pytest.approx(1e155)
        np.testing.assert_allclose(result.wrench_achieved[2], 12 * params.thrust_max)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["omav", "codegen", "--out", "{file}"], "argument --out: must be a directory"),
        (["demo", "--out", "{file}"], "argument --out: must be a directory"),
        (["omav", "codegen", "--out", "{file}/sub"], "{file}/sub: Not a directory"),
    ],
)
def test_output_that_is_a_file_is_one_line_and_status_2(tmp_path, argv, message):
    file = tmp_path / "taken"
    file.write_text("")
    argv = [a.format(file=file) for a in argv]
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", *argv], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("omnispin") and message.format(file=file) in last


@pytest.mark.parametrize(
    "option, value, constraint",
    [
        ("--dt", "-1", "--dt: must be > 0"),
        ("--dt", "0.003", "--dt: must fit a whole number of times"),
        ("--controller-rate", "50", "--controller-rate: must be within 100-500 Hz"),
        ("--duration", "0.001", "--duration: must be at least one controller period (0.004 s)"),
        ("--duration", "-1", "--duration: must be at least one controller period"),
        ("--duration", "1e308", "--duration: must be at most"),
    ],
)
def test_fly_rejects_bad_timing_naming_the_option(option, value, constraint):
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "fly", option, value],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and constraint in lines[0]


@pytest.mark.parametrize("plant, message", [("foo", "must be one of"),
                                            ("nosuchmodule:f", "cannot import module"),
                                            ("os:path", "os:path: a plant must be")])
def test_study_rejects_a_bad_plant_before_flying(tmp_path, plant, message):
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "study", "mpc", "--quick",
         "--no-progress", "--plant", plant, "--out", str(tmp_path)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("omnispin: error: --plant:")
    assert message in lines[0]


def torque_model(tmp_path: Path) -> Path:
    """A small GP of the three torque offsets (a made-up mismatch of the kind of Table 5.1)."""
    from omnispin.symbolic.gp import GPModel

    rng = np.random.default_rng(0)
    commands = [0, 0, 39.24, 0, 0, 0] + rng.normal(scale=[1, 1, 2, 0.3, 0.3, 0.3], size=(20, 6))
    offsets = [0.2, 0.1, 0.5] + 0.1 * commands[:, 3:]
    model = GPModel.from_data(commands, offsets, output_index=[3, 4, 5], mean=[0.2, 0.1, 0.5],
                              lengthscale=np.tile([3.0, 3.0, 6.0, 1.0, 1.0, 1.0], (3, 1)),
                              signal_variance=[0.05] * 3, noise_variance=[1e-4] * 3)  # fmt: skip
    return model.save(tmp_path / "model.npz")


def test_fly_flies_the_chosen_controller_and_model(tmp_path, capsys):
    """``--controller`` and ``--model`` fly the blocks of the Python API: the NMPC (the
    generated C by default), the GP-NMPC and the geometric controller with the GP compensator
    (5.15), each the same flight as :func:`simulate` with those blocks."""
    from omnispin.solvers.compensation import GPCompensator
    from omnispin.symbolic.gp import GPModel
    from omnispin.toolbox.omav import NMPCController, simulate, tracking_errors, trajectory

    path = torque_model(tmp_path)
    model, omav, pitch = GPModel.load(path), OmavParams.reference(), trajectory("pitch")
    args = ["omav", "fly", "--trajectory", "pitch", "--duration", "0.4", "--plant", "default",
            "--json"]  # fmt: skip
    runs = {
        ("nmpc", None): (["--controller", "nmpc"],
                         {"controller": NMPCController(omav, pitch)}),
        ("nmpc", "casadi"): (["--controller", "nmpc", "--nmpc-backend", "casadi", "--model",
                              str(path)],
                             {"controller": NMPCController(omav, pitch, gp_model=model,
                                                           backend="casadi")}),
        ("geometric", None): (["--model", str(path)],
                              {"compensator": GPCompensator(model, backend="c")}),
    }  # fmt: skip
    for (controller, backend), (options, blocks) in runs.items():
        assert main([*args, *options]) == 0
        captured = capsys.readouterr()
        out = json.loads(captured.out)
        assert ("compiling the C" in captured.err) == (backend != "casadi")  # says it builds C
        expected = tracking_errors(simulate(omav, pitch, plant="default", duration_s=0.4,
                                            **blocks))  # fmt: skip
        assert out["attitude_rms_deg"] == expected["attitude_rms_deg"], options
        assert (out["controller"], out["model"]) == (controller, None if options == [
            "--controller", "nmpc"] else str(path))
        if controller == "nmpc":
            assert out["nmpc"]["backend"] == (backend or "c")
            assert out["nmpc"]["statuses"] == {"ok": out["nmpc"]["calls"]} == {"ok": 100}
            assert 0.0 < out["nmpc"]["solve_median_ms"] <= out["nmpc"]["solve_max_ms"]
        else:
            assert out["nmpc"] is None


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--nmpc-backend", "ipopt"], "--nmpc-backend: applies to --controller nmpc only"),
     (["--controller", "nmpc", "--integral-gain", "0.3"],
      "--integral-gain: applies to --controller geometric only"),
     (["--integral-gain", "-1"], "--integral-gain: must be >= 0"),
     (["--gust", "1", "0", "0", "--gust-duration", "0"], "--gust-duration: must be > 0 [s]"),
     (["--wind", "1", "nan", "0"], "--wind: must be three finite numbers [N]"),
     (["--plant", "ideal"], "--plant: must be one of nominal, default, severe, partb2, "
      "partb2-static or MODULE:FUNCTION (got 'ideal')"),
     (["--observer-lag", "0.02"], "--observer-lag: applies to --observer only"),
     (["--observer", "--observer-lag", "-1"], "--observer-lag: must be a finite number >= 0 [s]")],
)  # fmt: skip
def test_fly_names_a_bad_option_or_one_of_the_other_controller(argv, message):
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "fly", *argv],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0] == f"omnispin: error: {message}", lines


def test_fly_with_a_gust_and_the_wrench_observer(tmp_path, capsys):
    """``--gust`` and ``--observer`` fly the blocks of the Python API, and the JSON reports
    the observer's errors against the gust's true force."""
    from omnispin.solvers.compensation import CompensatorSettings, GPCompensator
    from omnispin.symbolic.gp import GPModel
    from omnispin.toolbox.omav import WrenchObserver, simulate, tracking_errors, trajectory
    from omnispin.toolbox.omav.observer import estimate_errors, wind_gust

    path = torque_model(tmp_path)
    model, omav, pitch = GPModel.load(path), OmavParams.reference(), trajectory("pitch")
    args = ["omav", "fly", "--trajectory", "pitch", "--duration", "1.0", "--plant", "default",
            "--gust", "6", "0", "-2", "--gust-start", "0.2", "--gust-duration", "0.5", "--json"]
    gust = wind_gust([6.0, 0.0, -2.0], start_s=0.2, duration_s=0.5)
    inner = GPCompensator(model, CompensatorSettings(variance="exact"))
    for options, observer in (([], None), (["--observer"], WrenchObserver(omav, 0.004)),
                              (["--observer", "--model", str(path)],
                               WrenchObserver(omav, 0.004, model=model, compensator=inner))):
        assert main([*args, *options]) == 0
        captured = capsys.readouterr()
        out = json.loads(captured.out)
        assert "compiling the C" not in captured.err  # the observer's GP is not the C solver
        log = simulate(omav, pitch, plant="default", duration_s=1.0, compensator=observer,
                       disturbance=gust)  # fmt: skip
        assert out["attitude_rms_deg"] == tracking_errors(log)["attitude_rms_deg"], options
        assert out["disturbance"] == {"gust_N": [6.0, 0.0, -2.0], "start_s": 0.2,
                                      "duration_s": 0.5, "steady_N": [0.0, 0.0, 0.0]}
        if observer is None:
            assert out["observer"] is None
        else:
            assert out["observer"]["with_model"] == (model is observer.model)
            assert out["observer"]["external_wrench_error_rms"] == estimate_errors(observer, gust)
            final = out["observer"]["final_estimate"]
            assert final["force_N"] == observer.estimates[-1][:3].tolist()



@pytest.mark.parametrize("command", [["omav", "fly", "--trajectory", "pitch"],
                                     ["study", "omav-compensation", "--quick", "--no-progress"]])
def test_a_users_plant_that_fails_in_flight_is_one_line(tmp_path, command):
    """Whichever command flies it, a ``MODULE:FUNCTION`` plant that raises is reported on one
    line with status 2, naming ``--plant`` and what failed."""
    (tmp_path / "faulty_plant.py").write_text(
        "def thrust_table(u):\n    raise ValueError('thrust table out of range')\n")
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", *command, "--plant",
         "faulty_plant:thrust_table", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("omnispin: error: --plant: the plant "), lines
    assert lines[0].endswith("failed: thrust table out of range")


def test_fly_json_stays_json_when_a_flight_overflows(capsys):
    """A wind of 1e300 N blows the flight and the observer's error up: the JSON has ``null``
    where a number is not finite, never ``Infinity``."""
    assert main(["omav", "fly", "--trajectory", "pitch", "--duration", "0.2", "--wind", "1e300",
                 "0", "0", "--observer", "--json"]) == 0  # fmt: skip
    text = capsys.readouterr().out

    def refuse(constant):
        raise AssertionError(f"{constant} in the JSON")

    out = json.loads(text, parse_constant=refuse)
    assert out["diverged"] and out["observer"]["external_wrench_error_rms"]["force_N"][0] is None


def test_fly_prints_a_report_of_the_json_numbers(capsys):
    """Without ``--json`` the flight is a report in rounded units: the JSON's numbers, a
    diverged flight said so, and an overflowing one still printed."""
    argv = ["omav", "fly", "--trajectory", "pitch", "--duration", "0.2", "--observer"]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    text = capsys.readouterr().out
    rms = " ".join(f"{v:.3f}" for v in out["attitude_rms_deg"])
    assert f"attitude error [deg]  RMS {rms}" in text
    assert f"{out['samples']} samples" in text and "wrench observer (casadi" in text
    assert "DIVERGED" not in text
    assert main(["omav", "fly", "--trajectory", "pitch", "--duration", "0.2", "--wind", "1e300",
                 "0", "0", "--observer"]) == 0  # fmt: skip
    assert "DIVERGED" in capsys.readouterr().out


def test_fly_the_nmpc_with_the_observer_takes_the_actuators_lag(capsys):
    """``--controller nmpc --observer`` flies the Python API's NMPC and observer with
    ``NMPC_ACTUATOR_TIME_CONSTANT_S``."""
    from omnispin.toolbox.omav import NMPCController, simulate, tracking_errors, trajectory
    from omnispin.toolbox.omav.observer import (
        NMPC_ACTUATOR_TIME_CONSTANT_S,
        ObserverSettings,
        WrenchObserver,
    )

    assert main(["omav", "fly", "--trajectory", "pitch", "--duration", "1.0", "--plant", "default",
                 "--controller", "nmpc", "--observer", "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    omav, pitch = OmavParams.reference(), trajectory("pitch")
    observer = WrenchObserver(omav, 0.004, settings=ObserverSettings(
        actuator_time_constant_s=NMPC_ACTUATOR_TIME_CONSTANT_S))
    log = simulate(omav, pitch, plant="default", duration_s=1.0, compensator=observer,
                   controller=NMPCController(omav, pitch))  # fmt: skip
    assert out["attitude_rms_deg"] == tracking_errors(log)["attitude_rms_deg"]
    assert out["observer"]["final_estimate"]["torque_N_m"] == observer.estimates[-1][3:].tolist()


def test_monte_carlo_flies_each_draw_as_a_single_flight(tmp_path, capsys):
    """``omav monte-carlo``: flight i is the single flight of plant draw ``--plant-seed + i``
    and noise seed ``--seed + i``, in one compiled batch; the spread is over them."""
    from omnispin.toolbox.omav import (
        DefaultMismatch,
        SimulationConfig,
        simulate,
        tracking_errors,
        trajectory,
    )

    assert main(["omav", "monte-carlo", "--draws", "3", "--trajectory", "pitch", "--duration",
                 "0.5", "--plant-seed", "4", "--seed", "7", "--out", str(tmp_path),
                 "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["compiled_batch"] and len(out["flights"]) == 3
    omav = OmavParams.reference()
    for i, flight in enumerate(out["flights"]):
        assert (flight["plant_seed"], flight["seed"]) == (4 + i, 7 + i)
        single = tracking_errors(simulate(omav, trajectory("pitch"), duration_s=0.5,
                                          plant=DefaultMismatch(omav, seed=4 + i),
                                          config=SimulationConfig(seed=7 + i)))  # fmt: skip
        np.testing.assert_allclose(flight["attitude_rms_deg"], single["attitude_rms_deg"],
                                   rtol=1e-6)  # fmt: skip
    rms = np.array([f["attitude_rms_deg"] for f in out["flights"]])
    np.testing.assert_allclose(out["spread"]["attitude_rms_deg"]["mean"], rms.mean(axis=0))
    np.testing.assert_allclose(out["spread"]["attitude_rms_deg"]["max"], rms.max(axis=0))
    assert out["spread"]["diverged"] == 0 and (tmp_path / "omav_monte_carlo.png").exists()
    assert main(["omav", "monte-carlo", "--draws", "0"]) == 2
    assert "--draws: must be a positive integer (got 0)" in capsys.readouterr().err
    assert main(["omav", "monte-carlo", "--draws", "2", "--duration", "0.2", "--out",
                 str(tmp_path / "logs"), "--logs", "--json"]) == 0  # fmt: skip
    flights = json.loads(capsys.readouterr().out)["flights"]
    assert [Path(f["log"]).name for f in flights] == ["flight_0.csv", "flight_1.csv"]
    assert main(["omav", "compare", *(f["log"] for f in flights), "--json"]) == 0
    compared = json.loads(capsys.readouterr().out)["flights"]
    assert [c["attitude_rms_deg"] for c in compared] == [f["attitude_rms_deg"] for f in flights]
