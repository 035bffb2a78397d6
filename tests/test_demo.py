"""``omnispin demo``: the README's main job on the shipped reference vehicles."""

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
                 "omav_figure8_default/omav_fly_actuators.png"):  # fmt: skip
        assert (tmp_path / name).read_bytes()[1:4] == b"PNG", name
