"""C code of the Monospinner's flight code (estimator, LQR, thrust limit), its build and binding.

The flight computer's part of the closed loop, :func:`omnispin.symbolic.monospinner_loop.
flight_step` (the estimator (4.49) or its extended form, the LQR (4.44) with its optional
height integral, the thrust limit (4.45)), is what the thesis's vehicle flies at 1 kHz.
:func:`write_sources` writes it as a C99 package for a flight computer:

* ``monospinner_flight_step.c`` / ``.h`` -- CasADi's generated code of the step (no CasADi
  runtime, no dynamic memory, no loops; a pragma at the top silences exactly
  ``-Wunused-parameter``, which CasADi's generic signature would raise);
* ``omnispin_monospinner.h`` / ``omnispin_monospinner.c`` -- the flight API
  (``omnispin_monospinner_step``): a non-finite measurement gives status ``-1``, a non-finite
  result ``-4``, a NULL argument ``-3``; on an error the state is kept and the command is the
  one it holds (the last one sent), so the output is always finite and inside ``[0, f_max]``;
  ``omnispin_monospinner_move_reference`` moves the C-frame position estimate when the
  reference position steps;
* ``omnispin_monospinner_config.h`` -- sizes, the design's parameter vector (the filter's
  matrices, the gains, ``f_bar``, ``f_max``, ``dt``), generated;
* ``omnispin_monospinner_bench.c`` -- a loop timing every call inside C (host only);
* with an example sequence: ``omnispin_monospinner_example.c`` and its recorded measurements,
  a program that replays them and prints every status, command and state exactly
  (:func:`build_example`, :func:`run_example`; on the Cortex-M7 under qemu, with the start-up
  and the board's linker script).

:func:`build` compiles it through :func:`omnispin.solvers.codegen.compile_c` (cached by content)
with ``-std=c99 -Wall -Wextra -Werror -O2``, and :class:`CompiledFlightStep` loads it with
ctypes: Python runs the very code a flight computer would.
"""

from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.codegen import (
    DOUBLE_P,
    FLIGHT_INPUT_LIMIT,
    HOST_FLAGS,
    INT_P,
    STATE_ARG,
    WORK_ARG,
    FlightLibrary,
    c_list,
    c_source,
    check_target,
    compile_c,
    compile_package_example,
    example_files,
    generate_c,
    pointer,
    run_example_program,
    work_sizes,
    write_texts,
)
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.monospinner_loop import MEASURED_STATES, FlightStep

__all__ = [
    "FLIGHT_FUNCTION",
    "FLIGHT_STATUS",
    "CompiledFlightStep",
    "build",
    "build_example",
    "check_flight",
    "run_example",
    "write_sources",
]

#: Status names by the C status code (``omnispin_monospinner.h``).
FLIGHT_STATUS: dict[int, str] = {
    0: "ok",
    -1: "nonfinite_input",
    -2: "solver_failure",
    -3: "invalid_argument",
    -4: "numerical_failure",
    -5: "out_of_range",
}
#: Name of the generated step (its C symbol and file).
FLIGHT_FUNCTION = "monospinner_flight_step"

_N_Z = len(MEASURED_STATES)
_FIXED = ("omnispin_monospinner.h", "omnispin_monospinner.c", "omnispin_monospinner_bench.c")


def check_flight(flight: FlightStep, parameters: ArrayLike) -> tuple[ca.Function, np.ndarray]:
    """The step under its C name and its parameter vector, checked.

    Raises
    ------
    ParameterError
        Naming the entry: the parameters must be finite, as many as ``flight.params``, with
        ``0 < f_bar < f_max`` and ``dt > 0``.

    Examples
    --------
    >>> from omnispin.symbolic.monospinner_loop import flight_step
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.blocks import controller_parameters, kalman_parameters
    >>> design = design_controller(MonospinnerParams.reference())
    >>> flight = flight_step()
    >>> p = flight.params.pack(f_bar=design.f_bar, f_max=design.max_thrust, dt=design.dt,
    ...                        estimator=kalman_parameters(design),
    ...                        controller=controller_parameters(design))
    >>> function, values = check_flight(flight, p)
    >>> function.name(), values.size == flight.params.size
    ('monospinner_flight_step', True)
    >>> p[flight.params["f_max"]] = 1.0  # below the hover thrust
    >>> check_flight(flight, p)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: parameters.f_max: must exceed f_bar = 2.11914 N (got 1)
    """
    values = np.asarray(parameters, dtype=float).ravel()
    if values.size != flight.params.size:
        raise ParameterError("parameters", f"must have {flight.params.size} entries "
                             f"({flight.params!r}), got {values.size}")  # fmt: skip
    c = flight.params.split(values)
    for name in flight.params.names:
        if not np.all(np.isfinite(c[name])):
            raise ParameterError(f"parameters.{name}", "must be finite")
    f_bar, f_max, dt = (float(c[name][0]) for name in ("f_bar", "f_max", "dt"))
    if f_bar <= 0.0:
        raise ParameterError("parameters.f_bar", f"must be > 0 (got {f_bar})")
    if f_max <= f_bar:
        raise ParameterError("parameters.f_max", f"must exceed f_bar = {f_bar:.6g} N (got "
                             f"{f_max:.6g})")  # fmt: skip
    if dt <= 0.0:
        raise ParameterError("parameters.dt", f"must be > 0 (got {dt})")
    function = flight.function
    if function.name() != FLIGHT_FUNCTION:
        function = ca.Function(FLIGHT_FUNCTION, function.sx_in(), function(*function.sx_in()),
                               function.name_in(), function.name_out())  # fmt: skip
    return function, values


