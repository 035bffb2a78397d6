"""The source files the documentation names exist (a renamed module leaves no stale path)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([*ROOT.glob("docs/*.md"), ROOT / "README.md"])
#: A backticked relative path of a source, parameter or documentation file (``NAME`` is the
#: placeholder of docs/vehicles.md).
PATH = re.compile(r"`([A-Za-z0-9_.-]+/[A-Za-z0-9_./-]+\.(?:py|toml|md|c|h))`")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_documented_source_paths_exist(doc):
    named = {m for m in PATH.findall(doc.read_text()) if "NAME" not in m}
    missing = sorted(m for m in named if not (ROOT / m).exists())
    assert not missing, f"{doc.name} names files that do not exist: {missing}"
