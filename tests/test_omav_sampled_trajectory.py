"""A user's Omav trajectory: cubic splines of samples, a CSV file of them, ``MODULE:FUNCTION``."""

import json
import sys

import numpy as np
import pytest
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.omav import OmavParams, simulate, simulate_batch, tracking_errors
from omnispin.toolbox.omav.trajectories import (
    load_trajectory,
    read_trajectory_file,
    sampled_trajectory,
    trajectory,
    write_trajectory_file,
)
from omnispin.toolbox.params import ParameterError


@pytest.fixture(scope="module")
def eight_file(tmp_path_factory):
    """The figure-8 written at 50 Hz, and read back."""
    path = tmp_path_factory.mktemp("trajectory") / "eight.csv"
    write_trajectory_file(path, trajectory("figure8"), rate_hz=50.0)
    return path


def test_the_splines_of_an_analytic_trajectory_reproduce_it_and_its_derivatives(eight_file):
    """The figure-8's samples at 50 Hz give back the analytic reference between the samples
    (derivatives by AD of the splines) and at both ends (where a clamp's derivative would be
    halved), and hold its final pose at rest after the end."""
    analytic, sampled = trajectory("figure8"), read_trajectory_file(eight_file)
    assert sampled.duration_s == analytic.duration_s
    times = [0.0, *np.linspace(0.01, 11.99, 301), 12.0]
    for t in times:
        a, s = analytic.sample(t), sampled.sample(t)
        np.testing.assert_allclose(s.position, a.position, atol=1e-8)
        np.testing.assert_allclose(s.velocity, a.velocity, atol=1e-6)
        np.testing.assert_allclose(s.acceleration, a.acceleration, atol=1e-3)
        np.testing.assert_allclose(s.rotation, a.rotation, atol=1e-8)
        np.testing.assert_allclose(s.omega, a.omega, atol=1e-6)
        np.testing.assert_allclose(s.omega_dot, a.omega_dot, atol=1e-3)
    after = sampled.sample(13.0)
    np.testing.assert_allclose(after.position, analytic.sample(12.0).position, atol=1e-8)
    assert np.all(after.velocity == 0.0) and np.all(after.omega == 0.0)


