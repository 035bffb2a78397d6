"""Shared fixtures, and the settings of the property tests.

The property tests (Hypothesis) try the same examples on every default run, so a result of
``pytest`` (and of CI) depends on the commit only: profile ``omnispin``, derandomized, no
example database. ``pytest --hypothesis-profile=explore`` draws fresh examples instead and
keeps the failing ones in ``.hypothesis/``; a counterexample found that way is pinned in its
test as an ``@example``.
"""

import numpy as np
import pytest
from hypothesis import settings
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.omav.params import OmavParams

settings.register_profile("omnispin", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile("omnispin")


@pytest.fixture(scope="session")
def reference() -> MonospinnerParams:
    return MonospinnerParams.reference()


@pytest.fixture(scope="session")
def reference_analysis(reference):
    return analyze(reference)


@pytest.fixture(scope="session")
def omav() -> OmavParams:
    return OmavParams.reference()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def mismatch_data():
    """Wrench commands of excited pitching and figure-8 flights and a known torque mismatch."""
    from omnispin.toolbox.bench.compensation import feedforward_wrench, synthetic_mismatch

    commands = np.vstack([
        feedforward_wrench("pitch", excitation=1.0, seed=0),
        feedforward_wrench("figure8", excitation=1.0, seed=1, rate_hz=100.0),
    ])
    noise = 0.02 * np.random.default_rng(0).normal(size=commands.shape)
    return commands, synthetic_mismatch(commands) + noise


@pytest.fixture(scope="session")
def mismatch_model(mismatch_data):
    """Three torque GPs (60 k-medoid points) fitted with GPy to ``mismatch_data``."""
    from omnispin.toolbox.learning import fit_mismatch_gp

    commands, targets = mismatch_data
    return fit_mismatch_gp(commands, targets, n_points=60, restarts=1, seed=0)
