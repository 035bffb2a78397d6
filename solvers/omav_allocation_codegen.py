"""C code of the Omav's pseudo-inverse allocation (5.8), its build, check and example program.

:func:`write_sources` writes :func:`omnispin.solvers.allocation.pinv_allocation` as C99 for a
flight computer (CasADi's code generator: no CasADi runtime, no dynamic memory, no loops):

* ``omav_pinv_allocation.c`` / ``.h`` -- ``omav_pinv_allocation(arg, res, iw, w, mem)`` with
  ``arg = {W, p}``, ``res = {u, status}`` (status ``0``, or ``-1`` for a wrench command with a
  NaN or infinite entry, whose ``u`` is idle thrust at zero tilt; ``u`` always finite and
  inside the actuator bounds);
* ``omav_pinv_allocation_params.h`` -- the vehicle's parameter vector, named;
* with an example sequence: ``omnispin_allocation_example.c`` and its recorded wrench
  commands, a program that replays them and prints every status and command exactly
  (:func:`build_example`, :func:`run_example`; on the Cortex-M7 under qemu, with the start-up
  and the board's linker script).

:func:`build` compiles the allocation with ``-std=c99 -Wall -Wextra -Werror -O2`` (never
``-ffast-math``, which would let the compiler drop the NaN test) through
:func:`omnispin.solvers.codegen.compile_c` (cached by content) and :func:`compiled` loads it as
a CasADi Function (``casadi.external``): Python calls the very code a flight computer runs.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.allocation import pinv_allocation
from omnispin.solvers.codegen import (
    HOST_FLAGS,
    check_target,
    compile_c,
    compile_package_example,
    example_files,
    generate_c,
    run_example_program,
    work_sizes,
    write_texts,
)
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.omav import N_ACTUATORS, N_PARAMETERS, PARAMETER

__all__ = [
    "ALLOCATION_FUNCTION",
    "build",
    "build_example",
    "compiled",
    "run_example",
    "write_sources",
]

#: Name of the generated allocation (its C symbol and file).
ALLOCATION_FUNCTION = "omav_pinv_allocation"



def _parameters(params: ArrayLike) -> np.ndarray:
    values = np.asarray(params, dtype=float).ravel()
    if values.size != N_PARAMETERS or not np.all(np.isfinite(values)):
        raise ParameterError("params", f"must be the {N_PARAMETERS} finite entries of the Omav's "
                             "parameter vector (OmavParams.vector())")  # fmt: skip
    return values


def write_sources(
    params: ArrayLike,
    directory: str | Path,
    *,
    target: str = "host",
    example: ArrayLike | None = None,
) -> list[Path]:
    """Write the C package of the allocation with the vehicle's parameters; return the files.

    Parameters
    ----------
    params
        The vehicle's parameter vector (:meth:`omnispin.toolbox.omav.OmavParams.vector`).
    directory
        Output folder (created).
    target
        ``"host"`` or ``"cortex-m7"`` (with an example: adds the bare-metal start-up and the
        MPS2 AN500 linker script for qemu).
    example
        ``(K, 6)`` finite wrench commands the example program replays; ``None``: no example.

    Examples
    --------
    >>> import tempfile
    >>> from omnispin.toolbox.omav import OmavParams
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     plain = [p.name for p in write_sources(OmavParams.reference().vector(), tmp)]
    ...     board = [p.name for p in write_sources(OmavParams.reference().vector(), tmp,
    ...                                            target="cortex-m7", example=np.zeros((2, 6)))]
    >>> plain
    ['omav_pinv_allocation.c', 'omav_pinv_allocation.h', 'omav_pinv_allocation_params.h']
    >>> sorted(set(board) - set(plain))
    ['omnispin_allocation_example.c', 'omnispin_allocation_example_inputs.h',
     'omnispin_allocation_mps2_an500.ld', 'omnispin_example_output.h', 'omnispin_startup.c']
    """
    check_target(target)
    values = _parameters(params)
    function = pinv_allocation()
    files = generate_c(function, directory, values, PARAMETER.names)
    if example is None:
        return files
    wrenches = np.atleast_2d(np.asarray(example, dtype=float))
    if wrenches.shape[1] != 6 or not np.all(np.isfinite(wrenches)):
        raise ParameterError("example", "must be finite wrench commands (K, 6)")
    sizes = {f"SZ_{name.upper()}": size for name, size in work_sizes([function]).items()}
    return write_texts(directory, example_files("omnispin_allocation", "wrench commands",
                                                {"wrenches": (wrenches, "6")}, target, sizes),
                       files)  # fmt: skip


def build_example(directory: str | Path, target: str = "host") -> Path:
    """Compile the example program of a package written with an example (cached).

    :func:`~omnispin.solvers.codegen.compile_package_example`.
    """
    return compile_package_example(directory, "omnispin_allocation",
                                   [f"{ALLOCATION_FUNCTION}.c"], target)


def run_example(program: str | Path, target: str = "host",
                timeout_s: float = 600.0) -> dict[str, Any]:  # fmt: skip
    """Run an example program natively or (Cortex-M7) under qemu; parse its output.

    Returns
    -------
    dict
        ``status`` (K,) ints, ``u`` (K, 18) doubles (exact: printed as bit patterns),
        ``state_bytes`` (the sizes of ``arg`` and ``res``) and ``workspace_bytes`` (of ``iw``
        and ``w``) on the target, ``done``, ``stack_used_bytes`` (qemu) or ``None``,
        ``command``, ``returncode``.
    """
    return run_example_program(program, target, timeout_s, [("u", N_ACTUATORS)])


def build(params: ArrayLike, *, flags: tuple[str, ...] = HOST_FLAGS) -> Path:
    """Generate and compile the shared library of the allocation (cached); return its path."""
    with tempfile.TemporaryDirectory(prefix="omnispin-allocation-") as tmp:
        source = write_sources(params, tmp)[0]
        return compile_c([source], kind="shared", flags=flags,
                         name=f"lib{ALLOCATION_FUNCTION}.so")  # fmt: skip


def compiled(params: ArrayLike) -> ca.Function:
    """The generated C allocation compiled for this host, as a CasADi Function ``(W, p)``.

    Examples
    --------
    The compiled C and the CasADi Function agree, and a non-finite command gives status -1:

    >>> from omnispin.toolbox.omav import OmavParams
    >>> omav = OmavParams.reference()
    >>> allocation = compiled(omav.vector())
    >>> wrench = np.array([1.0, -0.5, omav.mass * omav.gravity, 0.1, 0.0, 0.05])
    >>> u_c, status = allocation(wrench, omav.vector())
    >>> u_ref, _ = pinv_allocation()(wrench, omav.vector())
    >>> float(status), float(np.max(np.abs(np.asarray(u_c) - np.asarray(u_ref)))) < 1e-12
    (0.0, True)
    >>> float(allocation(np.full(6, np.nan), omav.vector())[1])
    -1.0
    """
    return ca.external(ALLOCATION_FUNCTION, str(build(_parameters(params))))
