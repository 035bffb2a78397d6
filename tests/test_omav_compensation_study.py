"""The GP-compensation study with the default plant and with a user's mismatch (slow)."""

import json

import pytest
from omnispin.toolbox.cli.main import main

USER_PLANT = '''
"""A mismatch the presets do not contain: a centre-of-mass offset and tilt-dependent loss."""
import casadi as ca
import numpy as np
from omnispin.symbolic.omav import ACTUATORS, WRENCH, actuation_map
from omnispin.toolbox.omav import OmavParams

_p = OmavParams.reference().vector()
_u = ca.SX.sym("u", 18)
_tilt = _u[ACTUATORS["alpha"]]
_loss = 1 - 0.05 * ca.sin(_tilt) ** 2  # each arm loses 5 % of its thrust at 90 degrees
_thrust = _u[ACTUATORS["f"]] * ca.repmat(_loss.T, 2, 1).reshape((12, 1))
_w = actuation_map()(ca.vertcat(_thrust, _tilt), _p)
_offset = ca.DM([0.012, -0.009, 0.0])  # the centre of mass 1.5 cm off the model's
_torque = _w[WRENCH["M"]] - ca.cross(_offset, _w[WRENCH["F"]])
plant = ca.Function("user_mismatch", [_u], [ca.vertcat(_w[WRENCH["F"]], _torque + 0.15)])
'''


def _check(summary):
    assert min(summary["prediction_error_reduction"]) >= 0.6
    assert min(summary["figure8_tracking_reduction"]) >= 0.8
    assert all(r > 0 for r in summary["pitch_median_reduction"][:2])
    assert summary["roll_step"]["stable_with_filter"]


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["default", "user_mismatch_plant:plant"])
def test_compensation_gains_hold(plant, tmp_path, monkeypatch, capsys):
    (tmp_path / "user_mismatch_plant.py").write_text(USER_PLANT)
    monkeypatch.syspath_prepend(str(tmp_path))
    args = ["study", "omav-compensation", "--quick", "--json", "--no-progress",
            "--out", str(tmp_path / "out"), "--plant", plant]  # fmt: skip
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["plant"] == plant
    _check(summary)
