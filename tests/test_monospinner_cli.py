"""Parameter-file validation and the ``omnispin monospinner analyze`` command."""

import json
import subprocess
import sys

import numpy as np
import pytest
import tomli_w
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.monospinner import (
    ConstantGainEKF,
    MPCController,
    MPCSettings,
    design_controller,
    region_of_attraction,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError


def cli_error(*args: str) -> str:
    """Run ``omnispin ARGS`` in a subprocess; assert exit 2 and one stderr line; return it."""
    proc = subprocess.run([sys.executable, "-m", "omnispin.toolbox.cli.main", *args],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def write_variant(tmp_path, reference, **changes):
    data = reference.to_dict()
    for key, value in changes.items():
        if value is None:
            data["vehicle"].pop(key)
        else:
            data["vehicle"][key] = value
    path = tmp_path / "vehicle.toml"
    path.write_text(tomli_w.dumps(data))
    return path


BAD = [
    ("mass_kg", -0.2, "vehicle.mass_kg", "> 0"),
    ("mass_kg", "heavy", "vehicle.mass_kg", "number"),
    ("mass_kg", float("nan"), "vehicle.mass_kg", "finite"),
    ("inertia_kg_m2", [[1e-3, 1e-4, 0], [0, 2e-3, 0], [0, 0, 2.5e-3]], "vehicle.inertia_kg_m2",
     "symmetric"),
    ("inertia_kg_m2", [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 3e-3]], "vehicle.inertia_kg_m2",
     "triangle"),
    ("inertia_kg_m2", [[1e-3, 0, 0], [0, -1e-3, 0], [0, 0, 1e-3]], "vehicle.inertia_kg_m2",
     "positive definite"),
    ("inertia_kg_m2", [[1e-3, 0], [0, 1e-3]], "vehicle.inertia_kg_m2", "3x3"),
    ("prop_position_m", [0.1, 0.0], "vehicle.prop_position_m", "3 numbers"),
    ("drag_coefficients_N_m_s2", [7e-5, -1e-5, 7e-5], "vehicle.drag_coefficients_N_m_s2[1]",
     ">= 0"),
    ("torque_ratio_m", 0.0, "vehicle.torque_ratio_m", "> 0"),
    ("thrust_coefficient_N_s2", None, "vehicle.thrust_coefficient_N_s2", "required"),
    ("motor_time_constant_s", float("inf"), "vehicle.motor_time_constant_s", "finite"),
    ("drag_law", "cubic", "vehicle.drag_law", "one of"),
    ("mass_gram", 208, "vehicle.mass_gram", "not a known field"),
]


@pytest.mark.parametrize("key, value, field, constraint", BAD)
def test_bad_parameter_files_name_the_field(tmp_path, reference, key, value, field, constraint):
    path = write_variant(tmp_path, reference, **{key: value})
    with pytest.raises(ParameterError) as err:
        MonospinnerParams.from_toml(path)
    assert err.value.field == field
    assert constraint in err.value.constraint


def test_cli_rejects_bad_file_with_one_line_and_status_2(tmp_path, reference):
    path = write_variant(tmp_path, reference, mass_kg=-1.0)
    line = cli_error("monospinner", "analyze", "--params", str(path))
    assert "vehicle.mass_kg" in line and "> 0" in line


def test_study_rejects_an_option_it_does_not_take(tmp_path, capsys):
    out = ["--out", str(tmp_path)]
    assert main(["study", "monospinner-flight", "--quick", "--workers", "2", *out]) == 2
    assert "study monospinner-flight does not take --workers" in capsys.readouterr().err
    assert not (tmp_path / "monospinner-flight").exists()  # refused before it ran


def test_cli_missing_file_and_bad_toml(tmp_path, capsys):
    assert main(["monospinner", "analyze", "--params", str(tmp_path / "none.toml")]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nmass_kg = ")
    assert main(["monospinner", "analyze", "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "file not found" in err and "not valid TOML" in err


@pytest.mark.parametrize(
    "kind, constraint", [("directory", "is a directory"), ("binary", "not UTF-8")]
)
def test_cli_unreadable_params_file_is_one_line(tmp_path, kind, constraint):
    path = tmp_path / "vehicle.toml"
    if kind == "directory":
        path.mkdir()
    else:
        path.write_bytes(b"\xff\xfe[vehicle]\n")
    line = cli_error("monospinner", "analyze", "--params", str(path))
    assert str(path) in line and constraint in line


def test_cli_misspelt_key_is_named_not_the_missing_one(tmp_path, reference):
    path = write_variant(tmp_path, reference, mass_kg=None, mas_kg=0.208)
    line = cli_error("monospinner", "analyze", "--params", str(path))
    assert "vehicle.mas_kg: is not a known field" in line and "mass_kg" in line


def test_cli_unknown_table_is_named(tmp_path, reference):
    data = reference.to_dict()
    data["vehicel"] = {"mass_kg": 0.2}  # a misspelt table
    path = tmp_path / "vehicle.toml"
    path.write_text(tomli_w.dumps(data))
    line = cli_error("monospinner", "analyze", "--params", str(path))
    assert line.startswith("omnispin: error: vehicel: is not a known table (known: ")


def test_analyze_json_keys(capsys, reference_analysis):
    assert main(["monospinner", "analyze", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    hover = out["hover"]
    assert len(hover["omega_body"]) == 3
    assert np.allclose(hover["omega_body"], reference_analysis.hover.omega_body)
    for key in ("thrust", "prop_speed", "radius", "speed"):
        assert isinstance(hover[key], float)
    assert hover["radius"] == pytest.approx(reference_analysis.linearization.radius)
    assert all(len(z) == 2 for z in out["eigenvalues"]) and len(out["eigenvalues"]) == 12
    assert out["reduced_controllable"] is True and out["reduced_stabilizable"] is True
    assert out["full_state_stabilizable"] is False
    assert out["u_tests"]["U0_rank"] == 4 and out["u_tests"]["Ui_rank"] == 4
    assert {m["rank"] for m in out["pbh"]["full"]["modes"]} == {11, 12}


def test_no_hover_solution_is_reported_not_raised(tmp_path, reference, capsys):
    path = write_variant(tmp_path, reference, max_thrust_N=1.0)  # below m g
    assert main(["monospinner", "analyze", "--params", str(path), "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["hover"]["exists"] is False
    assert "maximum thrust" in out["hover"]["reason"]
    assert out["eigenvalues"] is None
    assert main(["monospinner", "analyze", "--params", str(path)]) == 3
    assert "NO HOVER SOLUTION" in capsys.readouterr().out
    # Without hover there is no spectrum to draw: no figure, the same verdict.
    assert main(["monospinner", "analyze", "--params", str(path), "--out", str(tmp_path)]) == 3
    assert not (tmp_path / "monospinner_analysis.png").exists()


def test_analyze_writes_the_figure_of_the_demo(tmp_path, capsys):
    assert main(["monospinner", "analyze", "--out", str(tmp_path / "fig")]) == 0
    assert (tmp_path / "fig" / "monospinner_analysis.png").read_bytes()[1:4] == b"PNG"
    assert capsys.readouterr().out.rstrip().endswith("monospinner_analysis.png")


@pytest.mark.parametrize("command", [["roa", "--samples", "5"], ["codegen"]])
def test_vehicle_without_hover_is_one_line_for_the_design_commands(tmp_path, reference, command):
    path = write_variant(tmp_path, reference, max_thrust_N=1.0)  # below m g
    line = cli_error("monospinner", *command, "--params", str(path), "--out", str(tmp_path / "out"))
    assert "--params" in line and "no hover solution" in line


def test_readable_report(capsys):
    assert main(["monospinner", "analyze"]) == 0
    text = capsys.readouterr().out
    assert "Hover solution" in text and "stabilizable" in text


@pytest.mark.parametrize(
    "argv",
    [
        ["study", "monospinner-cases", "--seed", "-1"],
        ["monospinner", "roa", "--seed", "x"],
        ["omav", "fly", "--trajectory", "figure8", "--seed", "-3"],
        ["monospinner", "roa", "--samples", "3", "--seed", str(2**64)],
    ],
)
def test_negative_non_integer_or_huge_seed_is_rejected(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "argument --seed: must be a" in capsys.readouterr().err


def test_the_largest_seed_is_flown(tmp_path, capsys):
    assert main(["monospinner", "roa", "--samples", "2", "--seed", str(2**63 - 1),
                 "--out", str(tmp_path), "--json"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["seed"] == 2**63 - 1


@pytest.mark.parametrize("study", ["monospinner-fit", "monospinner-cases"])
def test_study_json_output_is_one_object(study, tmp_path, capsys):
    assert main(["study", study, "--quick", "--json", "--no-progress", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["study"] == study and out["quick"] is True
    saved = json.loads((tmp_path / study / "summary.json").read_text())
    assert saved == out
    if study == "monospinner-cases":  # appendix 10.1: det(Ui) vanishes only for D = 1
        assert out["case1_det_Ui_vanishes_only_for_D_1"] is True


def test_roa_json_is_strict_when_the_hand_launch_bin_is_empty(tmp_path, capsys):
    argv = ["monospinner", "roa", "--samples", "2", "--seed", "1", "--out", str(tmp_path),
            "--json"]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    out = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in the JSON"))
    assert out["thesis_hand_launch_probability"] is None


def test_roa_flies_the_chosen_controller_and_estimator(tmp_path, capsys, reference):
    argv = ["monospinner", "roa", "--samples", "12", "--seed", "3", "--controller", "mpc",
            "--estimator", "ekf", "--out", str(tmp_path), "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["controller"], out["estimator"], out["samples"]) == ("mpc", "ekf", 12)
    design = design_controller(reference)
    roa = region_of_attraction(design, reference, n_samples=12, seed=3,
                               controller=MPCController(design),
                               estimator=ConstantGainEKF(design, reference))  # fmt: skip
    assert out["recovered_fraction"] == roa.recovered.mean()
    sat = roa.saturated_at_release
    assert out["saturated_at_release"] == sat.sum()
    assert out["saturated_recovered_fraction"] == (roa.recovered[sat].mean() if sat.any() else None)
    assert out["mpc"] == {"horizon": 20, "block": 20, "iterations": 20}  # MPCSettings()
    assert out["missed_returning"] == roa.returning.sum()
    assert out["recovery_time_median_s"] == pytest.approx(
        np.median(roa.recovery_time[roa.recovered]))
    # the MPC's options reach the flown MPC
    assert main([*argv, "--horizon", "8", "--block", "5", "--iterations", "6"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mpc"] == {"horizon": 8, "block": 5, "iterations": 6}
    settings = MPCSettings(horizon=8, block=5, iterations=6)
    roa = region_of_attraction(design, reference, n_samples=12, seed=3,
                               controller=MPCController(design, settings),
                               estimator=ConstantGainEKF(design, reference))  # fmt: skip
    assert out["recovered_fraction"] == roa.recovered.mean()
    assert "--block" in cli_error("monospinner", "roa", "--controller", "mpc", "--block", "0")
    assert "--horizon" in cli_error("monospinner", "roa", "--horizon", "0")  # the LQR's too
    assert "not enough memory" in cli_error("monospinner", "roa", "--samples", str(10**13))
    with pytest.raises(SystemExit) as exc:
        main(["monospinner", "roa", "--estimator", "particle"])
    assert exc.value.code == 2


def test_study_workers_below_one_names_the_option(tmp_path):
    line = cli_error("study", "monospinner-design", "--quick", "--workers", "0", "--out",
                     str(tmp_path))  # fmt: skip
    assert line == "omnispin: error: --workers: must be >= 1"


def test_fly_json_is_the_flown_scenario(tmp_path, capsys, reference):
    """``monospinner fly`` flies what its options say: the same throw, blocks and noise as
    :func:`hand_launch` called directly, and writes its plot and summary."""
    from omnispin.toolbox.monospinner.flight import flight_summary, hand_launch

    argv = ["monospinner", "fly", "--rate-fraction", "0.5", "--tilt-deg", "35", "--controller",
            "mpc", "--estimator", "ekf", "--seed", "4", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    design = design_controller(reference)
    direct = hand_launch(design, reference, rate_fraction=0.5, tilt_deg=35.0, seed=4,
                         controller=MPCController(design),
                         estimator=ConstantGainEKF(design, reference))  # fmt: skip
    for key, value in flight_summary(direct, design).items():
        assert out[key] == value, key
    assert (out["scenario"], out["controller"], out["estimator"]) == ("hand-launch", "mpc", "ekf")
    assert out["options"] == {"rate_fraction": 0.5, "tilt_deg": 35.0, "height": 1.5,
                              "duration": 10.0}  # fmt: skip
    assert out["release_time_s"] is None and out["integral_weight"] is None
    assert json.loads((tmp_path / "fly.json").read_text()) == out
    assert (tmp_path / "fly.png").read_bytes()[1:4] == b"PNG"


def test_fly_takeoff_of_a_heavier_plant_settles_low_unless_integrated(tmp_path, capsys,
                                                                    reference):
    """``--plant-params``: the flown vehicle differs from the designed one (Fig. 4.8's height
    offset), and ``--integral-weight`` removes the offset."""
    heavy = reference.replace(mass=1.01 * reference.mass, name="heavier")
    heavy.to_toml(tmp_path / "heavy.toml")
    argv = ["monospinner", "fly", "--scenario", "takeoff", "--plant-params",
            str(tmp_path / "heavy.toml"), "--duration", "25", "--out", str(tmp_path), "--json"]
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*argv, "--integral-weight", "0.3"]) == 0
    integral = json.loads(capsys.readouterr().out)
    assert (plain["vehicle"], plain["plant"]) == (reference.name, "heavier")
    assert plain["release_time_s"] > 0.0
    assert plain["height_offset_m"] < -0.03
    assert abs(integral["height_offset_m"]) < 0.5 * abs(plain["height_offset_m"])


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--scenario", "takeoff", "--tilt-deg", "10"],
      "--tilt-deg: does not apply to --scenario takeoff"),
     (["--step", "1"], "--step: does not apply to --scenario hand-launch"),
     (["--rate-fraction", "1"], "--rate-fraction: must be in (-1, 1)"),
     (["--tilt-deg", "nan"], "--tilt-deg: must be finite"),
     (["--scenario", "takeoff", "--duration", "12"], "--duration: must be at least 17 s"),
     (["--controller", "mpc", "--integral-weight", "0.3"],
      "--integral-weight: applies to --controller lqr only"),
     (["--integral-weight", "0"], "--integral-weight: must be > 0"),
     (["--integral-weight", "1e308"], "--integral-weight: the LQR with the height integral has "
      "no finite solution"),
     (["--duration", "1e308"], "--duration: must be at most"),
     (["--controller", "mpc", "--block", "0"], "--block: must be an integer >= 1")],
)  # fmt: skip
def test_fly_names_the_bad_option(argv, message, tmp_path):
    line = cli_error("monospinner", "fly", *argv, "--out", str(tmp_path))
    assert line.startswith(f"omnispin: error: {message}"), line


def test_fly_hand_launch_through_waypoints_of_a_file(tmp_path, capsys):
    """``--waypoints`` steps the reference at the file's times: the log's reference is the
    file's, and the vehicle ends at the last waypoint; a row out of order is named."""
    from omnispin.toolbox.monospinner.closed_loop import Trajectories

    waypoints = tmp_path / "steps.csv"
    waypoints.write_text("t_s,x_m,y_m,z_m\n3,1,0,1.5\n6,1,1,1\n")
    out = tmp_path / "fly"
    assert main(["monospinner", "fly", "--waypoints", str(waypoints), "--duration", "10",
                 "--out", str(out), "--json"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    flight = Trajectories.read_csv(summary["log"])
    t, s_ref = flight.t, flight.s_ref[:, 0]
    before, between = t < 3.0 - 1e-9, (t > 3.0 + 1e-9) & (t < 6.0 - 1e-9)
    assert np.all(s_ref[before] == [0.0, 0.0, 1.5]) and np.all(s_ref[between] == [1.0, 0.0, 1.5])
    assert np.all(s_ref[t > 6.0 + 1e-9] == [1.0, 1.0, 1.0]) and before.any() and between.any()
    assert summary["waypoints"] == str(waypoints) and summary["recovered"]
    waypoints.write_text("t_s,x_m,y_m,z_m\n3,1,0,1.5\n2,1,1,1\n")
    assert main(["monospinner", "fly", "--waypoints", str(waypoints), "--out", str(out)]) == 2
    assert f"--waypoints: {waypoints}: row 2: the time must be after" in capsys.readouterr().err


def test_monte_carlo_is_the_robustness_test_of_section_5_2(tmp_path, capsys):
    """``monospinner monte-carlo`` reports ``monte_carlo``'s failures and distances for the
    same vehicles and seed; a perturbation of 1 or more is refused."""
    from omnispin.toolbox.monospinner import MonospinnerParams, design_controller, monte_carlo

    assert main(["monospinner", "monte-carlo", "--vehicles", "16", "--perturbation", "0.3",
                 "--duration", "3", "--seed", "5", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    vehicle = MonospinnerParams.reference()
    result = monte_carlo(design_controller(vehicle), vehicle, n_vehicles=16, perturbation=0.3,
                         duration=3.0, seed=5)  # fmt: skip
    assert (out["vehicles"], out["failures"]) == (16, result.failures)
    finite = result.final_distance[np.isfinite(result.final_distance)]
    assert out["final_distance_m"]["median"] == pytest.approx(float(np.median(finite)))
    assert (tmp_path / "monospinner_monte_carlo.png").exists()
    assert main(["monospinner", "monte-carlo", "--perturbation", "1"]) == 2
    assert "--perturbation: must be in [0, 1)" in capsys.readouterr().err
