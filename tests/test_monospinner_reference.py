"""The shipped reference vehicle reproduces the thesis's numbers (Part A, section 6)."""

import numpy as np
import pytest
from omnispin.studies.monospinner_fit import fitted_vehicle
from omnispin.toolbox.monospinner.analysis import (
    THESIS_OMEGA_BODY,
    THESIS_RADIUS,
    THESIS_SPECTRUM,
    THESIS_SPEED,
    THESIS_THRUST,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams


def test_hover_solution_matches_thesis(reference_analysis):
    hover, lin = reference_analysis.hover, reference_analysis.linearization
    assert hover.exists
    assert np.all(np.abs(hover.omega_body - THESIS_OMEGA_BODY) <= 0.02 * np.abs(THESIS_OMEGA_BODY))
    assert hover.thrust == pytest.approx(THESIS_THRUST, abs=0.02)
    assert lin.radius == pytest.approx(THESIS_RADIUS, abs=0.0005)
    assert lin.speed == pytest.approx(THESIS_SPEED, abs=0.01)


def test_spectrum_of_A_c_matches_thesis(reference_analysis):
    eig = np.linalg.eigvals(reference_analysis.linearization.A_c)
    for lam in THESIS_SPECTRUM:
        assert np.min(np.abs(eig - lam)) <= 0.15, lam


def test_controllability_verdicts(reference_analysis):
    ctrl = reference_analysis.controllability
    assert ctrl.augmented.controllable
    assert ctrl.reduced.controllable
    assert not ctrl.full.stabilizable
    assert ctrl.u_tests.controllable == ctrl.reduced.controllable


def test_shipped_reference_is_the_output_of_the_fit(reference):
    fitted, _ = fitted_vehicle(n_starts=16, seed=0)  # as `omnispin study monospinner-fit`
    assert np.allclose(fitted.vector(), reference.vector(), rtol=1e-5, atol=1e-12)
    assert fitted.max_thrust == pytest.approx(reference.max_thrust)


def test_reference_file_round_trip(tmp_path, reference):
    path = tmp_path / "copy.toml"
    reference.to_toml(path)
    again = MonospinnerParams.from_toml(path)
    assert np.array_equal(again.vector(), reference.vector())
    assert again.provenance == reference.provenance
