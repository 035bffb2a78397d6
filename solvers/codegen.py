"""C code generation of CasADi Functions for flight computers, and the one C compile helper.

:func:`generate_c` writes self-contained C (CasADi's code generator, no CasADi runtime needed)
and a header, and optionally a header with a parameter vector as a constant array, so a
flight computer can call the Function with the vehicle's parameters.

:func:`compile_c` is the single place where the toolbox runs a C compiler (host gcc or a cross
gcc such as ``arm-none-eabi-gcc``): it builds a shared library or an executable from C sources
with the given flags, cached by a hash of everything that determines the result.
:func:`compile_shared` builds a shared library from one generated source, for checks and
benchmarks.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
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


class CompileError(RuntimeError):
    """The C compiler is missing or rejected the sources (the message holds its output)."""


def cache_directory() -> Path:
    """Where :func:`compile_c` keeps its builds: ``$OMNISPIN_CACHE_DIR/c`` or ``~/.cache``."""
    root = os.environ.get("OMNISPIN_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "omnispin"
    return base / "c"


def _compiler_identity(compiler: str) -> tuple[str, str]:
    path = shutil.which(compiler)
    if path is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH")
    version = subprocess.run([path, "--version"], capture_output=True, text=True, check=False)
    return path, version.stdout


def compile_c(
    sources: Sequence[str | Path],
    *,
    kind: str = "shared",
    flags: Sequence[str] = ("-O2",),
    libraries: Sequence[str] = ("m",),
    compiler: str = "gcc",
    inputs: Sequence[str | Path] = (),
    name: str | None = None,
    cache_dir: str | Path | None = None,
) -> Path:
    """Compile C sources into a shared library or an executable, cached by content hash.

    Parameters
    ----------
    sources
        The ``.c`` files, compiled and linked in one compiler invocation.
    kind
        ``"shared"`` (adds ``-shared -fPIC``) or ``"executable"``.
    flags
        Compiler and linker flags, e.g. ``("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")``
        or a target's ``-mcpu=...``; include directories as ``-I`` flags.
    libraries
        Libraries to link (``-l`` names), after the sources.
    compiler
        The compiler command (``gcc``, ``arm-none-eabi-gcc``, ...).
    inputs
        Further files the result depends on (a linker script); every ``.h`` file in the
        sources' directories is included in the hash automatically.
    name
        File name of the result (default: the first source's stem, ``.so`` for libraries).
    cache_dir
        Cache root (default :func:`cache_directory`).

    Returns
    -------
    Path
        ``CACHE/KEY/NAME``, where ``KEY`` hashes the compiler's path and version, ``kind``,
        the flags, the libraries and the bytes of every source, header and input. Auxiliary
        compiler outputs (``-fstack-usage`` ``.su`` files, ``-fcallgraph-info`` ``.ci`` files)
        are in the same directory.

    Raises
    ------
    CompileError
        The compiler is missing or failed (its output is the message).

    Examples
    --------
    >>> import tempfile, pathlib, subprocess
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "hello.c").write_text('int main(void) { return 3; }')
    >>> program = compile_c([folder / "hello.c"], kind="executable", cache_dir=folder / "cache")
    >>> subprocess.run([program]).returncode
    3
    """
    if kind not in ("shared", "executable"):
        raise ValueError(f"kind must be 'shared' or 'executable', got {kind!r}")
    sources = [Path(s).resolve() for s in sources]
    if not sources:
        raise ValueError("compile_c needs at least one source")
    path, version = _compiler_identity(compiler)
    digest = hashlib.sha256()
    for part in (path, version, kind, *flags, "--", *libraries):
        digest.update(part.encode() + b"\0")
    headers = sorted({h for s in sources for h in s.parent.glob("*.h")})
    for file in [*sources, *headers, *(Path(i).resolve() for i in inputs)]:
        digest.update(file.name.encode() + b"\0" + file.read_bytes() + b"\0")
    key = digest.hexdigest()[:24]
    if name is None:
        name = sources[0].stem + (".so" if kind == "shared" else "")
    root = Path(cache_dir) if cache_dir is not None else cache_directory()
    target = root / key / name
    if target.exists():
        return target
    root.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=f"{key}.", dir=root))
    command = [path, *flags]
    if kind == "shared":
        command += ["-shared", "-fPIC"]
    command += [str(s) for s in sources]
    command += ["-o", str(build / name), *(f"-l{lib}" for lib in libraries)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=build, check=False)
    if result.returncode != 0:
        shutil.rmtree(build, ignore_errors=True)
        raise CompileError(f"{' '.join(command)}\n{result.stdout}{result.stderr}")
    try:
        build.rename(root / key)
    except OSError:  # built concurrently by another process: keep theirs
        shutil.rmtree(build, ignore_errors=True)
    return target


def compile_shared(source: str | Path, library: str | Path) -> Path:
    """Compile generated C into a shared library with ``gcc -O2``; return its path."""
    library = Path(library)
    shutil.copyfile(compile_c([source], kind="shared", flags=("-O2",)), library)
    return library
