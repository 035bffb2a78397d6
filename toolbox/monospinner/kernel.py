"""Lane-parallel C code for CasADi SX Functions, compiled with the system C compiler.

CasADi's own code generator emits one scalar call per vehicle, so a mapped Function cannot use
the CPU's vector units across vehicles. :func:`simd_body` walks the instruction list of an SX
Function (the same algorithm CasADi's virtual machine executes) and emits it as the body of a
``#pragma omp simd`` loop over ``LANES`` vehicles whose inputs and outputs are stored lane by
lane (``in[k * LANES + lane]``). The compiler then evaluates ``LANES`` vehicles per
instruction. :func:`compile_library` builds a shared library from generated C source and
caches it by the hash of the source and the compiler flags.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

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
    "-shared",
    "-fPIC",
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


def compile_library(source: str, name: str) -> ctypes.CDLL:
    """Compile C ``source`` into a shared library (cached by content) and load it.

    Raises
    ------
    RuntimeError
        If the C compiler (``$CC``, default ``gcc``) fails.
    """
    compiler = os.environ.get("CC", "gcc")
    key = hashlib.sha256(
        "\0".join([source, compiler, *CFLAGS, *LIBS]).encode()
    ).hexdigest()[:16]
    target = cache_dir() / f"{name}_{key}.so"
    if not target.exists():
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(tmp) / f"{name}.c"
            src.write_text(source)
            out = Path(tmp) / f"{name}.so"
            cmd = [compiler, *CFLAGS, str(src), "-o", str(out), *LIBS]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise RuntimeError(f"compiling {name} failed:\n{proc.stderr[-4000:]}")
            os.replace(out, target)
    return ctypes.CDLL(str(target))
