"""C code generation of CasADi Functions for flight computers.

:func:`generate_c` writes self-contained C (CasADi's code generator, no CasADi runtime needed)
and a header, and optionally a header with a parameter vector as a constant array, so a
flight computer can call the Function with the vehicle's parameters. :func:`compile_shared`
builds a shared library from the generated source with gcc, for checks and benchmarks;
:func:`compile_function` does both for a Function and loads the result (cached by source).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np


def generate_c(
    function: ca.Function,
    directory: str | Path,
    parameters: np.ndarray | None = None,
    parameter_names: tuple[str, ...] = (),
) -> list[Path]:
    """Write ``NAME.c`` and ``NAME.h`` for ``function`` (and ``NAME_params.h``).

    Parameters
    ----------
    function
        The Function to export; its name is the C symbol.
    directory
        Output folder (created).
    parameters
        A parameter vector to write as ``static const casadi_real NAME_params[]``, with
        ``parameter_names`` as comments, or ``None``.
    parameter_names
        Names of the entries of ``parameters``.

    Returns
    -------
    list of Path
        The files written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    name = function.name()
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": True})
    generator.add(function)
    generator.generate(str(directory) + "/")
    files = [directory / f"{name}.c", directory / f"{name}.h"]
    if parameters is not None:
        values = np.asarray(parameters, dtype=float).ravel()
        names = parameter_names or tuple(f"p[{i}]" for i in range(values.size))
        lines = [f"  {v:.17g},  /* {n} */" for v, n in zip(values, names, strict=True)]
        guard = f"{name.upper()}_PARAMS_H"
        text = (
            f"#ifndef {guard}\n#define {guard}\n"
            f"/* Parameter vector of {name} (input 'p'). */\n"
            f"#define {name.upper()}_N_PARAMS {values.size}\n"
            f"static const double {name}_params[{values.size}] = {{\n"
            + "\n".join(lines)
            + f"\n}};\n#endif /* {guard} */\n"
        )
        path = directory / f"{name}_params.h"
        path.write_text(text)
        files.append(path)
    return files


def compile_shared(
    source: str | Path, library: str | Path, extra_flags: tuple[str, ...] = ()
) -> Path:
    """Compile generated C into a shared library with ``gcc -O2``; return its path.

    ``extra_flags`` are added to the command line (e.g. the flight-computer warnings
    ``-std=c99 -Wall -Wextra -Werror``).
    """
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc is required to compile the generated C code")
    library = Path(library)
    subprocess.run(
        [gcc, "-O2", *extra_flags, "-fPIC", "-shared", str(source), "-o", str(library), "-lm"],
        check=True,
        capture_output=True,
    )
    return library


def cache_directory() -> Path:
    """Folder of compiled Functions: ``$OMNISPIN_CACHE/functions`` or ``~/.cache/omnispin``."""
    root = os.environ.get("OMNISPIN_CACHE")
    path = (Path(root) if root else Path.home() / ".cache" / "omnispin") / "functions"
    path.mkdir(parents=True, exist_ok=True)
    return path


def compile_function(function: ca.Function, name: str | None = None) -> ca.Function:
    """Generate C for ``function``, compile it with :func:`compile_shared` and load it.

    The library is cached by the hash of the generated source, so a Function is compiled once
    per machine. Returns the compiled Function (``casadi.external``), with the same inputs
    and outputs as ``function``.
    """
    name = name or function.name()
    renamed = function if function.name() == name else _renamed(function, name)
    with tempfile.TemporaryDirectory() as tmp:
        source = generate_c(renamed, tmp)[0]
        text = source.read_text()
        key = hashlib.sha256(text.encode()).hexdigest()[:16]
        library = cache_directory() / f"{name}_{key}.so"
        if not library.exists():
            partial = library.with_suffix(f".{os.getpid()}.tmp")
            compile_shared(source, partial)
            os.replace(partial, library)
    compiled = ca.external(name, str(library))
    compiled.library = library
    return compiled


def _renamed(function: ca.Function, name: str) -> ca.Function:
    """``function`` under another name (the C symbol), wrapping it in an MX Function."""
    args = [ca.MX.sym(function.name_in(i), function.sparsity_in(i)) for i in range(function.n_in())]
    return ca.Function(
        name, args, function(*args), function.name_in(), function.name_out()
    )
