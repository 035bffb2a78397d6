"""Flight logs as CSV: both vehicles' logs written, read back equal, and read by other tools."""

import csv
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from omnispin.symbolic.monospinner import INERTIAL_BLOCKS
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.flight_log import read_columns, write_columns
from omnispin.toolbox.monospinner import MonospinnerParams, design_controller, hover_state
from omnispin.toolbox.monospinner.closed_loop import SimulationConfig as MonospinnerConfig
from omnispin.toolbox.monospinner.closed_loop import Trajectories, simulate_batch
from omnispin.toolbox.omav import OmavParams, simulate, trajectory
from omnispin.toolbox.omav.simulation import LOG_COLUMNS, SimulationLog
from omnispin.toolbox.params import ParameterError


def test_an_omav_flight_reads_back_equal_and_its_columns_are_its_vectors(tmp_path):
    """The default plant's figure-8 (statuses of several kinds) round-trips exactly, and a
    plain CSV reader finds each named column where the log's vector has it."""
    log = simulate(OmavParams.reference(), trajectory("figure8"), plant="default",
                   duration_s=1.0)  # fmt: skip
    path = log.write_csv(tmp_path / "flight.csv")
    again = SimulationLog.read_csv(path)
    for name in ("t", "state", "position_ref", "rotation_ref", "estimate", "wrench_des",
                 "wrench_cmd", "u_cmd", "wrench_true", "omega_meas", "accel_meas"):  # fmt: skip
        assert np.array_equal(getattr(again, name), getattr(log, name)), name
    assert again.status == log.status and len(set(log.status)) > 1
    assert (again.diverged, again.diverged_at) == (False, None)
    lines = path.read_text().splitlines()
    rows = list(csv.DictReader(lines[1:]))
    k = 100
    assert float(rows[k]["q_w"]) == log.state[k, 6] and float(rows[k]["f_3l_N"]) == log.u_cmd[k, 5]
    assert float(rows[k]["alpha_2_rad"]) == log.u_cmd[k, 13]
    assert float(rows[k]["R_ref_xy"]) == log.rotation_ref[k, 0, 1]  # row x, column y
    assert float(rows[k]["wrench_true_M_z_N_m"]) == log.wrench_true[k, 5]
    assert rows[k]["status"] == log.status[k]
    assert len(rows[0]) == 2 + sum(len(c) for c in LOG_COLUMNS.values())


def test_a_diverged_omav_flight_keeps_its_facts(tmp_path):
    log = simulate(OmavParams.reference(), trajectory("pitch"), duration_s=0.2,
                   disturbance=lambda t, state: np.array([1e300, 0, 0, 0, 0, 0]))  # fmt: skip
    again = SimulationLog.read_csv(log.write_csv(tmp_path / "lost.csv"))
    assert log.diverged and (again.diverged, again.diverged_at) == (True, log.diverged_at)
    assert again.t.size == log.t.size


def test_monospinner_flights_of_a_batch_read_back_equal(tmp_path):
    """Three vehicles of the compiled batch, the Kalman filter's estimate and the NaN command
    at ``t[0]`` included."""
    vehicle = MonospinnerParams.reference()
    design = design_controller(vehicle)
    x0 = np.repeat(hover_state(design)[:, None], 3, axis=1)
    x0[INERTIAL_BLOCKS["omega"]] *= np.array([0.8, 1.0, 1.2])
    flights = simulate_batch(design, vehicle, x0, MonospinnerConfig(duration_s=0.3))
    again = Trajectories.read_csv(flights.write_csv(tmp_path / "three.csv"))
    for name in ("t", "plant", "estimate", "f_com", "s_ref", "alive"):
        assert np.array_equal(getattr(again, name), getattr(flights, name), equal_nan=True), name
    assert again.tick == flights.tick and np.isnan(again.f_com[0]).all()


def test_a_file_that_is_not_a_log_is_named(tmp_path):
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ParameterError, match="is not a flight log"):
        read_columns(other)
    monospinner = write_columns(tmp_path / "m.csv", {"t_s": np.zeros(2)},
                                {"format": "omnispin-monospinner-flight-1"})  # fmt: skip
    with pytest.raises(ParameterError, match="is not an Omav flight log"):
        SimulationLog.read_csv(monospinner)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(ParameterError, match="binary.csv: must be a text"):
        read_columns(binary, require_facts=False)
    with pytest.raises(ValueError, match="unequal lengths"):
        write_columns(tmp_path / "x.csv", {"a": np.zeros(2), "b": np.zeros(3)}, {})


