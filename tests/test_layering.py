"""The layers import only downward: symbolic <- solvers <- toolbox <- studies (CLI on top).

Every module's imports are read from its syntax tree (including imports inside functions):

* ``symbolic/`` imports nothing else from omnispin;
* ``solvers/`` imports nothing from ``toolbox/`` or ``studies/``;
* ``toolbox/`` imports nothing from ``studies/``, except the command line ``toolbox/cli/``;
* ``toolbox/`` builds no CasADi models (no ``SX.sym``/``MX.sym`` outside docstrings): model
  builders belong in ``symbolic/``; the command line is exempt.
"""

import ast
from pathlib import Path

import omnispin
import pytest

ROOT = Path(omnispin.__file__).parent
LAYERS = ("symbolic", "solvers", "toolbox", "studies")

#: Known violations of the Omav code on main, removed by the Omav refactor of the same issue
#: (the allocator registry and the true plant move to their layers): (module, what it uses).
KNOWN_OMAV_VIOLATIONS = {
    ("solvers/allocation.py", "omnispin.toolbox.omav.params"),
    ("toolbox/omav/plant.py", "casadi symbols"),
    ("toolbox/omav/trajectories.py", "casadi symbols"),
}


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


def _builds_casadi_symbols(tree: ast.AST) -> bool:
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and node.attr == "sym"
            and isinstance(node.value, ast.Attribute)
            and node.value.attr in ("SX", "MX")
        ):
            return True
    return False


def _violations(path: Path) -> list[tuple[str, str]]:
    """``(module, what)`` for every rule ``path`` breaks, without the known violations."""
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
    if layer == "toolbox" and not cli and _builds_casadi_symbols(tree):
        found.append((rel, "casadi symbols"))
    return [v for v in found if v not in KNOWN_OMAV_VIOLATIONS]


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_module_imports_only_downward(path):
    assert _violations(path) == []


def test_the_rules_catch_an_upward_import(tmp_path, monkeypatch):
    layer = tmp_path / "solvers"
    layer.mkdir()
    module = layer / "leak.py"
    module.write_text("def f():\n    from omnispin.studies import STUDIES\n    return STUDIES\n")
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path)
    assert _violations(module) == [("solvers/leak.py", "omnispin.studies")]
    builder = tmp_path / "toolbox" / "model.py"
    builder.parent.mkdir()
    builder.write_text('"""x = ca.SX.sym("x") in a docstring is fine."""\n'
                       "import casadi as ca\nx = ca.SX.sym('x')\n")
    assert _violations(builder) == [("toolbox/model.py", "casadi symbols")]


def test_known_violations_are_still_there():
    """Remove an entry of the allow-list as soon as its module is fixed."""
    for rel, what in KNOWN_OMAV_VIOLATIONS:
        path = ROOT / rel
        if not path.exists():
            continue
        tree = ast.parse(path.read_text())
        present = (
            _builds_casadi_symbols(tree)
            if what == "casadi symbols"
            else what in _imports(path, tree)
        )
        assert present, f"{rel} no longer uses {what}: remove it from KNOWN_OMAV_VIOLATIONS"
