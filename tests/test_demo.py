"""``omnispin demo``: the README's main job on the shipped reference vehicles."""

import re

from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
from omnispin.toolbox.monospinner.flight import flight_summary, hand_launch


def test_demo_reports_both_vehicles_and_writes_its_figures(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    vehicle = MonospinnerParams.reference()
    design = design_controller(vehicle)
    summary = flight_summary(hand_launch(design, vehicle), design)
    assert summary["recovered"]
    line = next(line for line in text.splitlines() if line.startswith("Hand launch"))
    assert line.endswith(f"recovered, {100 * summary['final_position_error_m']:.1f} cm from the "
                         "release point after 10 s")  # fmt: skip
    assert "Controllability (PBH)" in text
    assert "Hover solution, level (QP allocation (5.8)): exact" in text
    assert "hovers at any attitude             yes" in text
    for name in ("monospinner_analysis.png", "monospinner_hand_launch.png", "omav_analysis.png",
                 "omav_figure8_nominal/omav_fly_errors.png",
                 "omav_figure8_default/omav_fly_actuators.png",
                 "omav_figure8_default_compensated/omav_fly_errors.png"):  # fmt: skip
        assert (tmp_path / name).read_bytes()[1:4] == b"PNG", name
    # the learned compensation: its model file, and the attitude error it takes away
    model = GPModel.load(tmp_path / "omav_mismatch_model.npz")
    assert model.n_points == 200 and model.output_names == ("M_x", "M_y", "M_z")

    def attitude_rms(label):
        line = next(line for line in text.splitlines() if line.startswith(f"  {label}:"))
        return [float(v) for v in re.search(r"attitude RMS \(([^)]+)\)", line)[1].split(",")]

    plain, compensated = (attitude_rms(label) for label in (
        "default plant", "default plant, GP compensation (5.15)"))
    assert all(c < 0.1 * p for c, p in zip(compensated, plain, strict=True)), (plain, compensated)
