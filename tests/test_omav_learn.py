"""``omnispin omav learn``: the model file it writes is the Python pipeline's, checked on a new
flight; bad options are named."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.flight_log import read_columns, write_columns
from omnispin.toolbox.omav import OmavParams, SimulationConfig, simulate, trajectory
from omnispin.toolbox.omav.measured_wrench import (
    IMU_LOG_COLUMNS,
    measured_wrench,
    read_measured_wrench,
)
from omnispin.toolbox.omav.mismatch_learning import (
    TrainingData,
    learn_mismatch,
    prediction_errors,
    training_data,
)
from omnispin.toolbox.omav.trajectories import excited
from omnispin.toolbox.params import ParameterError

ARGS = ["omav", "learn", "--trajectory", "pitch", "--points", "40", "--flights", "2",
        "--restarts", "1", "--json"]  # fmt: skip


def test_learn_writes_the_pipelines_model_and_checks_it_on_a_new_flight(tmp_path, capsys):
    assert main([*ARGS, "--out", str(tmp_path / "model")]) == 0
    out = json.loads(capsys.readouterr().out)
    model = GPModel.load(out["model"])
    assert out["model"].endswith("model.npz") and out["outputs"] == ["M_x", "M_y", "M_z"]
    omav = OmavParams.reference()
    data = training_data(omav, excited(trajectory("pitch")), plant="default", seeds=(0, 1))
    expected = learn_mismatch(data, n_points=40, restarts=1, seed=0)
    assert out["samples"] == data.wrench_cmd.shape[0] and out["points"] == 40
    np.testing.assert_array_equal(model.X, expected.X)
    np.testing.assert_allclose(model.lengthscale, expected.lengthscale, rtol=1e-9)
    assert out["hyperparameters"]["M_z"]["noise_variance"] == pytest.approx(
        float(expected.noise_variance[2]), rel=1e-9)
    # the validation flight, measured independently: the learned torque is closer to it
    log = simulate(omav, trajectory("pitch"), plant="default", config=SimulationConfig(seed=50))
    measured = measured_wrench(log, omav)
    mean, _ = model.predict(measured.wrench_cmd)
    learned = np.abs(measured.wrench_cmd[:, 3:] + mean - measured.wrench_meas[:, 3:]).mean(0)
    np.testing.assert_allclose(out["validation"]["learned_mean"], learned, rtol=1e-9)
    assert all(r > 0.5 for r in out["validation"]["reduction"])  # the mismatch is learned
    assert out["validation"]["seed"] == 50 and not out["validation"]["diverged"]


def test_learn_models_the_forces_when_asked(tmp_path, capsys):
    assert main([*ARGS, "--outputs", "forces", "--flights", "1", "--out",
                 str(tmp_path / "forces.npz")]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["outputs"] == ["F_x", "F_y", "F_z"] == list(GPModel.load(out["model"]).output_names)
    assert len(out["validation"]["nominal_mean"]) == 3


@pytest.mark.parametrize(("argv", "message"), [
    (["--points", "0"], "--points: must be a positive integer (got 0)"),
    (["--flights", "-1"], "--flights: must be a positive integer (got -1)"),
    (["--excitation", "-0.1"], "--excitation: must be within [0, 0.5] rad (got -0.1)"),
    (["--points", "100000", "--flights", "1"],
     "--points: must be at most the 1728 training samples the flights gave"),
    (["--plant", "ideal"], "--plant: must be one of nominal, default"),
])  # fmt: skip
def test_learn_names_a_bad_option(tmp_path, argv, message):
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "learn", "--trajectory",
         "pitch", "--out", str(tmp_path / "m.npz"), *argv],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "m.npz").exists()


def test_learn_refuses_a_directory_as_the_model_file(tmp_path, capsys):
    assert main([*ARGS, "--out", str(tmp_path)]) == 2
    assert f"--out: is a directory, not a model file ({tmp_path})" in capsys.readouterr().err


def test_learn_reports_a_failing_plant_in_one_line(tmp_path):
    (tmp_path / "faulty_plant.py").write_text(
        "def thrust_table(u):\n    raise ValueError('thrust table out of range')\n")
    proc = subprocess.run(
        [sys.executable, "-m", "omnispin.toolbox.cli.main", "omav", "learn", "--trajectory",
         "pitch", "--flights", "1", "--plant", "faulty_plant:thrust_table",
         "--out", str(tmp_path / "m.npz")],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("omnispin: error: --plant: "), lines
    assert "thrust table out of range" in lines[0]


@pytest.fixture(scope="module")
def flight_logs(tmp_path_factory):
    """Two flights of the default plant written as flight logs: an excited pitching one to
    learn from, and a plain one to check on."""
    folder = tmp_path_factory.mktemp("logs")
    omav = OmavParams.reference()
    train = simulate(omav, excited(trajectory("pitch")), plant="default")
    check = simulate(omav, trajectory("pitch"), plant="default", config=SimulationConfig(seed=9))
    paths = [log.write_csv(folder / f"{name}.csv") for log, name in ((train, "train"),
                                                                     (check, "check"))]
    return train, paths[0], check, paths[1]


def test_learn_from_a_log_is_the_pipeline_on_the_logged_flight(tmp_path, capsys, flight_logs):
    """``--log`` learns what the Python pipeline learns from the same flight, and
    ``--validation-log`` checks it on the other log as Table 5.1 does."""
    train, train_path, check, check_path = flight_logs
    assert main(["omav", "learn", "--log", str(train_path), "--validation-log", str(check_path),
                 "--points", "40", "--restarts", "1", "--out", str(tmp_path / "m.npz"),
                 "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    omav = OmavParams.reference()
    measured = measured_wrench(train, omav)
    data = TrainingData(wrench_cmd=measured.wrench_cmd, mismatch=measured.residual(), logs=())
    expected = learn_mismatch(data, n_points=40, restarts=1, seed=0)
    model = GPModel.load(out["model"])
    np.testing.assert_array_equal(model.X, expected.X)
    np.testing.assert_allclose(model.lengthscale, expected.lengthscale, rtol=1e-9)
    errors = prediction_errors(model, measured_wrench(check, omav), model.output_names)
    assert out["validation"] == {"log": str(check_path), **errors}
    assert (out["logs"], out["flights"], out["trajectory"], out["plant"]) == (
        [str(train_path)], 1, None, None)
    assert all(r > 0.5 for r in errors["reduction"])


def test_a_real_vehicles_log_needs_only_the_imu_and_the_commands(tmp_path, flight_logs):
    """A log of another program: the IMU and command columns in another order, no facts line;
    a jittered clock is refused with the row named."""
    train, train_path, _, _ = flight_logs
    columns, _ = read_columns(train_path)
    keep = list(reversed(IMU_LOG_COLUMNS))
    mine = write_columns(tmp_path / "mine.csv", {c: columns[c] for c in keep}, {})
    mine.write_text("\n".join(mine.read_text().splitlines()[1:]) + "\n")  # no facts line
    omav = OmavParams.reference()
    from_file = read_measured_wrench(mine, omav)
    np.testing.assert_array_equal(from_file.wrench_meas, measured_wrench(train, omav).wrench_meas)
    assert from_file.wrench_true is None
    jittered = dict(columns)
    jittered["t_s"] = columns["t_s"].copy()
    jittered["t_s"][100:] += 0.0004  # one period 10 % long
    bad = write_columns(tmp_path / "bad.csv", {c: jittered[c] for c in IMU_LOG_COLUMNS}, {})
    with pytest.raises(ParameterError) as error:
        read_measured_wrench(bad, omav)
    assert error.value.field == f"{bad}: t_s"
    assert error.value.constraint.startswith("must be sampled uniformly: period 0.0044 s after "
                                             "row 100")  # fmt: skip


@pytest.mark.parametrize(("argv", "message"), [
    (["--plant", "default"], "--plant: applies to flown training, not to --log"),
    (["--flights", "2"], "--flights: applies to flown training, not to --log"),
    (["--points", "100000"], "--points: must be at most the 1728 training samples the logs gave"),
])  # fmt: skip
def test_learn_from_logs_names_a_bad_option(tmp_path, capsys, flight_logs, argv, message):
    _, train_path, _, _ = flight_logs
    assert main(["omav", "learn", "--log", str(train_path), "--out", str(tmp_path / "m.npz"),
                 *argv]) == 2  # fmt: skip
    assert message in capsys.readouterr().err
    assert main(["omav", "learn", "--validation-log", str(train_path), "--out",
                 str(tmp_path / "m.npz")]) == 2  # fmt: skip
    assert "--validation-log: applies to --log only" in capsys.readouterr().err


def test_a_log_with_a_byte_order_mark_reads(tmp_path, flight_logs):
    train, train_path, _, _ = flight_logs
    mine = tmp_path / "exported.csv"
    mine.write_bytes(b"\xef\xbb\xbf" + train_path.read_bytes())
    omav = OmavParams.reference()
    np.testing.assert_array_equal(read_measured_wrench(mine, omav).wrench_meas,
                                  measured_wrench(train, omav).wrench_meas)  # fmt: skip


def test_a_log_with_a_gap_names_the_row(tmp_path, flight_logs):
    """A missing gyro sample (NaN) or a word where a number belongs is named by its row."""
    _, train_path, _, _ = flight_logs
    columns, _ = read_columns(train_path)
    omav = OmavParams.reference()
    for value, constraint in ((np.nan, "column omega_meas_y_rad_s must be finite"),
                              ("lost", "column omega_meas_y_rad_s must be a number (got 'lost')")):
        mine = {c: (list(columns[c]) if c == "omega_meas_y_rad_s" else columns[c])
                for c in IMU_LOG_COLUMNS}  # fmt: skip
        mine["omega_meas_y_rad_s"][41] = value
        path = write_columns(tmp_path / "gap.csv", mine, {})
        with pytest.raises(ParameterError) as error:
            read_measured_wrench(path, omav)
        assert (error.value.field, error.value.constraint) == (f"{path}: row 42", constraint)


def test_a_jittered_log_is_resampled_when_asked(tmp_path, capsys, flight_logs):
    """A clock jittering by up to 5 % of the period is refused, and with ``--resample`` put on
    the uniform grid: the model learned from it checks on the other log as well as the one
    learned from the clean log (reductions within 2 points)."""
    _, train_path, _, check_path = flight_logs
    columns, _ = read_columns(train_path)
    jittered = {c: columns[c] for c in IMU_LOG_COLUMNS}
    noise = np.random.default_rng(0).uniform(-0.0002, 0.0002, columns["t_s"].size)
    noise[0] = 0.0
    jittered["t_s"] = columns["t_s"] + noise
    path = write_columns(tmp_path / "jittered.csv", jittered, {})
    base = ["omav", "learn", "--validation-log", str(check_path), "--points", "40",
            "--restarts", "1", "--json"]  # fmt: skip
    assert main([*base, "--log", str(path), "--out", str(tmp_path / "j.npz")]) == 2
    assert "must be sampled uniformly" in capsys.readouterr().err
    reductions = []
    for log, extra in ((train_path, []), (path, ["--resample"])):
        assert main([*base, "--log", str(log), *extra, "--out", str(tmp_path / "m.npz")]) == 0
        reductions.append(json.loads(capsys.readouterr().out)["validation"]["reduction"])
    np.testing.assert_allclose(reductions[1], reductions[0], atol=0.02)
    assert main(["omav", "learn", "--resample", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--resample: applies to --log only" in capsys.readouterr().err