def test_a_cubic_is_reproduced_exactly_and_yaw_is_unwrapped():
    """Not-a-knot cubic splines reproduce a cubic; a yaw sampled through +-180 degrees turns
    on, it does not spin back through zero."""
    t = np.linspace(0.0, 3.0, 7)
    yaw = np.angle(np.exp(1j * (2.5 + 0.4 * t)))  # wraps from +pi to -pi between samples
    assert np.any(np.diff(yaw) < -np.pi)
    ref = sampled_trajectory("turn", t, np.column_stack([t**3, -2 * t**2, t]),
                             np.column_stack([0 * t, 0 * t, yaw]))  # fmt: skip
    s = ref.sample(1.7)
    np.testing.assert_allclose(s.velocity, [3 * 1.7**2, -4 * 1.7, 1.0], atol=1e-9)
    np.testing.assert_allclose(s.acceleration, [6 * 1.7, -4.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(s.omega, [0.0, 0.0, 0.4], atol=1e-9)  # yaw rate, the wrap gone


def test_a_sampled_trajectory_flies_as_the_analytic_one_in_both_loops(eight_file, tmp_path):
    """Flown by the Python loop of blocks and by the compiled batch (its C names the splines
    after the file, whose name is no C identifier), the sampled figure-8's tracking equals the
    analytic one's (the references differ by under 1e-5)."""
    omav = OmavParams.reference()
    renamed = tmp_path / "my figure-8.csv"
    renamed.write_text(eight_file.read_text())
    analytic, sampled = trajectory("figure8"), read_trajectory_file(renamed)
    a = tracking_errors(simulate(omav, analytic, duration_s=3.0))
    s = tracking_errors(simulate(omav, sampled, duration_s=3.0))
    np.testing.assert_allclose(s["attitude_rms_deg"], a["attitude_rms_deg"], rtol=1e-3)
    batches = [simulate_batch(omav, reference, duration_s=1.0) for reference in (analytic, sampled)]
    np.testing.assert_allclose(batches[1].state, batches[0].state, atol=1e-6)


@pytest.mark.parametrize(
    ("text", "field", "constraint"),
    [("t_s,x_m,y_m,z_m,roll_deg,pitch_deg\n0,0,0,0,0,0\n", "header",
      "must have one column yaw_deg or yaw_rad (got t_s, x_m, y_m, z_m, roll_deg, pitch_deg)"),
     ("t_s,x_m,y_m,z_m,roll_deg,roll_rad,pitch_deg,yaw_deg\n", "header",
      "must have one column roll_deg or roll_rad (got t_s, x_m, y_m, z_m, roll_deg, roll_rad, "
      "pitch_deg, yaw_deg)"),
     ("t_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n", "t",
      "must be a vector of at least 4 sample times (got shape (2,))"),
     ("t_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n"
      "1,0,0,0,0,0,0\n2,0,0,0,0,0,0\n", "t",
      "must be strictly increasing (sample 2: 1 s after 1 s)"),
     ("t_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n"
      "2,0,0,0,0,0,0\n3,0,0,nan,0,0,0\n", "position", "must be finite (sample 3)"),
     ("t_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg\n0,0,0,0,0,0\n", "row 1",
      "must have the header's 7 values (got 6)"),
     ("t_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg\n0,0,0,0,0,0,0\n1,0,0,0,0,0,x\n", "row 2",
      "column yaw_deg must be a number (got 'x')")],
)  # fmt: skip
def test_a_bad_file_names_the_column_or_row(tmp_path, text, field, constraint):
    path = tmp_path / "mine.csv"
    path.write_text(text)
    with pytest.raises(ParameterError) as error:
        read_trajectory_file(path)
    assert (error.value.field, error.value.constraint) == (f"{path}: {field}", constraint)


def test_a_file_in_radians_with_comments_and_more_columns(tmp_path, eight_file):
    """Columns in any order, ``_rad`` angles, comment lines and extra columns are read."""
    rows = [line.split(",") for line in eight_file.read_text().splitlines()[2:]]
    lines = ["# my own", "yaw_rad,note,pitch_rad,roll_rad,z_m,y_m,x_m,t_s"]
    for t, x, y, z, roll, pitch, yaw in (map(float, row) for row in rows):
        yaw, pitch, roll = (float(np.radians(a)) for a in (yaw, pitch, roll))
        lines.append(f"{yaw!r},n,{pitch!r},{roll!r},{z!r},{y!r},{x!r},{t!r}")
    mine = tmp_path / "mine.csv"
    mine.write_text("\n".join(lines) + "\n")
    a, b = read_trajectory_file(mine).sample(4.321), read_trajectory_file(eight_file).sample(4.321)
    np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-12)
    np.testing.assert_allclose(a.omega_dot, b.omega_dot, atol=1e-9)


def test_module_function_names_a_trajectory_or_a_function_returning_one(tmp_path, monkeypatch):
    (tmp_path / "my_paths.py").write_text(
        "import numpy as np\n"
        "from omnispin.toolbox.omav.trajectories import sampled_trajectory\n"
        "def climb():\n"
        "    t = np.linspace(0.0, 4.0, 9)\n"
        "    return sampled_trajectory('climb', t, np.column_stack([0 * t, 0 * t, 0.1 * t]),\n"
        "                              np.zeros((9, 3)))\n"
        "CLIMB = climb()\n"
        "def needs(x):\n"
        "    return x\n"
    )  # fmt: skip
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_paths", raising=False)
    assert load_trajectory("my_paths:climb").name == "climb"
    assert load_trajectory("my_paths:CLIMB") is sys.modules["my_paths"].CLIMB
    with pytest.raises(ValueError, match="must be a Trajectory or return one"):
        load_trajectory("my_paths:needs")
    with pytest.raises(ValueError, match="has no attribute 'nothing'"):
        load_trajectory("my_paths:nothing")
    assert main(["omav", "fly", "--trajectory", "my_paths:climb", "--json"]) == 0


def test_the_commands_fly_a_file_and_name_a_bad_one(tmp_path, eight_file, capsys):
    """``omav fly --trajectory FILE.csv`` flies the file (the same errors as the shipped
    figure-8 within 1e-4 degrees); a missing file is one line naming the option."""
    base = ["omav", "fly", "--duration", "1", "--json"]
    assert main([*base, "--trajectory", str(eight_file)]) == 0
    sampled = json.loads(capsys.readouterr().out)
    assert main(base) == 0
    analytic = json.loads(capsys.readouterr().out)
    assert sampled["trajectory"] == str(eight_file)
    np.testing.assert_allclose(sampled["attitude_rms_deg"], analytic["attitude_rms_deg"],
                               atol=1e-4)  # fmt: skip
    assert main(["omav", "analyze", "--trajectory", str(tmp_path / "none.csv")]) == 2
    assert capsys.readouterr().err.startswith(f"omnispin: error: --trajectory: {tmp_path}")
    assert main(["omav", "fly", "--trajectory", "loop"]) == 2
    assert "FILE.csv or MODULE:FUNCTION (got 'loop')" in capsys.readouterr().err


def test_a_spreadsheets_file_with_a_byte_order_mark_and_crlf_reads(tmp_path, eight_file):
    """A CSV saved by a spreadsheet program (UTF-8 with a byte order mark, CRLF line ends)."""
    mine = tmp_path / "exported.csv"
    mine.write_bytes(b"\xef\xbb\xbf" + eight_file.read_text().replace("\n", "\r\n").encode())
    a, b = read_trajectory_file(mine).sample(2.2), read_trajectory_file(eight_file).sample(2.2)
    np.testing.assert_array_equal(a.rotation, b.rotation)


def test_smoothing_recorded_samples_keeps_the_derivatives(tmp_path):
    """Recorded samples of the figure-8 at 100 Hz with motion-capture-like noise (0.5 mm,
    1 mrad): interpolated exactly, the spline's second derivatives amplify the noise beyond
    any use; smoothed (cross-validated), the acceleration and angular acceleration are within
    a few hundredths of the truth. The command line takes the file with the same smoothing."""
    eight = trajectory("figure8")
    t = np.linspace(0.0, 12.0, 1201)
    rows = []
    for tk in t:
        ref = eight.sample(tk)
        r = ref.rotation.T
        rows.append([*ref.position, np.arctan2(r[1, 2], r[2, 2]), np.arcsin(-r[0, 2]),
                     np.arctan2(r[0, 1], r[0, 0])])  # fmt: skip
    rows = np.array(rows)
    rng = np.random.default_rng(0)
    noisy = rows + np.r_[[0.0005] * 3, [0.001] * 3] * rng.standard_normal(rows.shape)
    errors = {}
    for smoothing in (None, "gcv"):
        mine = sampled_trajectory("recorded", t, noisy[:, :3], noisy[:, 3:], smoothing=smoothing)
        errors[smoothing] = max(
            max(np.abs(mine.sample(x).acceleration - eight.sample(x).acceleration).max(),
                np.abs(mine.sample(x).omega_dot - eight.sample(x).omega_dot).max())
            for x in np.linspace(1.0, 11.0, 41))  # fmt: skip
    assert errors["gcv"] < 0.1 < 10.0 < errors[None]
    with pytest.raises(ParameterError, match="smoothing: must be None, 'gcv' or a number"):
        sampled_trajectory("x", t, noisy[:, :3], noisy[:, 3:], smoothing="spline")
    path = tmp_path / "recorded.csv"
    lines = [",".join(repr(float(v)) for v in (tk, *row)) for tk, row in zip(t, noisy, strict=True)]
    path.write_text("t_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad\n" + "\n".join(lines) + "\n")
    assert main(["omav", "fly", "--trajectory", str(path), "--trajectory-smoothing", "gcv",
                 "--duration", "0.5", "--json"]) == 0  # fmt: skip
    assert main(["omav", "fly", "--trajectory", "pitch", "--trajectory-smoothing", "gcv"]) == 2


def test_a_plant_with_a_lookup_table_flies_in_the_compiled_batch():
    """A user's plant built on a CasADi interpolant (a call in its SX graph) flies in the
    compiled batch, through CasADi's generated C, the Python loop's flight."""
    import casadi as ca
    from omnispin.symbolic.omav import N_ACTUATORS, actuation_map

    omav = OmavParams.reference()
    u = ca.SX.sym("u", N_ACTUATORS)
    gain = ca.interpolant("thrust_gain", "bspline", [[0.0, 3.0, 6.0, 9.0]], [0.97, 0.99, 1.0, 1.02])
    plant = ca.Function("lookup_plant", [u], [actuation_map()(u, omav.vector()) * gain(u[0])])
    python = simulate(omav, trajectory("pitch"), plant=plant, duration_s=0.5)
    batch = simulate_batch(omav, trajectory("pitch"), plant=plant, duration_s=0.5)
    np.testing.assert_allclose(batch.state[0], python.state, atol=1e-9)
    assert not np.allclose(python.wrench_true, python.wrench_cmd)  # the table acts
