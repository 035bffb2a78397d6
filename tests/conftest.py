import numpy as np
import pytest
from omnispin.toolbox.monospinner.analysis import analyze
from omnispin.toolbox.monospinner.params import MonospinnerParams


@pytest.fixture(scope="session")
def reference() -> MonospinnerParams:
    return MonospinnerParams.reference()


@pytest.fixture(scope="session")
def reference_analysis(reference):
    return analyze(reference)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
