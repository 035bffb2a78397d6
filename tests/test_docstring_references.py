"""Every cross-reference in the package's docstrings names something that exists.

A reference ``:func:`name``` (or ``:class:``, ``:data:``, ``:mod:``, ``:exc:``, and dotted
``:meth:``/``:attr:``) is resolved as Sphinx would: a bare name in the module's own namespace,
a name starting with ``omnispin`` from the package. References into other libraries are not
checked here.
"""

import dataclasses
import importlib
import inspect
import pkgutil
import re

import omnispin
import pytest

ROLE = re.compile(r":(func|class|data|meth|attr|mod|exc):`~?([A-Za-z_][\w.]*)`")
EXTERNAL = ("casadi", "concurrent", "distributed", "numpy", "qpsolvers", "scipy")
MODULES = sorted(info.name for info in pkgutil.walk_packages(omnispin.__path__, "omnispin."))


def _resolve(module, target: str) -> bool:
    parts = target.split(".")
    obj, rest = module, parts
    if parts[0] == "omnispin":
        for i in range(len(parts), 0, -1):
            try:
                obj, rest = importlib.import_module(".".join(parts[:i])), parts[i:]
                break
            except ImportError:
                continue
    for name in rest:
        if hasattr(obj, name):
            obj = getattr(obj, name)
        elif dataclasses.is_dataclass(obj) and name in obj.__dataclass_fields__:
            return True
        else:
            return False
    return True


@pytest.mark.parametrize("name", MODULES)
def test_docstring_references_resolve(name):
    module = importlib.import_module(name)
    source = inspect.getsource(module)
    broken = sorted(
        f":{kind}:`{target}`"
        for kind, target in set(ROLE.findall(source))
        if not (kind in ("meth", "attr") and "." not in target)  # a method of the class itself
        and target.split(".")[0] not in EXTERNAL
        and not _resolve(module, target)
    )
    assert not broken, f"{name}: {', '.join(broken)}"
