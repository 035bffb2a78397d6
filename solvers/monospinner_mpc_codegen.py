"""C code of the Monospinner's thrust-constrained MPC, its build and its Python binding.

:func:`write_sources` writes a C99 package for a :class:`FastGradientMPC` (the condensed box QP
of :mod:`omnispin.solvers.monospinner_mpc`, its bounds and the iteration count):

* ``omnispin_mpc.h`` / ``omnispin_mpc.c`` -- the flight API (``omnispin_mpc_step``): input guard
  (a non-finite estimate or reference gives status ``-1``), the warm start (shifted when each
  input is held one control period), the projected fast gradient method with a fixed number of
  iterations, the guard on the solution (non-finite: ``-4``), NULL arguments (``-3``); on an
  error the command is the previous first input inside the bounds and the warm start is
  reset, so the output is never non-finite;
* ``omnispin_mpc_config.h`` -- sizes, bounds, the shift and the QP's data ``M = I - H/L``,
  ``G = F/L`` and the momentum (generated from the vehicle's design);
* ``omnispin_mpc_bench.c`` -- a loop timing every call inside C (host only);
* ``omnispin_mpc_example.c`` with ``omnispin_mpc_example_inputs.h`` -- a program replaying
  recorded estimates and printing every command as a bit pattern; for ``target="cortex-m7"``
  with the bare-metal start-up and the MPS2 AN500 linker script, so :func:`build_example` and
  :func:`run_example` run it under ``qemu-system-arm`` and the output compares bit for bit
  with the host's.

The iterations are those of
:func:`~omnispin.solvers.monospinner_mpc.fast_gradient_function`, the SX graph the compiled
batch flies, written as a C loop (``omnispin_mpc.c`` says why it is not CasADi's generated code
of that graph: its size); the tests check the two against each other.

:func:`build` compiles it through :func:`omnispin.solvers.codegen.compile_c` (cached by content)
with ``-std=c99 -Wall -Wextra -Werror -O2`` and the further warnings of
:data:`~omnispin.solvers.codegen.STRICT_WARNING_FLAGS`, and :class:`CompiledMPC`
loads it with ctypes: Python runs the very code a flight computer would. The toolbox's
:meth:`omnispin.toolbox.monospinner.MPCController.compiled` gives it as a controller block.
"""

from __future__ import annotations

import ctypes
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.codegen import (
    DOUBLE_P,
    INT_P,
    STRICT_HOST_FLAGS,
    c_source,
    check_target,
    compile_c,
    compile_package_example,
    example_files,
    pointer,
    run_example_program,
    write_texts,
)
from omnispin.solvers.monospinner_mpc import (
    CondensedQP,
    fast_gradient_function,
    fast_gradient_parameters,
)
from omnispin.symbolic.errors import ParameterError

__all__ = [
    "MPC_STATUS",
    "CompiledMPC",
    "FastGradientMPC",
    "build",
    "build_example",
    "example_estimates",
    "run_example",
    "write_sources",
]

#: Status names by the C status code (``omnispin_mpc.h``).
MPC_STATUS: dict[int, str] = {
    0: "ok",
    -1: "nonfinite_input",
    -3: "invalid_argument",
    -4: "numerical_failure",
}

_FIXED = ("omnispin_mpc.h", "omnispin_mpc.c", "omnispin_mpc_bench.c")


@dataclass(frozen=True)
class FastGradientMPC:
    """The MPC as the generated C solves it: the condensed QP, its bounds, the iterations.

    Attributes
    ----------
    qp
        The condensed box QP (:func:`~omnispin.solvers.monospinner_mpc.condensed_qp`).
    lower, upper
        Bounds of every input (the thrust command deviation) [N].
    iterations
        Fast-gradient iterations per call (fixed: the work per call is bounded).
    shift
        Whether the warm start is the previous solution shifted by one input (each input held
        one control period) or the previous solution as is.

    Examples
    --------
    The reference Monospinner's MPC (20 inputs, 20 iterations, thrust deviation bounds
    ``-f_bar`` and ``f_max - f_bar``); 2 m below the reference, its plan starts at full
    thrust and stays inside the bounds (no C compiled: the SX iterations):

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, MPCController
    >>> from omnispin.toolbox.monospinner import design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> mpc = MPCController(design).fast_gradient()
    >>> mpc.qp.horizon, mpc.n_states, mpc.iterations, mpc.shift
    (20, 12, 20, False)
    >>> bool(np.isclose(mpc.upper, design.max_thrust - design.f_bar))
    True
    >>> estimate = np.zeros(12)
    >>> estimate[REDUCED_LAYOUT.index("s_z")] = -2.0
    >>> U = np.asarray(mpc.function()(estimate, np.zeros(20), mpc.parameters())).ravel()
    >>> bool(U[0] == mpc.upper), bool(np.all((U >= mpc.lower) & (U <= mpc.upper)))
    (True, True)
    >>> FastGradientMPC(mpc.qp, 1.0, -1.0, 5)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: bounds: ... lower < upper (got 1.0, -1.0)
    """

    qp: CondensedQP
    lower: float
    upper: float
    iterations: int
    shift: bool = False

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.lower < self.upper):
            raise ParameterError("bounds", f"must be finite with lower < upper (got "
                                 f"{self.lower}, {self.upper})")  # fmt: skip
        if isinstance(self.iterations, bool) or int(self.iterations) != self.iterations or (
                self.iterations < 0):  # fmt: skip
            raise ParameterError("iterations", f"must be an integer >= 0 (got "
                                 f"{self.iterations!r})")  # fmt: skip

    @property
    def n_states(self) -> int:
        """Size of the state deviation ``x0``."""
        return int(self.qp.F.shape[1])

    def function(self) -> ca.Function:
        """The iterations as the SX Function ``(x0, U_warm, params) -> U`` (the reference)."""
        return fast_gradient_function(self.qp.horizon, self.n_states, int(self.iterations))

    def parameters(self) -> np.ndarray:
        """The Function's parameter vector (the QP's data and the bounds)."""
        return fast_gradient_parameters(self.qp, float(self.lower), float(self.upper))


