"""C code generation and compilation for flight computers and for batched simulation.

* :func:`generate_c` writes self-contained C of a CasADi Function (CasADi's code generator,
  no CasADi runtime needed) with a header, and optionally a header with a parameter vector
  as a constant array, so a flight computer can call the Function with its vehicle's
  parameters.
* :func:`simd_body` translates an SX Function into the body of a lane-parallel loop, so the
  compiler evaluates :data:`LANES` flights per vector instruction
  (:mod:`omnispin.solvers.batch`); :func:`calls_functions` says when it cannot (a call of a
  Function, such as a B-spline, goes through CasADi's generator instead).
* :func:`compile_c` is the single place where the toolbox runs a C compiler (host gcc or a
  cross gcc such as ``arm-none-eabi-gcc``): it builds a shared library or an executable from
  C sources with the given flags, cached by a hash of everything that determines the result.
  :func:`compile_library` compiles one source string with the batched-simulation flags and
  loads it with ctypes; :func:`compile_shared` builds a shared library from one generated
  source, for checks and benchmarks.
* :data:`STARTUP_SOURCE`, :func:`mps2_an500_linker_script` and :func:`qemu_command`: the
  bare-metal start-up, memory map and emulator command with which the Cortex-M7 builds of the
  generated flight code run under ``qemu-system-arm`` (the MPS2 AN500 board);
  :func:`hex_double`, :func:`hex_int32` read the exact output of their example programs
  (``solvers/c/omnispin_example_output.h``).
* The pieces every package of flight code shares: :func:`c_source` (a file of
  ``solvers/c``), :func:`c_list` (a C initialiser), :func:`example_inputs_header` (the
  recorded inputs an example program replays), :func:`work_sizes` (the work arrays of
  generated Functions) and :func:`pointer` (an array for a ctypes call).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.symbolic.errors import ParameterError

__all__ = [
    "CORTEX_M7_LINK_FLAGS",
    "STRICT_CORTEX_M7_FLAGS",
    "STRICT_HOST_FLAGS",
    "CORTEX_M7_FLAGS",
    "HOST_FLAGS",
    "STRICT_WARNING_FLAGS",
    "WARNING_FLAGS",
    "check_target",
    "TARGETS",
    "CFLAGS",
    "DOUBLE_P",
    "FLIGHT_INPUT_LIMIT",
    "INT_P",
    "FLOATING_POINT_ENVIRONMENT_FLAGS",
    "LANES",
    "LIBS",
    "STARTUP_SOURCE",
    "STATE_ARG",
    "UNUSED_PARAMETER_PRAGMA",
    "WORK_ARG",
    "CompileError",
    "FlightLibrary",
    "board_script",
    "c_list",
    "c_source",
    "cache_directory",
    "compile_c",
    "compile_example",
    "compile_function",
    "compile_package_example",
    "calls_functions",
    "compile_library",
    "compile_shared",
    "example_files",
    "example_inputs_header",
    "example_output",
    "example_rows",
    "flash_bytes",
    "generate_c",
    "hex_double",
    "hex_int32",
    "mps2_an500_linker_script",
    "pointer",
    "qemu_command",
    "run_example_program",
    "run_program",
    "simd_body",
    "stack_used_bytes",
    "work_sizes",
    "write_texts",
]

#: Code-generation targets.
TARGETS: tuple[str, ...] = ("host", "cortex-m7")


def check_target(target: str) -> None:
    """Raise a :class:`ParameterError` naming ``target`` unless it is one of :data:`TARGETS`.

    Examples
    --------
    >>> check_target("cortex-m7")
    >>> check_target("cortex-m4")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: target: must be one of host, cortex-m7 (got 'cortex-m4')
    """
    if target not in TARGETS:
        raise ParameterError("target", f"must be one of {', '.join(TARGETS)} (got {target!r})")

#: Warnings as errors, as flight code is built.
WARNING_FLAGS: tuple[str, ...] = ("-std=c99", "-Wall", "-Wextra", "-Werror")
#: Further warnings for the hand-written flight code of ``solvers/c`` (CasADi's generated code
#: defines its functions without separate prototypes, so it is built without them).
STRICT_WARNING_FLAGS: tuple[str, ...] = (
    "-Wpedantic",
    "-Wshadow",
    "-Wdouble-promotion",
    "-Wcast-qual",
    "-Wstrict-prototypes",
    "-Wmissing-prototypes",
    "-Wvla",
)
#: Host build of flight code.
HOST_FLAGS: tuple[str, ...] = (*WARNING_FLAGS, "-O2")
#: Cortex-M7 (Pixhawk-class flight controller, double-precision FPU) build, newlib.
CORTEX_M7_FLAGS: tuple[str, ...] = (
    *WARNING_FLAGS,
    "-O2",
    "-mcpu=cortex-m7",
    "-mfpu=fpv5-d16",
    "-mfloat-abi=hard",
    "-mthumb",
    "-ffunction-sections",
    "-fdata-sections",
)
#: Host and Cortex-M7 builds of the hand-written flight code (the solver, the MPC).
STRICT_HOST_FLAGS: tuple[str, ...] = (*HOST_FLAGS, *STRICT_WARNING_FLAGS)
STRICT_CORTEX_M7_FLAGS: tuple[str, ...] = (*CORTEX_M7_FLAGS, *STRICT_WARNING_FLAGS)
#: Bare-metal link of a Cortex-M7 program (own start-up, newlib nano, no system calls).
CORTEX_M7_LINK_FLAGS: tuple[str, ...] = ("-nostartfiles", "--specs=nano.specs",
                                         "--specs=nosys.specs", "-Wl,--gc-sections")

#: Vehicles evaluated per vector instruction (8 doubles fill an AVX-512 register).
LANES = 8

#: First line of every file :func:`generate_c` writes: CasADi's generic function signature
#: leaves work arguments unused, which ``-Wall -Wextra -Werror`` would refuse.
UNUSED_PARAMETER_PRAGMA = '#pragma GCC diagnostic ignored "-Wunused-parameter"\n'

#: Compiler flags. ``-ffast-math`` lets GCC use the vector math library (libmvec) for
#: transcendental functions; the simulator therefore tests finiteness on the bit pattern.
CFLAGS: tuple[str, ...] = (
    "-O3",
    "-march=native",
    "-mprefer-vector-width=512",
    "-ffast-math",
    "-fopenmp",
)
LIBS: tuple[str, ...] = ("mvec", "m")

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


def calls_functions(f: ca.Function) -> bool:
    """Whether the SX Function ``f`` calls other Functions (``OP_CALL``, e.g. a B-spline).

    :func:`simd_body` translates elementary operations only; such a Function goes through
    CasADi's own code generator.

    Examples
    --------
    >>> t = ca.SX.sym("t")
    >>> spline = ca.interpolant("s", "bspline", [[0.0, 1.0, 2.0, 3.0]], [0.0, 1.0, 4.0, 9.0])
    >>> calls_functions(ca.Function("f", [t], [spline(t)])), calls_functions(ca.Function(
    ...     "g", [t], [ca.sin(t)]))
    (True, False)
    """
    return any(f.instruction_id(k) == ca.OP_CALL for k in range(f.n_instructions()))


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

    Examples
    --------
    ``y = sin(x) x`` as three work variables, one per instruction:

    >>> x = ca.SX.sym("x")
    >>> f = ca.Function("f", [x], [ca.sin(x) * x], {"live_variables": False})
    >>> print(simd_body(f, ["x"], ["y"]))
    #pragma omp simd
    for (int l = 0; l < LANES; ++l) {
      double w0, w1, w2;
      w0 = x[0 * LANES + l];
      w1 = sin(w0);
      w2 = (w1 * w0);
      y[0 * LANES + l] = w2;
    }
    >>> simd_body(ca.Function("g", [ca.MX.sym("x")], [ca.MX(1.0)]), ["x"], ["y"])
    Traceback (most recent call last):
    ...
    TypeError: simd_body needs an SX Function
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


def compile_library(
    source: str, name: str, *, flags: Sequence[str] = CFLAGS
) -> ctypes.CDLL:
    """Compile one C source string (:data:`CFLAGS` by default) to a shared library; load it.

    Examples
    --------
    Eight lanes of ``y = sin(x) x`` (:func:`simd_body`), vectorised with the vector math
    library, against NumPy:

    >>> x = ca.SX.sym("x")
    >>> f = ca.Function("f", [x], [ca.sin(x) * x], {"live_variables": False})
    >>> source = f'''#include <math.h>
    ... #define LANES {LANES}
    ... void f_lanes(const double* x, double* y) {{
    ... {simd_body(f, ["x"], ["y"])}
    ... }}'''
    >>> library = compile_library(source, "f_lanes")
    >>> library.f_lanes.restype = None
    >>> xs, ys = np.linspace(-3.0, 3.0, LANES), np.zeros(LANES)
    >>> library.f_lanes(np.ctypeslib.as_ctypes(xs), np.ctypeslib.as_ctypes(ys))
    >>> bool(np.allclose(ys, np.sin(xs) * xs))
    True
    """
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"{name}.c"
        src.write_text(source)
        library = compile_c([src], flags=flags, libraries=LIBS, name=f"{name}.so")
    return ctypes.CDLL(str(library))


def generate_c(
    function: ca.Function,
    directory: str | Path,
    parameters: np.ndarray | None = None,
    parameter_names: tuple[str, ...] = (),
    *,
    name: str | None = None,
    more: Sequence[ca.Function] = (),
) -> list[Path]:
    """Write ``NAME.c`` and ``NAME.h`` for ``function`` (and ``NAME_params.h``).

    ``NAME.c`` starts with :data:`UNUSED_PARAMETER_PRAGMA`, so it builds with
    ``gcc -std=c99 -Wall -Wextra -Werror`` whatever work arguments the Functions leave unused.

    Parameters
    ----------
    function
        The Function to export; its name is the C symbol.
    directory
        Output folder (created).
    parameters
        A parameter vector to write as ``static const double NAME_params[]``, with
        ``parameter_names`` as comments, or ``None``.
    parameter_names
        Names of the entries of ``parameters``.
    name
        The files' name ``NAME``; ``None``: the Function's name.
    more
        Further Functions exported from the same files (each under its own name).

    Returns
    -------
    list of Path
        The files written.

    Examples
    --------
    The C of ``y = k x`` with the parameter ``k = 2.5`` as a constant array:

    >>> import tempfile
    >>> x, k = ca.SX.sym("x", 2), ca.SX.sym("k")
    >>> scale = ca.Function("scale", [x, k], [k * x], ["x", "p"], ["y"])
    >>> tmp = tempfile.TemporaryDirectory()
    >>> files = generate_c(scale, tmp.name, np.array([2.5]), ("k",))
    >>> [f.name for f in files]
    ['scale.c', 'scale.h', 'scale_params.h']
    >>> files[0].read_text().startswith(UNUSED_PARAMETER_PRAGMA)
    True
    >>> [line for line in files[2].read_text().splitlines() if "2.5" in line]
    ['  2.5,  /* k */']
    >>> tmp.cleanup()
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    name = name if name is not None else function.name()
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": True})
    for exported in (function, *more):
        generator.add(exported)
    generator.generate(str(directory) + "/")
    files = [directory / f"{name}.c", directory / f"{name}.h"]
    # CasADi's generic signature NAME(arg, res, iw, w, mem) leaves work arguments unused in
    # small Functions: silence exactly that warning, so the file builds with -Wall -Wextra -Werror
    files[0].write_text(UNUSED_PARAMETER_PRAGMA + files[0].read_text())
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
    """The C compiler is missing or rejected the sources (the message holds its output).

    Examples
    --------
    >>> compile_c(["main.c"], compiler="no-such-gcc")
    Traceback (most recent call last):
    ...
    omnispin.solvers.codegen.CompileError: C compiler 'no-such-gcc' not found on PATH
    """


