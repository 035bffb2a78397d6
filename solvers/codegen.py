"""C code generation and compilation for flight computers and for batched simulation.

* :func:`generate_c` writes self-contained C of a CasADi Function (CasADi's code generator,
  no CasADi runtime needed) with a header, and optionally a header with a parameter vector
  as a constant array, so a flight computer can call the Function with its vehicle's
  parameters.
* :func:`simd_body` translates an SX Function into the body of a lane-parallel loop, so the
  compiler evaluates :data:`LANES` flights per vector instruction
  (:mod:`omnispin.solvers.batch`).
* :func:`compile_c` is the one place the C compiler is called: it builds a shared library
  or an executable from C sources, cached on disk by the hash of the sources and flags.
  :func:`compile_library` compiles one source string with the batched-simulation flags and
  loads it with ctypes.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

#: Vehicles evaluated per vector instruction (8 doubles fill an AVX-512 register).
LANES = 8

#: Compiler flags. ``-ffast-math`` lets GCC use the vector math library (libmvec) for
#: transcendental functions; the simulator therefore tests finiteness on the bit pattern.
CFLAGS: tuple[str, ...] = (
    "-O3",
    "-march=native",
    "-mprefer-vector-width=512",
    "-ffast-math",
    "-fopenmp",
)
LIBS: tuple[str, ...] = ("-lmvec", "-lm")

_UNARY: dict[int, str] = {
    ca.OP_ASSIGN: "{0}",
    ca.OP_NEG: "(-{0})",
    ca.OP_EXP: "exp({0})",
    ca.OP_LOG: "log({0})",
    ca.OP_SQRT: "sqrt({0})",
    ca.OP_SQ: "({0} * {0})",
    ca.OP_TWICE: "(2.0 * {0})",
    ca.OP_INV: "(1.0 / {0})",
    ca.OP_SIN: "sin({0})",
    ca.OP_COS: "cos({0})",
    ca.OP_TAN: "tan({0})",
    ca.OP_ASIN: "asin({0})",
    ca.OP_ACOS: "acos({0})",
    ca.OP_ATAN: "atan({0})",
    ca.OP_FABS: "fabs({0})",
    ca.OP_FLOOR: "floor({0})",
    ca.OP_CEIL: "ceil({0})",
    ca.OP_SIGN: "(double)(({0} > 0.0) - ({0} < 0.0))",
    ca.OP_NOT: "(double)(!({0} != 0.0))",
    ca.OP_TANH: "tanh({0})",
    ca.OP_SINH: "sinh({0})",
    ca.OP_COSH: "cosh({0})",
}
_BINARY: dict[int, str] = {
    ca.OP_ADD: "({0} + {1})",
    ca.OP_SUB: "({0} - {1})",
    ca.OP_MUL: "({0} * {1})",
    ca.OP_DIV: "({0} / {1})",
    ca.OP_POW: "pow({0}, {1})",
    ca.OP_CONSTPOW: "pow({0}, {1})",
    ca.OP_ATAN2: "atan2({0}, {1})",
    ca.OP_FMIN: "fmin({0}, {1})",
    ca.OP_FMAX: "fmax({0}, {1})",
    ca.OP_FMOD: "fmod({0}, {1})",
    ca.OP_COPYSIGN: "copysign({0}, {1})",
    ca.OP_LT: "(double)({0} < {1})",
    ca.OP_LE: "(double)({0} <= {1})",
    ca.OP_EQ: "(double)({0} == {1})",
    ca.OP_NE: "(double)({0} != {1})",
    ca.OP_AND: "(double)(({0} != 0.0) && ({1} != 0.0))",
    ca.OP_OR: "(double)(({0} != 0.0) || ({1} != 0.0))",
    ca.OP_IF_ELSE_ZERO: "(({0} != 0.0) ? {1} : 0.0)",
}


def _c_constant(value: float) -> str:
    """A double constant as C source (``INFINITY`` and ``NAN`` for the non-finite ones)."""
    if value != value:
        return "NAN"
    if value in (float("inf"), float("-inf")):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return repr(value)


def simd_body(f: ca.Function, inputs: list[str], outputs: list[str]) -> str:
    """C statements evaluating the SX Function ``f`` for every lane of a SIMD loop.

    Parameters
    ----------
    f
        An SX Function (built with ``live_variables=False`` so that every instruction writes
        a fresh work variable).
    inputs, outputs
        C array names for each input and output; element ``k`` of lane ``l`` is
        ``name[k * LANES + l]``.

    Returns
    -------
    str
        The loop ``for (int l = 0; l < LANES; ++l) {...}`` under ``#pragma omp simd``.
    """
    if not f.is_a("SXFunction"):
        raise TypeError("simd_body needs an SX Function")
    used: set[int] = set()
    body: list[str] = []
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        arg = f.instruction_input(k)
        res = f.instruction_output(k)
        if op == ca.OP_INPUT:
            body.append(f"w{res[0]} = {inputs[arg[0]]}[{arg[1]} * LANES + l];")
        elif op == ca.OP_OUTPUT:
            body.append(f"{outputs[res[0]]}[{res[1]} * LANES + l] = w{arg[0]};")
        elif op == ca.OP_CONST:
            body.append(f"w{res[0]} = {_c_constant(float(f.instruction_constant(k)))};")
        elif op in _UNARY:
            body.append(f"w{res[0]} = " + _UNARY[op].format(f"w{arg[0]}") + ";")
        elif op in _BINARY:
            body.append(f"w{res[0]} = " + _BINARY[op].format(f"w{arg[0]}", f"w{arg[1]}") + ";")
        else:
            raise NotImplementedError(f"CasADi operation {op} has no C translation")
        used.update(res if op != ca.OP_OUTPUT else [])
    declare = ", ".join(f"w{i}" for i in sorted(used))
    lines = ["#pragma omp simd", "for (int l = 0; l < LANES; ++l) {", f"  double {declare};"]
    lines += ["  " + b for b in body]
    lines.append("}")
    return "\n".join(lines)


def cache_dir() -> Path:
    """Directory of compiled kernels: ``$OMNISPIN_CACHE`` or ``~/.cache/omnispin/kernels``."""
    root = os.environ.get("OMNISPIN_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "omnispin"
    path = base / "kernels"
    path.mkdir(parents=True, exist_ok=True)
    return path


def compile_c(
    sources: Sequence[str | Path],
    name: str,
    *,
    flags: Sequence[str] = ("-O2",),
    libs: Sequence[str] = ("-lm",),
    shared: bool = True,
    compiler: str | None = None,
    include: Sequence[str | Path] = (),
    directory: str | Path | None = None,
) -> Path:
    """Compile C sources into a shared library or an executable; return its path.

    The result is cached in :func:`cache_dir` (or written to ``directory``) under a name
    that contains the hash of the sources, headers, compiler and flags, so an unchanged
    build is not repeated.

    Parameters
    ----------
    sources
        C source files.
    name
        Base name of the output.
    flags, libs
        Compiler flags and link libraries (``-fPIC -shared`` are added for a shared library).
    shared
        Build a shared library (``.so``) rather than an executable.
    compiler
        The C compiler; ``$CC`` or ``gcc`` by default (e.g. ``arm-none-eabi-gcc``).
    include
        Header directories (``-I``); their ``.h`` files are part of the hash.
    directory
        Where to write the output instead of the cache.

    Raises
    ------
    RuntimeError
        If the compiler is missing or fails; the message holds its diagnostics.
    """
    compiler = compiler or os.environ.get("CC", "gcc")
    if shutil.which(compiler) is None:
        raise RuntimeError(f"the C compiler {compiler!r} is not installed")
    paths = [Path(s) for s in sources]
    headers = sorted(h for d in include for h in Path(d).glob("*.h"))
    digest = hashlib.sha256()
    for part in [compiler, *flags, *libs, str(shared)]:
        digest.update(part.encode() + b"\0")
    for path in [*paths, *headers]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    suffix = ".so" if shared else ""
    out_dir = Path(directory) if directory is not None else cache_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}_{digest.hexdigest()[:16]}{suffix}"
    if target.exists():
        return target
    cmd = [compiler, *flags, *(f"-I{d}" for d in include)]
    if shared:
        cmd += ["-fPIC", "-shared"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp_out = Path(tmp) / (name + suffix)
        cmd += [*map(str, paths), "-o", str(tmp_out), *libs]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {name} failed:\n{' '.join(cmd)}\n{proc.stderr[-4000:]}")
        os.replace(tmp_out, target)
    return target


def compile_library(source: str, name: str) -> ctypes.CDLL:
    """Compile one C source string with :data:`CFLAGS` into a shared library and load it."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"{name}.c"
        src.write_text(source)
        library = compile_c([src], name, flags=CFLAGS, libs=LIBS)
    return ctypes.CDLL(str(library))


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