def _c_array(values: np.ndarray) -> str:
    return "{" + ", ".join(f"{v:.17g}" for v in np.asarray(values, float).ravel(order="F")) + "}"


def _config_header(mpc: FastGradientMPC) -> str:
    N, n = mpc.qp.horizon, mpc.n_states
    params = mpc.parameters()  # [M (column-major), G (column-major), lb, ub, beta]
    M, G, beta = params[: N * N], params[N * N : N * N + N * n], params[-1]
    lines = [
        "/* Generated by omnispin (monospinner_mpc_codegen): sizes, bounds, QP data. */",
        "#ifndef OMNISPIN_MPC_CONFIG_H",
        "#define OMNISPIN_MPC_CONFIG_H",
        f"/* {N} inputs, {int(mpc.iterations)} fast-gradient iterations per call; condition "
        f"number of H {mpc.qp.condition:.4g} */",
        f"#define OMNISPIN_MPC_N_HORIZON {N}",
        f"#define OMNISPIN_MPC_N_X {n}",
        f"#define OMNISPIN_MPC_ITERATIONS {int(mpc.iterations)}",
        "/* 1: the warm start is the previous solution shifted by one input */",
        f"#define OMNISPIN_MPC_SHIFT {int(bool(mpc.shift))}",
        "/* bounds of the thrust command deviation u = f_com - f_bar [N] */",
        f"#define OMNISPIN_MPC_U_MIN ({float(mpc.lower)!r})",
        f"#define OMNISPIN_MPC_U_MAX ({float(mpc.upper)!r})",
        "/* M = I - H/L and G = F/L, column-major; the momentum */",
        f"#define OMNISPIN_MPC_M {_c_array(M)}",
        f"#define OMNISPIN_MPC_G {_c_array(G)}",
        f"#define OMNISPIN_MPC_BETA ({float(beta)!r})",
        "#endif /* OMNISPIN_MPC_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def example_estimates(n_states: int = 12, steps: int = 200, seed: int = 0) -> np.ndarray:
    """Estimates for the example program: ``(steps, n_states)`` normal deviations, std 0.2.

    Large enough that the plan rests on both thrust bounds in some steps and on neither in
    others.

    Examples
    --------
    The reference Monospinner's MPC on the 200 default estimates (each from a zero warm
    start): the first input lies on the upper bound, on the lower one and between them:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, MPCController
    >>> from omnispin.toolbox.monospinner import design_controller
    >>> estimates = example_estimates()
    >>> estimates.shape, round(float(estimates.std()), 2)
    ((200, 12), 0.2)
    >>> bool(np.array_equal(example_estimates(seed=0), estimates))  # seeded
    True
    >>> mpc = MPCController(design_controller(MonospinnerParams.reference())).fast_gradient()
    >>> plans = mpc.function().map(200)(estimates.T, np.zeros((20, 200)), mpc.parameters())
    >>> first = np.asarray(plans)[0]
    >>> upper, lower = first == mpc.upper, first == mpc.lower
    >>> bool(upper.any()), bool(lower.any()), bool((~upper & ~lower).any())
    (True, True, True)
    """
    return np.random.default_rng(seed).normal(0.0, 0.2, (int(steps), int(n_states)))


def write_sources(
    mpc: FastGradientMPC,
    directory: str | Path,
    *,
    target: str = "host",
    estimates: ArrayLike | None = None,
) -> list[Path]:
    """Write the C package of ``mpc`` into ``directory``; return the files.

    Parameters
    ----------
    mpc
        What to generate.
    directory
        Output folder (created).
    target
        ``"host"`` or ``"cortex-m7"`` (adds the bare-metal start-up and the MPS2 AN500 linker
        script ``omnispin_mpc_mps2_an500.ld`` for the example under qemu).
    estimates
        ``(K, n)`` estimates the example program replays (default :func:`example_estimates`).

    Examples
    --------
    The host package of the reference Monospinner's MPC, and what the Cortex-M7 one adds:

    >>> import tempfile
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, MPCController
    >>> from omnispin.toolbox.monospinner import design_controller
    >>> mpc = MPCController(design_controller(MonospinnerParams.reference())).fast_gradient()
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     host = [path.name for path in write_sources(mpc, tmp)]
    ...     config = (Path(tmp) / "omnispin_mpc_config.h").read_text().splitlines()
    ...     board = [path.name for path in write_sources(mpc, Path(tmp) / "m7",
    ...                                                  target="cortex-m7")]
    >>> sorted(host)
    ['omnispin_example_output.h', 'omnispin_mpc.c', 'omnispin_mpc.h', 'omnispin_mpc_bench.c',
     'omnispin_mpc_config.h', 'omnispin_mpc_example.c', 'omnispin_mpc_example_inputs.h']
    >>> sorted(set(board) - set(host))
    ['omnispin_mpc_mps2_an500.ld', 'omnispin_startup.c']
    >>> [line for line in config if "N_HORIZON" in line or "ITERATIONS" in line]
    ['#define OMNISPIN_MPC_N_HORIZON 20', '#define OMNISPIN_MPC_ITERATIONS 20']
    """
    check_target(target)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    inputs = example_estimates(mpc.n_states) if estimates is None else np.atleast_2d(
        np.asarray(estimates, dtype=float))  # fmt: skip
    if inputs.shape[1] != mpc.n_states or not np.all(np.isfinite(inputs)):
        raise ParameterError("estimates", f"must be finite, of shape (K, {mpc.n_states})")
    generated = {"omnispin_mpc_config.h": _config_header(mpc),
                 **{name: c_source(name) for name in _FIXED},
                 **example_files("omnispin_mpc", "estimates",
                                 {"inputs": (inputs, "OMNISPIN_MPC_N_X")}, target)}  # fmt: skip
    return write_texts(directory, generated)


def build_example(directory: str | Path, target: str = "host") -> Path:
    """Compile the example program of a package written with an example (cached).

    :func:`~omnispin.solvers.codegen.compile_package_example` with the further warnings (no
    CasADi code in the package).
    """
    return compile_package_example(directory, "omnispin_mpc",
                                   ["omnispin_mpc.c"], target, strict=True)


def run_example(program: str | Path, target: str = "host",
                timeout_s: float = 120.0) -> dict[str, Any]:  # fmt: skip
    """Run an example program natively or (Cortex-M7) under qemu; parse its output.

    Returns
    -------
    dict
        ``status`` (K,) ints, ``u`` and ``last_input`` (K,) doubles (exact: printed as bit
        patterns), ``done``, ``stack_used_bytes`` (qemu) or ``None``, ``command``,
        ``returncode``.
    """
    return run_example_program(program, target, timeout_s, [("u", 1), ("last_input", 1)],
                               sizes=False)


def build(mpc: FastGradientMPC, *, flags: tuple[str, ...] = STRICT_HOST_FLAGS) -> Path:
    """Generate and compile the shared library of ``mpc`` (cached); return its path.

    Examples
    --------
    The reference Monospinner's MPC; a second build of the same MPC finds the first one:

    >>> from omnispin.toolbox.monospinner import MonospinnerParams, MPCController
    >>> from omnispin.toolbox.monospinner import design_controller
    >>> mpc = MPCController(design_controller(MonospinnerParams.reference())).fast_gradient()
    >>> library = build(mpc)
    >>> library.name, build(mpc) == library
    ('libomnispin_mpc.so', True)
    """
    with tempfile.TemporaryDirectory(prefix="omnispin-mpc-") as tmp:
        folder = Path(tmp)
        write_sources(mpc, folder)
        sources = [folder / "omnispin_mpc.c", folder / "omnispin_mpc_bench.c"]
        return compile_c(sources, kind="shared", flags=flags, name="libomnispin_mpc.so")


class CompiledMPC:
    """The generated C MPC, compiled for this host and loaded with ctypes.

    Holds one solver state (the warm start ``U``) and one workspace; :meth:`step` is one call of
    ``omnispin_mpc_step``.

    Parameters
    ----------
    mpc
        What to generate.
    library
        An already built library of the same ``mpc`` (default: :func:`build`).

    Examples
    --------
    The compiled C of the reference Monospinner's MPC against the SX iterations of
    :meth:`FastGradientMPC.function` from the same warm start, along five estimates; a
    non-finite estimate keeps the previous command and resets the warm start:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, MPCController
    >>> from omnispin.toolbox.monospinner import design_controller
    >>> mpc = MPCController(design_controller(MonospinnerParams.reference())).fast_gradient()
    >>> compiled = CompiledMPC(mpc)  # built with build(mpc), or found in the cache
    >>> python, params = mpc.function(), mpc.parameters()
    >>> checks = []
    >>> for estimate in example_estimates(steps=5):
    ...     warm = compiled.U
    ...     status, u = compiled.step(estimate)
    ...     U = np.asarray(python(estimate, warm, params)).ravel()
    ...     checks.append(status == "ok" and u == compiled.U[0]
    ...                   and bool(np.allclose(compiled.U, U)) and mpc.lower <= u <= mpc.upper)
    >>> checks
    [True, True, True, True, True]
    >>> status, last = compiled.step(np.full(12, np.nan))
    >>> status, last == u, bool(np.all(compiled.U == 0.0))
    ('nonfinite_input', True, True)
    """

    def __init__(self, mpc: FastGradientMPC, library: str | Path | None = None) -> None:
        self.mpc = mpc
        self.library_path = Path(library) if library is not None else build(mpc)
        n = mpc.qp.horizon

        class State(ctypes.Structure):
            _fields_ = [("U", ctypes.c_double * n)]

        class Workspace(ctypes.Structure):
            _fields_ = [("g", ctypes.c_double * n), ("z", ctypes.c_double * n),
                        ("y", ctypes.c_double * n), ("z_next", ctypes.c_double * n)]  # fmt: skip

        lib = ctypes.CDLL(str(self.library_path))
        state_p, work_p = ctypes.POINTER(State), ctypes.POINTER(Workspace)
        lib.omnispin_mpc_reset.argtypes = [state_p]
        lib.omnispin_mpc_reset.restype = None
        lib.omnispin_mpc_step.argtypes = [state_p, work_p, DOUBLE_P, DOUBLE_P, DOUBLE_P]
        lib.omnispin_mpc_step.restype = ctypes.c_int
        lib.omnispin_mpc_time_sequence.argtypes = [state_p, work_p, DOUBLE_P, ctypes.c_int,
                                                   DOUBLE_P, DOUBLE_P, INT_P]  # fmt: skip
        lib.omnispin_mpc_time_sequence.restype = None
        self._lib = lib
        self._state = State()
        self._work = Workspace()
        self.reset()

    def reset(self) -> None:
        """Forget the warm start (``omnispin_mpc_reset``)."""
        self._lib.omnispin_mpc_reset(ctypes.byref(self._state))

    @property
    def U(self) -> np.ndarray:
        """The stored solution (the next call's warm start, before its shift)."""
        return np.array(self._state.U[:])

    @U.setter
    def U(self, value: ArrayLike) -> None:
        self._state.U[:] = [float(v) for v in np.asarray(value, float).ravel()]

    def step(self, estimate: ArrayLike, reference: ArrayLike | None = None) -> tuple[str, float]:
        """One control step: the status name and the thrust command deviation ``u`` [N]."""
        n_x = self.mpc.n_states
        x_hat = np.ascontiguousarray(np.asarray(estimate, float).ravel())
        ref = np.ascontiguousarray(np.zeros(n_x) if reference is None
                                   else np.asarray(reference, float).ravel())  # fmt: skip
        for name, value in (("estimate", x_hat), ("reference", ref)):
            if value.size != n_x:
                raise ParameterError(name, f"must have {n_x} entries (got {value.size})")
        u = np.zeros(1)
        code = self._lib.omnispin_mpc_step(ctypes.byref(self._state), ctypes.byref(self._work),
                                           pointer(x_hat), pointer(ref), pointer(u))  # fmt: skip
        return MPC_STATUS[code], float(u[0])

    def time_sequence(self, estimates: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Call the MPC along ``K`` estimates (K, n) with a zero reference, timed in C.

        Returns
        -------
        tuple
            Seconds per call (K,), commands (K,), status codes (K,).
        """
        x_hats = np.ascontiguousarray(np.atleast_2d(np.asarray(estimates, float)))
        if x_hats.shape[1] != self.mpc.n_states:
            raise ParameterError("estimates", f"must have shape (K, {self.mpc.n_states})")
        k = x_hats.shape[0]
        seconds, u = np.zeros(k), np.zeros(k)
        status = np.zeros(k, dtype=np.intc)
        self._lib.omnispin_mpc_time_sequence(
            ctypes.byref(self._state), ctypes.byref(self._work), pointer(x_hats), k,
            pointer(seconds), pointer(u), pointer(status, INT_P),
        )
        return seconds, u, status