def cache_directory() -> Path:
    """Where :func:`compile_c` keeps its builds: ``$OMNISPIN_CACHE_DIR/c`` or ``~/.cache``.

    Examples
    --------
    >>> from unittest import mock
    >>> with mock.patch.dict(os.environ, {"OMNISPIN_CACHE_DIR": "/srv/omnispin"}):
    ...     cache_directory().as_posix()
    '/srv/omnispin/c'
    >>> with mock.patch.dict(os.environ):
    ...     _ = os.environ.pop("OMNISPIN_CACHE_DIR", None)
    ...     cache_directory() == Path.home() / ".cache" / "omnispin" / "c"
    True
    """
    root = os.environ.get("OMNISPIN_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "omnispin"
    return base / "c"


def _compiler_identity(compiler: str) -> tuple[str, str]:
    path = shutil.which(compiler)
    if path is None:
        raise CompileError(f"C compiler {compiler!r} not found on PATH")
    version = subprocess.run([path, "--version"], capture_output=True, text=True, check=False)
    return path, version.stdout


#: Flags that change the process's floating-point environment when linked into a shared
#: library (crtfastmath.o); :func:`compile_c` compiles with them and links without them.
FLOATING_POINT_ENVIRONMENT_FLAGS = ("-ffast-math", "-Ofast", "-funsafe-math-optimizations")

#: Part of every cache key: changes when the way a result is built changes.
_BUILD_RULES = "fast-math-objects-linked-without-crtfastmath"


def _run(command: list[str], cwd: Path) -> None:
    result = subprocess.run(command, capture_output=True, text=True, cwd=cwd, check=False)
    if result.returncode != 0:
        shutil.rmtree(cwd, ignore_errors=True)
        raise CompileError(f"{' '.join(command)}\n{result.stdout}{result.stderr}")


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
        the flags, the libraries, ``NAME`` and the bytes of every source, header and input.
        Auxiliary compiler outputs (``-fstack-usage`` ``.su`` files, ``-fcallgraph-info``
        ``.ci`` files) are in the same directory.

    Raises
    ------
    CompileError
        The compiler is missing or failed (its output is the message).

    Examples
    --------
    >>> import tempfile, pathlib, subprocess
    >>> tmp = tempfile.TemporaryDirectory()
    >>> folder = pathlib.Path(tmp.name)
    >>> _ = (folder / "hello.c").write_text('int main(void) { return 3; }')
    >>> program = compile_c([folder / "hello.c"], kind="executable", cache_dir=folder / "cache")
    >>> subprocess.run([program]).returncode
    3
    >>> tmp.cleanup()
    """
    if kind not in ("shared", "executable"):
        raise ValueError(f"kind must be 'shared' or 'executable', got {kind!r}")
    sources = [Path(s).resolve() for s in sources]
    if not sources:
        raise ValueError("compile_c needs at least one source")
    path, version = _compiler_identity(compiler)
    if name is None:
        name = sources[0].stem + (".so" if kind == "shared" else "")
    digest = hashlib.sha256()
    for part in (path, version, kind, *flags, "--", *libraries, _BUILD_RULES, name):
        digest.update(part.encode() + b"\0")
    headers = sorted({h for s in sources for h in s.parent.glob("*.h")})
    for file in [*sources, *headers, *(Path(i).resolve() for i in inputs)]:
        digest.update(file.name.encode() + b"\0" + file.read_bytes() + b"\0")
    key = digest.hexdigest()[:24]
    root = Path(cache_dir) if cache_dir is not None else cache_directory()
    target = root / key / name
    if target.exists():
        return target
    root.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=f"{key}.", dir=root))
    link_flags = [f for f in flags if f not in FLOATING_POINT_ENVIRONMENT_FLAGS]
    objects: list[str] = []
    if kind == "shared" and len(link_flags) < len(flags):
        # compiled with the flags, linked without them: GCC links crtfastmath.o into a shared
        # library when -ffast-math is on the link line, and loading it would switch the whole
        # process to flush-to-zero (denormals read as zero in every later computation)
        for k, source in enumerate(sources):
            objects.append(str(build / f"{k}_{source.stem}.o"))
            _run([path, *flags, "-fPIC", "-c", str(source), "-o", objects[-1]], build)
    command = [path, *(link_flags if objects else flags)]
    if kind == "shared":
        command += ["-shared", "-fPIC"]
    command += objects or [str(s) for s in sources]
    command += ["-o", str(build / name), *(f"-l{lib}" for lib in libraries)]
    _run(command, build)
    try:
        build.rename(root / key)
    except OSError:  # built concurrently by another process: keep theirs
        shutil.rmtree(build, ignore_errors=True)
    return target


def compile_shared(
    source: str | Path, library: str | Path, extra_flags: tuple[str, ...] = ()
) -> Path:
    """Compile generated C into a shared library with ``gcc -O2``; return its path.

    ``extra_flags`` are added to the command line (e.g. the flight-computer warnings
    ``-std=c99 -Wall -Wextra -Werror``).

    Examples
    --------
    The C of ``y = sin(x) x`` (:func:`generate_c`) builds with the flight-computer warnings,
    and the library evaluates as the Function does:

    >>> import tempfile
    >>> x = ca.SX.sym("x")
    >>> f = ca.Function("f", [x], [ca.sin(x) * x])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     source = generate_c(f, tmp)[0]
    ...     library = compile_shared(source, Path(tmp) / "libf.so",
    ...                              ("-std=c99", "-Wall", "-Wextra", "-Werror"))
    ...     compiled = ca.external("f", str(library))
    ...     same = [bool(np.isclose(float(compiled(v)), float(f(v)))) for v in (0.5, -2.0)]
    >>> library.name, same
    ('libf.so', [True, True])
    """
    library = Path(library)
    shutil.copyfile(compile_c([source], kind="shared", flags=("-O2", *extra_flags)), library)
    return library


def compile_function(function: ca.Function, name: str | None = None) -> ca.Function:
    """Generate C for ``function``, compile it with :func:`compile_c` and load it.

    The library is cached by the hash of the generated source, so a Function is compiled once
    per machine. Returns the compiled Function (``casadi.external``), with the same inputs
    and outputs as ``function``; its ``library`` attribute is the shared library's path.

    Examples
    --------
    ``y = sin(x) x`` compiled gives the values CasADi's virtual machine gives:

    >>> x = ca.SX.sym("x")
    >>> f = ca.Function("f", [x], [ca.sin(x) * x])
    >>> compiled = compile_function(f)
    >>> compiled.name(), compiled.library.name, compiled.n_in(), compiled.n_out()
    ('f', 'f.so', 1, 1)
    >>> xs = [0.5, -2.0, 3.0]
    >>> bool(np.allclose([float(compiled(v)) for v in xs], [float(f(v)) for v in xs]))
    True

    Under another name (the C symbol), the same Function:

    >>> renamed = compile_function(f, name="g")
    >>> renamed.name(), float(renamed(0.5)) == float(compiled(0.5))
    ('g', True)
    """
    name = name or function.name()
    renamed = function if function.name() == name else _renamed(function, name)
    with tempfile.TemporaryDirectory() as tmp:
        source = generate_c(renamed, tmp)[0]
        library = compile_c([source], kind="shared", flags=("-O2",), name=f"{name}.so")
    compiled = ca.external(name, str(library))
    compiled.library = library
    return compiled


def _renamed(function: ca.Function, name: str) -> ca.Function:
    """``function`` under another name (the C symbol), wrapping it in an MX Function."""
    args = [ca.MX.sym(function.name_in(i), function.sparsity_in(i)) for i in range(function.n_in())]
    outputs = function.call(args)  # a list whatever the number of outputs
    return ca.Function(name, args, outputs, function.name_in(), function.name_out())


#: The bare-metal start-up with semihosting shared by the Cortex-M7 packages
#: (``solvers/c/omnispin_startup.c``): vector table, FPU, .data/.bss, stack painting.
STARTUP_SOURCE = "omnispin_startup.c"


def mps2_an500_linker_script(flash: str, ram: str, stack: str) -> str:
    """Linker script of the MPS2 AN500 board (Cortex-M7) for :data:`STARTUP_SOURCE`.

    ``flash``, ``ram`` and ``stack`` are GNU ld sizes (``"4M"``, ``"64K"``, ``"0"``).

    Examples
    --------
    >>> script = mps2_an500_linker_script("4M", "256K", "64K")
    >>> for line in script.splitlines():
    ...     if "ORIGIN" in line:
    ...         print(line.strip())
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 256K
    >>> "ENTRY(omnispin_reset_handler)" in script, ". = . + 64K;" in script
    (True, True)
    """
    return "\n".join([
        "/* Memory map of the MPS2 AN500 board (Cortex-M7): code at 0, data at 0x20000000. */",
        "ENTRY(omnispin_reset_handler)",
        "MEMORY",
        "{",
        f"    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = {flash}",
        f"    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = {ram}",
        "}",
        "SECTIONS",
        "{",
        "    .vectors : { KEEP(*(.vectors)) } > FLASH",
        "    .text : { *(.text*) *(.rodata*) . = ALIGN(8); } > FLASH",
        "    .ARM.exidx : { *(.ARM.exidx*) } > FLASH",
        "    __data_load = LOADADDR(.data);",
        "    .data : { . = ALIGN(4); __data_start = .; *(.data*) . = ALIGN(4);",
        "              __data_end = .; } > RAM AT > FLASH",
        "    .bss (NOLOAD) : { . = ALIGN(4); __bss_start = .; *(.bss*) *(COMMON)",
        "                      . = ALIGN(4); __bss_end = .; } > RAM",
        "    .stack (NOLOAD) : { . = ALIGN(8); __stack_limit = .;",
        f"                        . = . + {stack}; . = ALIGN(8); __stack_top = .; }} > RAM",
        "    end = __bss_end;",
        "}",
        "",
    ])


def compile_example(
    sources: Sequence[str | Path],
    name: str,
    target: str,
    *,
    host_flags: Sequence[str],
    cortex_m7_flags: Sequence[str],
    board: str | Path,
) -> Path:
    r"""Compile an example program natively or for the Cortex-M7 under qemu (cached).

    ``"host"``: ``sources`` with ``gcc`` and ``host_flags`` into ``NAME``. ``"cortex-m7"``:
    with :data:`STARTUP_SOURCE` (from the sources' folder), ``arm-none-eabi-gcc``,
    ``cortex_m7_flags`` (compile and link flags), semihosting output and the linker script
    ``board`` (:func:`mps2_an500_linker_script`) into ``NAME.elf``.

    Examples
    --------
    A host program (the Cortex-M7 arguments are not used for the host;
    :func:`run_example_program` runs one that prints steps):

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = (Path(tmp) / "hello.c").write_text(
    ...         '#include <stdio.h>\nint main(void) { puts("done"); return 0; }\n')
    ...     program = compile_example([Path(tmp) / "hello.c"], "hello", "host",
    ...                               host_flags=("-std=c99", "-Wall", "-Werror"),
    ...                               cortex_m7_flags=(), board="unused.ld")
    >>> program.name, run_program(program)[0]
    ('hello', 'done\n')
    >>> compile_example([], "steps", "cortex-m4", host_flags=(), cortex_m7_flags=(),
    ...                 board="unused.ld")
    Traceback (most recent call last):
    ...
    ValueError: target must be 'host' or 'cortex-m7', got 'cortex-m4'
    """
    sources = [Path(source) for source in sources]
    board = Path(board).resolve()  # the linker runs in the cache's folder, not here
    if target == "host":
        return compile_c(sources, kind="executable", flags=tuple(host_flags), name=name)
    if target != "cortex-m7":
        raise ValueError(f"target must be 'host' or 'cortex-m7', got {target!r}")
    return compile_c(
        [*sources, sources[0].parent / STARTUP_SOURCE], kind="executable",
        flags=(*cortex_m7_flags, "-DOMNISPIN_SEMIHOSTING", "-T", str(board)),
        compiler="arm-none-eabi-gcc", inputs=[board], name=f"{name}.elf",
    )  # fmt: skip


def compile_package_example(directory: str | Path, prefix: str, sources: Sequence[str],
                            target: str = "host", *, strict: bool = False) -> Path:  # fmt: skip
    """Compile the example program ``PREFIX_example`` of a package written with one (cached).

    ``sources`` (names in ``directory``) and ``PREFIX_example.c``: for the host with
    :data:`HOST_FLAGS`, for the Cortex-M7 with ``arm-none-eabi-gcc``, :data:`CORTEX_M7_FLAGS`,
    the bare-metal start-up and the board's linker script (:func:`board_script`), printing
    through semihosting (:func:`compile_example`); ``strict`` adds the further warnings of
    :data:`STRICT_WARNING_FLAGS`, for packages without CasADi's generated code.

    Raises
    ------
    ParameterError
        If ``target`` is not one of :data:`TARGETS`.
    """
    check_target(target)
    directory = Path(directory)
    host, board = (STRICT_HOST_FLAGS, STRICT_CORTEX_M7_FLAGS) if strict else (HOST_FLAGS,
                                                                              CORTEX_M7_FLAGS)
    files = [directory / name for name in (*sources, f"{prefix}_example.c")]
    return compile_example(files, f"{prefix}_example", target, host_flags=host,
                           cortex_m7_flags=(*board, *CORTEX_M7_LINK_FLAGS),
                           board=directory / board_script(prefix))  # fmt: skip


def run_program(program: str | Path, target: str = "host",
                timeout_s: float = 600.0) -> tuple[str, str, int]:  # fmt: skip
    """Run an example program natively (``"host"``) or under qemu (``"cortex-m7"``).

    Returns
    -------
    tuple
        Its output (stdout, then stderr), the command line, and its exit status.

    Examples
    --------
    >>> import tempfile
    >>> source = '''#include <stdio.h>
    ... int main(void) { puts("to stdout"); fputs("to stderr", stderr); return 2; }'''
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = (Path(tmp) / "talk.c").write_text(source)
    ...     program = compile_c([Path(tmp) / "talk.c"], kind="executable")
    >>> text, command, returncode = run_program(program)
    >>> text.splitlines(), command == str(program), returncode
    (['to stdout', 'to stderr'], True, 2)
    """
    command = [str(program)] if target == "host" else qemu_command(program)
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s,
                            check=False)  # fmt: skip
    return result.stdout + result.stderr, " ".join(command), result.returncode


def example_rows(text: str) -> list[list[str]]:
    """The per-step lines (``s STATUS ...``) of an example program's output, split in words.

    Examples
    --------
    >>> text = '''sizes 00000010 00000020
    ... s 00000000 3ff0000000000000
    ... s ffffffff 0000000000000000
    ... done'''
    >>> example_rows(text)
    [['s', '00000000', '3ff0000000000000'], ['s', 'ffffffff', '0000000000000000']]
    """
    return [line.split() for line in text.splitlines() if line.startswith("s ")]


def example_output(text: str, n_ints: int = 1) -> dict[str, Any]:
    """The arrays of an example program's output (``omnispin_example_output.h``; exact).

    Each step line is ``s`` followed by ``n_ints`` 32-bit integers (the status first) and then
    doubles, all as hexadecimal bit patterns.

    Returns
    -------
    dict
        ``status`` (K,) and ``ints`` (K, n_ints) ints, ``doubles`` (K, m), ``sizes`` (the two
        numbers of a ``sizes`` line, ``sizeof`` of the state and the workspace on the target,
        or ``None``), ``done`` (the program finished), ``stack_used_bytes`` (qemu runs) or
        ``None``.

    Examples
    --------
    Two steps of one status and one double each (1.0, then 0.5), a ``sizes`` line and the
    ``done`` line of a host run:

    >>> out = example_output('''sizes 00000010 00000020
    ... s 00000000 3ff0000000000000
    ... s ffffffff 3fe0000000000000
    ... done''')
    >>> out["status"].tolist(), out["doubles"].tolist(), out["sizes"]
    ([0, -1], [[1.0], [0.5]], (16, 32))
    >>> out["done"], out["stack_used_bytes"]
    (True, None)
    """
    rows = example_rows(text)
    ints = np.array([[hex_int32(h) for h in row[1 : 1 + n_ints]] for row in rows],
                    dtype=int).reshape(-1, n_ints)  # fmt: skip
    width = len(rows[0]) - 1 - n_ints if rows else 0
    doubles = np.array([[hex_double(h) for h in row[1 + n_ints :]] for row in rows])
    sizes = re.search(r"^sizes ([0-9a-f]{8}) ([0-9a-f]{8})$", text, re.MULTILINE)
    return {
        "status": ints[:, 0],
        "ints": ints,
        "doubles": doubles.reshape(len(rows), width),
        "sizes": (int(sizes.group(1), 16), int(sizes.group(2), 16)) if sizes else None,
        "done": "done" in text,
        "stack_used_bytes": stack_used_bytes(text),
    }


def run_example_program(program: str | Path, target: str, timeout_s: float,
                        columns: Sequence[tuple[str, int]], *,
                        sizes: bool = True) -> dict[str, Any]:  # fmt: skip
    """Run an example program (:func:`run_program`) and name the doubles of its step lines.

    Parameters
    ----------
    program, target, timeout_s
        As for :func:`run_program`.
    columns
        ``(name, width)`` of each output in the order the program prints them after the
        status; a width of 1 gives a (K,) array, a larger one a (K, width) array.
    sizes
        Whether the program prints a ``sizes`` line (the sizes of its state and workspace).

    Returns
    -------
    dict
        ``status`` (K,) ints, one array per column (exact: printed as bit patterns),
        with ``sizes`` ``state_bytes`` and ``workspace_bytes`` (``sizeof`` on the target, or
        ``None`` if the program stopped before printing them), ``done``, ``stack_used_bytes``
        (qemu) or ``None``, ``command``, ``returncode``.

    Examples
    --------
    A host program printing three steps of ``x`` and ``y = sin(x) x`` (status 0) in the format
    of ``omnispin_example_output.h``, then ``done``:

    >>> import tempfile
    >>> from importlib import resources
    >>> include = resources.files("omnispin.solvers") / "c"
    >>> source = '''#include <math.h>
    ... #include <stdio.h>
    ... #include "omnispin_example_output.h"
    ... int main(void) {
    ...     char line[64] = "s ";
    ...     double x;
    ...     for (x = 0.0; x < 1.2; x += 0.5) {  /* status 0, x, sin(x) x */
    ...         *put_double(put_double(put_hex(line + 2, 0u, 8), x), sin(x) * x) = 0;
    ...         puts(line);
    ...     }
    ...     puts("done");
    ...     return 0;
    ... }'''
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = (Path(tmp) / "steps.c").write_text(source)
    ...     program = compile_c([Path(tmp) / "steps.c"], kind="executable",
    ...                         flags=("-O2", f"-I{include}"))
    >>> out = run_example_program(program, "host", 10.0, [("x", 1), ("y", 1)], sizes=False)
    >>> out["status"].tolist(), out["x"].tolist(), out["done"], out["returncode"]
    ([0, 0, 0], [0.0, 0.5, 1.0], True, 0)
    >>> bool(np.allclose(out["y"], np.sin(out["x"]) * out["x"])), out["stack_used_bytes"]
    (True, None)
    """
    text, command, returncode = run_program(program, target, timeout_s)
    out = example_output(text)
    doubles = out["doubles"].reshape(out["status"].size, sum(width for _, width in columns))
    result: dict[str, Any] = {"status": out["status"]}
    start = 0
    for name, width in columns:
        block = doubles[:, start : start + width]
        result[name] = block[:, 0] if width == 1 else block
        start += width
    if sizes:
        result["state_bytes"], result["workspace_bytes"] = out["sizes"] or (None, None)
    result.update(done=out["done"], stack_used_bytes=out["stack_used_bytes"], command=command,
                  returncode=returncode)  # fmt: skip
    return result


def stack_used_bytes(text: str) -> int | None:
    """The stack high-water mark the start-up prints after ``main`` (qemu runs), or ``None``.

    Examples
    --------
    The last line of a run under qemu (0x400 bytes), and a host run, which prints none:

    >>> stack_used_bytes('''s 00000000 3ff0000000000000
    ... done
    ... stack_used_bytes 00000400''')
    1024
    >>> stack_used_bytes('''s 00000000 3ff0000000000000
    ... done''') is None
    True
    """
    found = re.search(r"stack_used_bytes ([0-9a-f]{8})", text)
    return int(found.group(1), 16) if found else None


def flash_bytes(obj: str | Path) -> int | None:
    """Text + data of an object or program (``arm-none-eabi-size``; ``None`` without it)."""
    size_tool = shutil.which("arm-none-eabi-size")
    if size_tool is None:
        return None
    row = subprocess.run([size_tool, str(obj)], capture_output=True, text=True,
                         check=True).stdout.splitlines()[1].split()  # fmt: skip
    return int(row[0]) + int(row[1])


def qemu_command(elf: str | Path) -> list[str]:
    """The command that runs a Cortex-M7 program of :data:`STARTUP_SOURCE` under qemu.

    ``qemu-system-arm -M mps2-an500 -nographic -monitor none -serial none -semihosting-config
    enable=on,target=native -kernel ELF``: output through semihosting, the program's status as
    qemu's exit status.

    Raises
    ------
    CompileError
        If ``qemu-system-arm`` is not on the PATH.

    Examples
    --------
    With a stand-in ``qemu-system-arm`` on the PATH, and without one:

    >>> import tempfile
    >>> from unittest import mock
    >>> tmp = tempfile.TemporaryDirectory()
    >>> folder = Path(tmp.name)
    >>> qemu = folder / "qemu-system-arm"
    >>> qemu.touch(mode=0o755)
    >>> with mock.patch.dict(os.environ, {"PATH": str(folder)}):
    ...     command = qemu_command("controller.elf")
    >>> command[0] == str(qemu), command[1:3], command[-2:]
    (True, ['-M', 'mps2-an500'], ['-kernel', 'controller.elf'])
    >>> with mock.patch.dict(os.environ, {"PATH": ""}):
    ...     qemu_command("controller.elf")
    Traceback (most recent call last):
    ...
    omnispin.solvers.codegen.CompileError: qemu-system-arm not found on PATH
    >>> tmp.cleanup()
    """
    qemu = shutil.which("qemu-system-arm")
    if qemu is None:
        raise CompileError("qemu-system-arm not found on PATH")
    return [qemu, "-M", "mps2-an500", "-nographic", "-monitor", "none", "-serial", "none",
            "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]


def hex_double(bits: str) -> float:
    """The double whose IEEE-754 bits an example program printed as 16 hexadecimal digits.

    Examples
    --------
    Exact, to the last bit:

    >>> import struct
    >>> hex_double("3ff0000000000000"), hex_double("c000000000000000")
    (1.0, -2.0)
    >>> hex_double(struct.pack(">d", 0.1).hex()) == 0.1
    True
    """
    return float(np.frombuffer(bytes.fromhex(bits)[::-1], dtype="<f8")[0])


def hex_int32(bits: str) -> int:
    """The signed 32-bit integer an example program printed as 8 hexadecimal digits.

    Examples
    --------
    Two's complement: the status codes are negative from ``80000000`` on:

    >>> [hex_int32(bits) for bits in ("00000000", "7fffffff", "ffffffff", "fffffffc")]
    [0, 2147483647, -1, -4]
    """
    value = int(bits, 16)
    return value - (1 << 32) if value >= 1 << 31 else value


#: ctypes pointer types of the flight APIs' arrays.
DOUBLE_P = ctypes.POINTER(ctypes.c_double)
INT_P = ctypes.POINTER(ctypes.c_int)
#: Largest magnitude of an input entry the flight codes' C accepts (status ``out_of_range``
#: above it: the commands held, the state kept). No measurement, reference or wrench of these
#: vehicles comes near it (the allocation's ``WRENCH_LIMIT`` is the same number); it keeps a
#: finite sensor glitch from overflowing the estimator's state.
FLIGHT_INPUT_LIMIT = 1e6


def c_source(name: str) -> str:
    """The text of a file of the shipped C sources (``omnispin/solvers/c``).

    Examples
    --------
    >>> c_source("omnispin_example_output.h").startswith("/*")
    True
    """
    return resources.files("omnispin.solvers").joinpath("c", name).read_text()


def c_list(values: Any) -> str:
    """A C initialiser ``{...}`` of doubles, each the shortest decimal that reads back exactly.

    Examples
    --------
    >>> c_list([1.0, 0.1, -2.5e-300])
    '{1.0, 0.1, -2.5e-300}'
    """
    return "{" + ", ".join(repr(float(v)) for v in np.asarray(values, float).ravel()) + "}"


def work_sizes(functions: Sequence[ca.Function]) -> dict[str, int]:
    """The work arrays ``arg``, ``res``, ``iw``, ``w`` that serve every one of ``functions``.

    At least 1 each: C has no empty arrays.

    Examples
    --------
    >>> x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 3)
    >>> f, g = ca.Function("f", [x], [ca.sin(x) * x]), ca.Function("g", [x, y], [x + y, y])
    >>> sizes = work_sizes([f, g])
    >>> sizes["arg"] == g.sz_arg() == 2, sizes["w"] == max(f.sz_w(), g.sz_w(), 1)
    (True, True)
    """
    return {
        "arg": max(1, *(f.sz_arg() for f in functions)),
        "res": max(1, *(f.sz_res() for f in functions)),
        "iw": max(1, *(f.sz_iw() for f in functions)),
        "w": max(1, *(f.sz_w() for f in functions)),
    }


def pointer(array: np.ndarray, kind: Any = DOUBLE_P) -> Any:
    """A ctypes pointer to the data of a contiguous NumPy ``array`` (doubles by default)."""
    return array.ctypes.data_as(kind)


#: In the argument types of :class:`FlightLibrary`'s functions: a pointer to its state, to
#: its workspace.
STATE_ARG, WORK_ARG = "state", "work"


class FlightLibrary:
    """A flight API compiled for this host and loaded with ctypes, with one state and workspace.

    The base of the vehicles' compiled flight codes. The C API it loads has a state struct
    ``{double x[n_state];}``, a workspace struct that starts with CasADi's work arrays
    ``arg``, ``res``, ``iw``, ``w`` (``sizes``, :func:`work_sizes`) and goes on with
    ``work_fields``, and ``PREFIX_reset(state)``.

    Parameters
    ----------
    library
        The shared library.
    prefix
        The API's C prefix (``omnispin_omav``).
    n_state, sizes, work_fields
        The structs' layouts, as the C header declares them.
    functions
        ``NAME -> (argument types, result type)`` of the further functions ``PREFIX_NAME``;
        :data:`STATE_ARG` and :data:`WORK_ARG` stand for the pointers to the state and the
        workspace.

    Examples
    --------
    The Omav's compiled flight code is one; a reset restores the state the code was generated
    with:

    >>> from omnispin.toolbox.omav import OmavFlightCode, OmavParams
    >>> code = OmavFlightCode.geometric(OmavParams.reference())
    >>> compiled = code.compiled()
    >>> isinstance(compiled, FlightLibrary), compiled.state.size
    (True, 46)
    >>> compiled.state = np.zeros(46)
    >>> compiled.reset()
    >>> bool(np.array_equal(compiled.state, code.initial_state))
    True
    """

    def __init__(self, library: str | Path, prefix: str, n_state: int, sizes: Mapping[str, int],
                 work_fields: Sequence[tuple[str, Any]],
                 functions: Mapping[str, tuple[Sequence[Any], Any]]) -> None:  # fmt: skip
        class State(ctypes.Structure):
            _fields_ = [("x", ctypes.c_double * n_state)]

        class Workspace(ctypes.Structure):
            _fields_ = [
                ("arg", ctypes.c_void_p * sizes["arg"]), ("res", ctypes.c_void_p * sizes["res"]),
                ("iw", ctypes.c_longlong * sizes["iw"]), ("w", ctypes.c_double * sizes["w"]),
                *work_fields,
            ]  # fmt: skip

        self.library_path = Path(library)
        lib = ctypes.CDLL(str(self.library_path))
        pointers = {STATE_ARG: ctypes.POINTER(State), WORK_ARG: ctypes.POINTER(Workspace)}
        for name, (argtypes, restype) in {"reset": ([STATE_ARG], None), **functions}.items():
            function = getattr(lib, f"{prefix}_{name}")
            function.argtypes = [pointers.get(a, a) if isinstance(a, str) else a
                                 for a in argtypes]  # fmt: skip
            function.restype = restype
        self._lib, self._prefix = lib, prefix
        self._state, self._work = State(), Workspace()
        self.reset()

    def reset(self) -> None:
        """The initial state (``PREFIX_reset``)."""
        getattr(self._lib, f"{self._prefix}_reset")(ctypes.byref(self._state))

    @property
    def state(self) -> np.ndarray:
        """The flight state (layout ``flight.state``)."""
        return np.array(self._state.x[:])

    @state.setter
    def state(self, value: ArrayLike) -> None:
        self._state.x[:] = [float(v) for v in np.asarray(value, float).ravel()]


def board_script(prefix: str) -> str:
    """The name of the MPS2 AN500 linker script of the package ``prefix`` (its example on qemu).

    Examples
    --------
    >>> board_script("omnispin_omav")
    'omnispin_omav_mps2_an500.ld'
    """
    return f"{prefix}_mps2_an500.ld"


def example_files(
    prefix: str, what: str, arrays: Mapping[str, tuple[np.ndarray, str]], target: str,
    defines: Mapping[str, int] | None = None,
) -> dict[str, str]:
    """The files an example program adds to the C package ``prefix``, name to text.

    The recorded inputs ``PREFIX_example_inputs.h`` (:func:`example_inputs_header` of
    ``prefix``, ``what``, ``arrays`` and ``defines``), the shipped program ``PREFIX_example.c``
    and ``omnispin_example_output.h``; for ``target="cortex-m7"`` also the bare-metal start-up
    (:data:`STARTUP_SOURCE`) and the board's linker script (:func:`board_script`: 4 MB of
    flash and of RAM, a 64 kB stack), for qemu.

    Examples
    --------
    >>> inputs = {"estimates": (np.zeros((2, 3)), "3")}
    >>> sorted(example_files("omnispin_mpc", "estimates", inputs, "host"))
    ['omnispin_example_output.h', 'omnispin_mpc_example.c', 'omnispin_mpc_example_inputs.h']
    >>> sorted(set(example_files("omnispin_mpc", "estimates", inputs, "cortex-m7"))
    ...        - set(example_files("omnispin_mpc", "estimates", inputs, "host")))
    ['omnispin_mpc_mps2_an500.ld', 'omnispin_startup.c']
    """
    files = {
        f"{prefix}_example_inputs.h": example_inputs_header(prefix, what, arrays, defines),
        **{name: c_source(name) for name in (f"{prefix}_example.c", "omnispin_example_output.h")},
    }
    if target == "cortex-m7":
        files[STARTUP_SOURCE] = c_source(STARTUP_SOURCE)
        files[board_script(prefix)] = mps2_an500_linker_script("4M", "4M", "64K")
    return files


def write_texts(directory: str | Path, texts: Mapping[str, str],
                files: Sequence[Path] = ()) -> list[Path]:  # fmt: skip
    """Write each ``name -> text`` of ``texts`` into ``directory``; return ``files`` and them.

    The last step of a package's ``write_sources``: its generated headers and the shipped
    sources (:func:`c_source`) beside CasADi's files (``files``, :func:`generate_c`).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = write_texts(tmp, {"a.h": "/* a */", "b.c": "int b;"})
    ...     [(p.name, p.read_text()) for p in paths]
    [('a.h', '/* a */'), ('b.c', 'int b;')]
    """
    written = list(files)
    for name, text in texts.items():
        path = Path(directory) / name
        path.write_text(text)
        written.append(path)
    return written


def example_inputs_header(prefix: str, what: str, arrays: Mapping[str, tuple[np.ndarray, str]],
                          defines: Mapping[str, int] | None = None) -> str:  # fmt: skip
    """The header of the recorded inputs an example program replays, exact to the last bit.

    Parameters
    ----------
    prefix
        The package's C prefix (``omnispin_mpc``): the guard ``PREFIX_EXAMPLE_INPUTS_H``, the
        number of steps ``PREFIX_EXAMPLE_STEPS`` and the arrays ``PREFIX_example_NAME``.
    what
        What the inputs are, for the header's comment.
    arrays
        ``NAME -> (values, width)``: the ``(K, n)`` values of each array, all with the same
        ``K``, and the C expression of ``n``.
    defines
        Further integer constants of the example program, ``NAME -> value``, written as
        ``#define PREFIX_NAME value`` (e.g. the work sizes of a generated Function).

    Examples
    --------
    >>> print(example_inputs_header("demo", "inputs", {"x": (np.array([[0.1, 2.0]]), "2")}))
    /* Generated by omnispin: the inputs the example program replays. */
    #ifndef DEMO_EXAMPLE_INPUTS_H
    #define DEMO_EXAMPLE_INPUTS_H
    #define DEMO_EXAMPLE_STEPS 1
    static const double demo_example_x[DEMO_EXAMPLE_STEPS][2] = {
        {0.10000000000000001, 2}
    };
    #endif
    <BLANKLINE>
    """
    guard, steps = f"{prefix.upper()}_EXAMPLE_INPUTS_H", f"{prefix.upper()}_EXAMPLE_STEPS"
    first = next(iter(arrays.values()))[0]
    lines = [f"/* Generated by omnispin: the {what} the example program replays. */",
             f"#ifndef {guard}", f"#define {guard}", f"#define {steps} {first.shape[0]}",
             *(f"#define {prefix.upper()}_{name} {int(value)}"
               for name, value in (defines or {}).items())]
    for name, (values, width) in arrays.items():
        rows = ",\n".join("    {" + ", ".join(f"{v:.17g}" for v in row) + "}" for row in values)
        lines.append(f"static const double {prefix}_example_{name}[{steps}][{width}] = {{\n"
                     f"{rows}\n}};")  # fmt: skip
    return "\n".join([*lines, "#endif", ""])