def _initial_state(flight: FlightStep, initial_state: ArrayLike | None) -> np.ndarray:
    """The state after a reset: given (finite, ``flight.state``'s size), or zero."""
    if initial_state is None:
        return np.zeros(flight.state.size)
    state = np.asarray(initial_state, dtype=float).ravel()
    if state.size != flight.state.size or not np.all(np.isfinite(state)):
        raise ParameterError("initial_state", f"must be {flight.state.size} finite numbers "
                             f"({flight.state!r})")  # fmt: skip
    return state


def _config_header(flight: FlightStep, function: ca.Function, values: np.ndarray,
                   state0: np.ndarray) -> str:  # fmt: skip
    c = flight.params.split(values)
    names = ", ".join(f"{name} ({flight.params.width(name)})" for name in flight.params.names)
    lines = [
        "/* Generated by omnispin (monospinner_flight_codegen): sizes and the design. */",
        "#ifndef OMNISPIN_MONOSPINNER_CONFIG_H",
        "#define OMNISPIN_MONOSPINNER_CONFIG_H",
        f"#define OMNISPIN_MONOSPINNER_N_Z {_N_Z}",
        f"#define OMNISPIN_MONOSPINNER_N_STATE {flight.state.size}",
        f"#define OMNISPIN_MONOSPINNER_N_ESTIMATE {function.numel_out(2)}",
        f"#define OMNISPIN_MONOSPINNER_N_PARAMS {flight.params.size}",
        "/* the largest magnitude of an input entry (above: status ..._OUT_OF_RANGE) */",
        f"#define OMNISPIN_MONOSPINNER_INPUT_LIMIT {FLIGHT_INPUT_LIMIT!r}",
        "/* indices in the state: the C-frame position estimate (three entries), u_prev */",
        f"#define OMNISPIN_MONOSPINNER_POSITION {flight.state['estimator'].start}",
        f"#define OMNISPIN_MONOSPINNER_U_PREV {flight.state.index('u_prev')}",
        "/* the hover thrust and the thrust limit [N], the control period [s] */",
        f"#define OMNISPIN_MONOSPINNER_F_BAR {float(c['f_bar'][0])!r}",
        f"#define OMNISPIN_MONOSPINNER_F_MAX {float(c['f_max'][0])!r}",
        f"#define OMNISPIN_MONOSPINNER_DT {float(c['dt'][0])!r}",
        "/* work sizes of the generated step (at least 1: C has no empty arrays) */",
        *(f"#define OMNISPIN_MONOSPINNER_SZ_{name.upper()} {size}"
          for name, size in work_sizes([function]).items()),
        f"/* the step's parameter vector: {names} */",
        f"#define OMNISPIN_MONOSPINNER_PARAMS {c_list(values)}",
        f"/* the state after a reset: {flight.state!r} */",
        f"#define OMNISPIN_MONOSPINNER_INITIAL_STATE {c_list(state0)}",
        "#endif /* OMNISPIN_MONOSPINNER_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def write_sources(
    flight: FlightStep,
    parameters: ArrayLike,
    directory: str | Path,
    *,
    target: str = "host",
    example: ArrayLike | None = None,
    initial_state: ArrayLike | None = None,
) -> list[Path]:
    """Write the C package of the flight step; return the files.

    Parameters
    ----------
    flight
        The flight step (:func:`omnispin.symbolic.monospinner_loop.flight_step` of the
        estimator and controller blocks).
    parameters
        Its parameter vector (layout ``flight.params``; :class:`omnispin.toolbox.monospinner.
        FlightCode` assembles it from a design).
    directory
        Output folder (created).
    target
        ``"host"`` or ``"cortex-m7"`` (with an example: adds the bare-metal start-up and the
        MPS2 AN500 linker script for qemu).
    example
        ``(K, 9)`` measurements ``z`` (order (4.48)) the example program
        ``omnispin_monospinner_example.c`` replays (:func:`build_example`); ``None``: no example
        program.
    initial_state
        The state ``omnispin_monospinner_reset`` sets (the blocks' initial states and
        ``u_prev = 0``); ``None``: zero.

    Raises
    ------
    ParameterError
        If ``target`` is unknown, the parameters are out of range (:func:`check_flight`), or
        the example or the initial state is not finite or of the wrong shape.

    Examples
    --------
    The host package of the LQR and the Kalman filter (4.49), and what an example program and
    the Cortex-M7 target add:

    >>> import tempfile
    >>> from omnispin.toolbox.monospinner import FlightCode, MonospinnerParams, design_controller
    >>> code = FlightCode.lqr(design_controller(MonospinnerParams.reference()))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     host = {p.name for p in write_sources(code.step, code.parameters, tmp)}
    ...     example = {p.name for p in write_sources(code.step, code.parameters,
    ...                                              Path(tmp) / "ex", example=np.zeros((3, 9)))}
    ...     board = {p.name for p in write_sources(code.step, code.parameters, Path(tmp) / "m7",
    ...                                            target="cortex-m7", example=np.zeros((3, 9)))}
    >>> sorted(host)
    ['monospinner_flight_step.c', 'monospinner_flight_step.h', 'omnispin_monospinner.c',
     'omnispin_monospinner.h', 'omnispin_monospinner_bench.c', 'omnispin_monospinner_config.h']
    >>> sorted(example - host), sorted(board - example)
    (['omnispin_example_output.h', 'omnispin_monospinner_example.c',
      'omnispin_monospinner_example_inputs.h'], ['omnispin_monospinner_mps2_an500.ld',
      'omnispin_startup.c'])
    """
    check_target(target)
    function, values = check_flight(flight, parameters)
    state0 = _initial_state(flight, initial_state)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    generated: dict[str, str] = {}
    if example is not None:
        measurements = np.atleast_2d(np.asarray(example, dtype=float))
        if measurements.shape[1] != _N_Z or not np.all(np.isfinite(measurements)):
            raise ParameterError("example", f"must be finite measurements (K, {_N_Z}) in the "
                                 f"order {MEASURED_STATES}")  # fmt: skip
        generated = example_files("omnispin_monospinner", "measurements",
                                  {"z": (measurements, "OMNISPIN_MONOSPINNER_N_Z")}, target)
    files = generate_c(function, directory)
    generated["omnispin_monospinner_config.h"] = _config_header(flight, function, values, state0)
    generated.update((name, c_source(name)) for name in _FIXED)
    return write_texts(directory, generated, files)


