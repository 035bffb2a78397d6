"""The layers import only downward: symbolic <- solvers <- toolbox <- studies (CLI on top).

Every module's imports are read from its syntax tree (including imports inside functions):

* ``symbolic/`` imports nothing else from omnispin;
* ``solvers/`` imports nothing from ``toolbox/`` or ``studies/``;
* ``toolbox/`` imports nothing from ``studies/``, except the command line ``toolbox/cli/``.
"""

import ast
from pathlib import Path

import omnispin
import pytest

ROOT = Path(omnispin.__file__).parent
LAYERS = ("symbolic", "solvers", "toolbox", "studies")


def _modules() -> list[Path]:
    return sorted(p for layer in LAYERS for p in (ROOT / layer).rglob("*.py"))


def _package(path: Path) -> list[str]:
    parts = ["omnispin", *path.relative_to(ROOT).with_suffix("").parts]
    return parts if path.name == "__init__.py" else parts[:-1]


def _imports(path: Path, tree: ast.AST) -> set[str]:
    """The omnispin modules ``path`` imports (``from omnispin import x`` counts as ``x``)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            package = _package(path)
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            names.add(module)
            if module == "omnispin":
                names.update(f"omnispin.{alias.name}" for alias in node.names)
    return {n for n in names if n.startswith("omnispin.")}


def _violations(path: Path) -> list[tuple[str, str]]:
    """``(module, imported module)`` for every rule ``path`` breaks."""
    rel = path.relative_to(ROOT).as_posix()
    tree = ast.parse(path.read_text(), filename=str(path))
    layer = rel.split("/")[0]
    cli = rel.startswith("toolbox/cli/")
    found = []
    for name in sorted(_imports(path, tree)):
        target = name.split(".")[1]
        if (
            (layer == "symbolic" and target != "symbolic")
            or (layer == "solvers" and target in ("toolbox", "studies"))
            or (layer == "toolbox" and not cli and target == "studies")
        ):
            found.append((rel, name))
    return found


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_module_imports_only_downward(path):
    assert _violations(path) == []


def test_the_rules_catch_an_upward_import(tmp_path, monkeypatch):
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path)
    cases = {
        "solvers/leak.py": "def f():\n    from omnispin.studies import STUDIES\n",
        "symbolic/leak.py": "from omnispin import solvers\n",
        "toolbox/leak.py": "from ..studies import monospinner_fit\n",
        "toolbox/cli/fine.py": "from omnispin.studies import STUDIES\n",
        "solvers/fine.py": "from omnispin.symbolic.monospinner import PARAMETERS\n",
    }
    for rel, text in cases.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    found = {rel: _violations(tmp_path / rel) for rel in cases}
    assert found == {
        "solvers/leak.py": [("solvers/leak.py", "omnispin.studies")],
        "symbolic/leak.py": [("symbolic/leak.py", "omnispin.solvers")],
        "toolbox/leak.py": [("toolbox/leak.py", "omnispin.studies")],
        "toolbox/cli/fine.py": [],
        "solvers/fine.py": [],
    }

