"""``omnispin omav informative``: the search's informative trajectory, written to fly next."""

import json

import numpy as np
import pytest
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.symbolic.gp import GPModel
from omnispin.toolbox.cli.main import main
from omnispin.toolbox.learning.informative import (
    InformativeLoop,
    InformativeSettings,
    search_informative,
)
from omnispin.toolbox.omav import OmavParams, read_trajectory_file, trajectory


def prior_model(outputs=(3, 4, 5)):
    """A small torque model of twelve hover commands (as search_informative's example)."""
    rng = np.random.default_rng(0)
    X = np.c_[rng.normal(0, 3, (12, 2)), 39 + rng.normal(0, 1, 12), rng.normal(0, 0.1, (12, 3))]
    return GPModel.from_data(
        X, 0.2 + 0.02 * rng.normal(size=(12, 3)), output_index=list(outputs),
        lengthscale=np.tile([20, 20, 20, 1, 1, 1.0], (3, 1)), signal_variance=[0.01] * 3,
        noise_variance=[1e-4] * 3, mean=[0.2] * 3)  # fmt: skip


def test_informative_writes_the_searchs_minimum_as_a_trajectory_file(tmp_path, capsys):
    """The file is the family's trajectory of the search's minimum (the same search in
    Python, same seed), sampled; it starts on the task and deviates from it later."""
    path = prior_model().save(tmp_path / "prior.npz")
    out = tmp_path / "next.csv"
    assert main(["omav", "informative", "--model", str(path), "--out", str(out),
                 "--candidates", "3", "--seed", "4", "--json"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    loop = InformativeLoop(OmavParams.reference(), trajectory("attitude8"), capacity=12,
                           n_features=128, settings=CompensatorSettings(max_iterations=1))
    result = search_informative(loop, GPModel.load(path), seed=4,
                                settings=InformativeSettings(n_candidates=3))  # fmt: skip
    assert summary["costs"] == result.costs.tolist() and summary["best"] == result.best
    assert summary["best"] == int(np.argmin(summary["costs"]))
    assert summary["informative_cost"] < summary["prior_cost"]
    chosen = loop.family.with_theta(result.theta)
    written = read_trajectory_file(summary["trajectory_file"])
    assert written.duration_s == chosen.duration_s == 10.0
    for t in (0.0, 2.51, 7.3):
        np.testing.assert_allclose(written.sample(t).rotation, chosen.sample(t).rotation,
                                   atol=1e-8)  # fmt: skip
    task = trajectory("attitude8")
    np.testing.assert_allclose(written.sample(0.0).rotation, task.sample(0.0).rotation, atol=1e-12)
    assert not np.allclose(written.sample(5.0).rotation, task.sample(5.0).rotation, atol=1e-3)
    assert summary["deviation"]["frequency_hz"] == result.theta[:6].tolist()


@pytest.mark.parametrize(("argv", "message"), [
    (["--candidates", "0"], "--candidates: must be a positive integer (got 0)"),
    (["--out", "next.json"], "--out: must be a .csv trajectory file (got next.json)"),
    (["--rate", "-1"], "--rate: must be > 0 [Hz]"),
])  # fmt: skip
def test_informative_names_a_bad_option(tmp_path, capsys, argv, message):
    path = prior_model().save(tmp_path / "prior.npz")
    assert main(["omav", "informative", "--model", str(path), "--out", "next.csv", *argv]) == 2
    assert message in capsys.readouterr().err


def test_informative_needs_a_torque_model(tmp_path, capsys):
    path = prior_model(outputs=(0, 1, 2)).save(tmp_path / "forces.npz")
    assert main(["omav", "informative", "--model", str(path), "--out",
                 str(tmp_path / "n.csv")]) == 2  # fmt: skip
    assert "--model: must model the three torques M_x, M_y, M_z" in capsys.readouterr().err
