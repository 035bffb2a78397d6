"""``omnispin study mpc --quick`` end to end: the keys of the issue, the figures, resume (slow)."""

import json

import pytest
from omnispin.toolbox.cli.main import main


@pytest.mark.slow
def test_mpc_study_quick_keys_figures_and_resume(tmp_path, capsys):
    args = ["study", "mpc", "--quick", "--json", "--no-progress", "--out", str(tmp_path)]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    roa, nmpc = summary["monospinner_roa"], summary["omav_nmpc"]
    assert roa["samples"] == 300 and roa["estimator"] == "ekf"
    for key in ("lqr", "mpc"):
        assert 0.0 <= roa[key] <= 1.0 and 0.0 <= roa["kalman_filter"][key] <= 1.0
    assert roa["both"] + roa["only_lqr"] == round(roa["lqr"] * roa["samples"])
    assert roa["both"] + roa["only_mpc"] == round(roa["mpc"] * roa["samples"])
    assert 0.0 < nmpc["solve_median_ms"] <= nmpc["solve_max_ms"]
    for key in ("nominal", "gp", "pid", "gp_pid"):
        assert len(nmpc[f"{key}_attitude_rms_deg"]) == 3
        assert not nmpc["details"][key]["diverged"]
    # the learned residual helps the NMPC on every axis (issue 10)
    assert summary["targets"]["gp_nmpc_better_every_axis"]
    for name in ("monospinner_roa.png", "omav_figure8.png"):
        assert (tmp_path / "mpc" / name).stat().st_size > 10_000
    # resume: both sections are read back, not flown again
    (tmp_path / "mpc" / "monospinner_roa.png").unlink()
    assert main([*args, "--resume"]) == 0
    assert json.loads(capsys.readouterr().out) == summary
    assert not (tmp_path / "mpc" / "monospinner_roa.png").exists()