def build_example(directory: str | Path, target: str = "host") -> Path:
    """Compile the example program of a package written with an example (cached).

    :func:`~omnispin.solvers.codegen.compile_package_example`.
    """
    return compile_package_example(directory, "omnispin_monospinner",
                                   [f"{FLIGHT_FUNCTION}.c", "omnispin_monospinner.c"], target)


def run_example(program: str | Path, target: str = "host", timeout_s: float = 600.0, *,
                n_state: int) -> dict[str, Any]:  # fmt: skip
    """Run an example program natively or (Cortex-M7) under qemu; parse its output.

    Returns
    -------
    dict
        ``status`` (K,) ints, ``f_com`` (K,) and ``state`` (K, ``n_state``) doubles (exact:
        printed as bit patterns), ``state_bytes`` and ``workspace_bytes`` (``sizeof`` on the
        target), ``done``, ``stack_used_bytes`` (qemu) or ``None``, ``command``,
        ``returncode``.
    """
    return run_example_program(program, target, timeout_s, [("f_com", 1), ("state", n_state)])


def build(flight: FlightStep, parameters: ArrayLike, *, initial_state: ArrayLike | None = None,
          flags: tuple[str, ...] = HOST_FLAGS) -> Path:  # fmt: skip
    """Generate and compile the shared library of the flight step (cached); return its path."""
    with tempfile.TemporaryDirectory(prefix="omnispin-monospinner-") as tmp:
        folder = Path(tmp)
        write_sources(flight, parameters, folder, initial_state=initial_state)
        sources = [folder / f"{FLIGHT_FUNCTION}.c", folder / "omnispin_monospinner.c",
                   folder / "omnispin_monospinner_bench.c"]  # fmt: skip
        return compile_c(sources, kind="shared", flags=flags, name="libomnispin_monospinner.so")


