"""Calling compiled CasADi Functions on NumPy arrays without conversion (ctypes).

:func:`omnispin.solvers.codegen.compile_function` returns a ``casadi.external``, which
converts every NumPy argument to a CasADi matrix and back; for the batched simulators these
copies cost more than the computation. :class:`NativeFunction` calls the same compiled
library through its C entry point ``int NAME(const double** arg, double** res, long long* iw,
double* w, int mem)`` (the CasADi code generator's calling convention) with pointers into
column-major NumPy buffers.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import casadi as ca
import numpy as np
from omnispin.solvers.codegen import DOUBLE_P

__all__ = ["NativeFunction"]


class NativeFunction:
    """A compiled Function with dense inputs and outputs, called on NumPy arrays.

    Parameters
    ----------
    function
        The CasADi Function the library was generated from (for sizes and names).
    library
        The shared library built from ``function``'s generated C.

    Examples
    --------
    >>> import tempfile, casadi as ca, numpy as np
    >>> from omnispin.solvers.codegen import compile_function
    >>> from omnispin.solvers.native import NativeFunction
    >>> x = ca.SX.sym("x", 2, 3)
    >>> f = ca.Function("twice_doc", [x], [2 * x])
    >>> g = NativeFunction(f, compile_function(f).library)
    >>> g(np.arange(6.0).reshape(2, 3))[0].tolist()
    [[0.0, 2.0, 4.0], [6.0, 8.0, 10.0]]
    """

    def __init__(self, function: ca.Function, library: str | Path) -> None:
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"input {function.name_in(i)} is not dense")
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"output {function.name_out(i)} is not dense")
        self.function = function
        self._lib = ctypes.CDLL(str(library))
        name = function.name()
        self._call = getattr(self._lib, name)
        self._call.restype = ctypes.c_int
        work = getattr(self._lib, f"{name}_work")
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work(*(ctypes.byref(s) for s in sizes))
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sizes)
        self._arg = (DOUBLE_P * n_arg)()
        self._res = (DOUBLE_P * n_res)()
        self._iw = (ctypes.c_longlong * n_iw)()
        self._w = (ctypes.c_double * n_w)()
        self.shapes_in = [function.size_in(i) for i in range(function.n_in())]
        self.shapes_out = [function.size_out(i) for i in range(function.n_out())]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate; an argument is reshaped to its input's shape, a column is broadcast."""
        if len(args) != len(self.shapes_in):
            raise TypeError(f"{self.function.name()} takes {len(self.shapes_in)} inputs")
        buffers = [_column_major(a, shape) for a, shape in zip(args, self.shapes_in, strict=True)]
        outputs = [np.zeros(shape, order="F") for shape in self.shapes_out]
        for i, b in enumerate(buffers):
            self._arg[i] = b.ctypes.data_as(DOUBLE_P)
        for i, o in enumerate(outputs):
            self._res[i] = o.ctypes.data_as(DOUBLE_P)
        status = self._call(self._arg, self._res, self._iw, self._w, 0)
        if status != 0:
            raise RuntimeError(f"{self.function.name()} returned status {status}")
        return outputs


def _column_major(value: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.size == shape[0] * shape[1]:
        a = a.reshape(shape, order="F") if a.shape != shape else a
    elif a.size == shape[0]:
        a = np.broadcast_to(a.reshape(shape[0], 1), shape)
    else:
        raise ValueError(f"an argument of shape {a.shape} does not fit {shape}")
    return np.asfortranarray(a)