def test_the_fly_commands_write_their_logs(tmp_path, capsys):
    out = tmp_path / "omav"
    assert main(["omav", "fly", "--trajectory", "pitch", "--duration", "0.2", "--out", str(out),
                 "--json"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    log = SimulationLog.read_csv(summary["log"])
    assert summary["samples"] == log.t.size == 50
    out = tmp_path / "monospinner"
    assert main(["monospinner", "fly", "--duration", "2", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    flight = Trajectories.read_csv(summary["log"])
    assert flight.plant.shape == (201, 1, 14) and bool(flight.alive[0])


@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1,
                       max_size=20),
       text=st.lists(st.text(alphabet=st.characters(blacklist_categories=("Cs",)), min_size=1,
                             max_size=8), min_size=1, max_size=20))  # fmt: skip
@settings(max_examples=60, deadline=None)
def test_any_numbers_and_words_read_back_exactly(tmp_path_factory, values, text):
    """Every double (NaN, infinities, subnormals) and any word (commas, quotes, line breaks:
    the csv module quotes them) reads back as written."""
    n = min(len(values), len(text))
    words = [w if _not_a_number(w) else f"w{w}" for w in text[:n]]
    path = tmp_path_factory.mktemp("log") / "log.csv"
    write_columns(path, {"x": np.array(values[:n]), "word": words}, {"n": n})
    columns, facts = read_columns(path)
    np.testing.assert_array_equal(columns["x"], np.array(values[:n]))
    assert columns["word"] == words and facts == {"n": n}


def _not_a_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return True
    return False


def test_compare_prints_each_logs_errors_and_overlays_them(tmp_path, capsys):
    """``omav compare`` gives each log's ``tracking_errors`` and writes one figure; a file that
    is no Omav flight log, or a log given twice, is one line naming it."""
    from omnispin.toolbox.omav import tracking_errors

    pitch = trajectory("pitch")
    paths = [simulate(OmavParams.reference(), pitch, plant=plant, duration_s=0.4)
             .write_csv(tmp_path / f"{plant}.csv") for plant in ("nominal", "default")]  # fmt: skip
    assert main(["omav", "compare", *map(str, paths), "--out", str(tmp_path / "cmp"),
                 "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    for flight, path in zip(out["flights"], paths, strict=True):
        expected = tracking_errors(SimulationLog.read_csv(path))
        assert flight == {"log": str(path), **expected}
    assert out["flights"][1]["attitude_rms_deg"][2] > 10 * out["flights"][0]["attitude_rms_deg"][2]
    assert (tmp_path / "cmp" / "omav_compare.png").exists() and out["figure"].endswith(".png")
    assert main(["omav", "compare", str(paths[0]), str(paths[0])]) == 2
    assert "LOG: each log may be given once" in capsys.readouterr().err
    other = write_columns(tmp_path / "m.csv", {"t_s": np.zeros(2)}, {"format": "x"})
    assert main(["omav", "compare", str(other)]) == 2
    assert f"{other}: is not an Omav flight log" in capsys.readouterr().err


def test_monospinner_compare_prints_each_logs_distances(tmp_path, capsys):
    """``monospinner compare`` gives each log's distances from the reference (the largest, and
    over the last second) and one figure; an Omav log is refused."""
    vehicle = MonospinnerParams.reference()
    design = design_controller(vehicle)
    x0 = np.repeat(hover_state(design)[:, None], 2, axis=1)
    x0[INERTIAL_BLOCKS["omega"]] *= np.array([0.9, 1.1])
    flights = simulate_batch(design, vehicle, x0, MonospinnerConfig(duration_s=2.0))
    path = flights.write_csv(tmp_path / "two.csv")
    assert main(["monospinner", "compare", str(path), "--out", str(tmp_path), "--json"]) == 0
    row = json.loads(capsys.readouterr().out)["flights"][0]
    distance = flights.distance()
    assert row["vehicles"] == 2 and row["alive"] == [True, True]
    np.testing.assert_allclose(row["max_distance_m"], distance.max(axis=0))
    np.testing.assert_allclose(row["final_distance_m"], distance[flights.t >= 1.0].mean(axis=0))
    assert (tmp_path / "monospinner_compare.png").exists()
    omav = simulate(OmavParams.reference(), trajectory("pitch"), duration_s=0.1)
    assert main(["monospinner", "compare", str(omav.write_csv(tmp_path / "omav.csv"))]) == 2
    assert "is not a Monospinner flight log" in capsys.readouterr().err