class CompiledFlightStep(FlightLibrary):
    """The generated C flight step, compiled for this host and loaded with ctypes.

    Holds one state (settable through :attr:`state`) and one workspace; :meth:`step` is one
    call of ``omnispin_monospinner_step``.

    Parameters
    ----------
    flight
        The flight step.
    parameters
        Its parameter vector (layout ``flight.params``).
    initial_state
        The state of a reset (``None``: zero), as for :func:`write_sources`.
    library
        A library built by :func:`build` with the same ``initial_state`` (default: build it,
        or load it from the cache).

    Examples
    --------
    The compiled C of the LQR with the Kalman filter (4.49) against the CasADi step along five
    measurements from the hover state; a non-finite measurement keeps the state and holds the
    last command:

    >>> from omnispin.toolbox.monospinner import FlightCode, MonospinnerParams, design_controller
    >>> code = FlightCode.lqr(design_controller(MonospinnerParams.reference()))
    >>> compiled = CompiledFlightStep(code.step, code.parameters)  # built, or cached
    >>> state, checks = np.zeros(code.step.state.size), []
    >>> for z in np.random.default_rng(0).normal(0.0, 0.01, (5, 9)):
    ...     status, f_com = compiled.step(z)
    ...     expected, state, _, _ = (np.asarray(v).ravel()
    ...                              for v in code.step.function(z, state, code.parameters))
    ...     checks.append(status == "ok" and bool(np.isclose(f_com, expected[0]))
    ...                   and bool(np.allclose(compiled.state, state)))
    >>> checks
    [True, True, True, True, True]
    >>> compiled.step(np.full(9, np.nan)) == ("nonfinite_input", f_com)
    True
    >>> bool(np.array_equal(compiled.state, state))
    True
    """

    def __init__(self, flight: FlightStep, parameters: ArrayLike,
                 initial_state: ArrayLike | None = None,
                 library: str | Path | None = None) -> None:  # fmt: skip
        function, self.parameters = check_flight(flight, parameters)
        self.flight = flight
        n_x = flight.state.size
        super().__init__(
            Path(library) if library is not None
            else build(flight, self.parameters, initial_state=initial_state),
            "omnispin_monospinner", n_x, work_sizes([function]),
            [("state_next", ctypes.c_double * n_x),
             ("estimate", ctypes.c_double * function.numel_out(2)),
             ("f_com", ctypes.c_double), ("u", ctypes.c_double)],
            {"move_reference": ([STATE_ARG, DOUBLE_P], ctypes.c_int),
             "step": ([STATE_ARG, WORK_ARG, DOUBLE_P, DOUBLE_P], ctypes.c_int),
             "time_sequence": ([STATE_ARG, WORK_ARG, DOUBLE_P, ctypes.c_int, DOUBLE_P, INT_P,
                                DOUBLE_P], None)},
        )  # fmt: skip

    @property
    def estimate(self) -> np.ndarray:
        """The estimate of the last ``"ok"`` call (the 12 states of (4.43))."""
        return np.array(self._work.estimate[:])

    @property
    def u(self) -> float:
        """The controller's command ``u`` of the last ``"ok"`` call, before the limit (4.45)."""
        return float(self._work.u)

    def move_reference(self, offset: ArrayLike) -> str:
        """The reference position stepped: the C-frame position estimate jumps by ``offset``."""
        o = np.ascontiguousarray(np.asarray(offset, float).ravel())
        if o.size != 3:
            raise ParameterError("offset", f"must have 3 entries (got {o.size})")
        code = self._lib.omnispin_monospinner_move_reference(ctypes.byref(self._state),
                                                             pointer(o))  # fmt: skip
        return FLIGHT_STATUS[code]

    def step(self, z: ArrayLike) -> tuple[str, float]:
        """One control period: the status name and the thrust command ``f_com`` [N]."""
        m = np.ascontiguousarray(np.asarray(z, float).ravel())
        if m.size != _N_Z:
            raise ParameterError("z", f"must have {_N_Z} entries {MEASURED_STATES} "
                                 f"(got {m.size})")  # fmt: skip
        f_com = ctypes.c_double()
        code = self._lib.omnispin_monospinner_step(ctypes.byref(self._state),
                                                   ctypes.byref(self._work), pointer(m),
                                                   ctypes.byref(f_com))  # fmt: skip
        return FLIGHT_STATUS[code], f_com.value

    def time_sequence(self, z: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Call the step along ``K`` measurements (K, 9) from the current state, timed in C.

        Returns
        -------
        tuple
            Seconds per call (K,), commands (K,), status codes (K,).
        """
        m = np.ascontiguousarray(np.asarray(z, float).reshape(-1, _N_Z))
        k = m.shape[0]
        seconds, f_com = np.zeros(k), np.zeros(k)
        status = np.zeros(k, dtype=np.intc)
        self._lib.omnispin_monospinner_time_sequence(
            ctypes.byref(self._state), ctypes.byref(self._work), pointer(m), k, pointer(f_com),
            pointer(status, INT_P), pointer(seconds),
        )
        return seconds, f_com, status.astype(int)
