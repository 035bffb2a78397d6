"""The Examples sections of the public docstrings run as doctests."""

import doctest
import importlib
import pkgutil

import omnispin
import pytest

MODULES = sorted(
    info.name for info in pkgutil.walk_packages(omnispin.__path__, prefix="omnispin.")
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
