"""C code of the Omav's wrench observer for flight computers, its build and its binding.

The Kalman-filter wrench observer of :func:`omnispin.symbolic.omav_observer.wrench_observer`
(without an inner compensator: on a flight computer the GP compensation's own C follows it)
is written by :func:`write_sources` as a C99 package:

* ``omav_wrench_observer.c`` / ``.h`` -- CasADi's generated code of the observer (with a GP
  model: its posterior mean (5.12) and variance (5.13) with the training data as constants);
  no CasADi runtime, no dynamic memory, loops of fixed length only (a pragma at the top
  silences exactly ``-Wunused-parameter``);
* ``omnispin_observer.h`` / ``omnispin_observer.c`` -- the flight API
  (``omnispin_observer_step``, ``omnispin_observer_sent`` for the command a compensation after
  it sends, ``omnispin_observer_external_wrench``): a non-finite input gives status ``-1``, an
  entry above :data:`~omnispin.solvers.codegen.FLIGHT_INPUT_LIMIT` ``-5``, a non-finite filter
  result ``-4``, a NULL argument ``-3``; on each the filter restarts and the desired wrench
  passes through (or the command sent last is held), so the output is always finite;
* ``omnispin_observer_config.h`` -- sizes, the observer's parameters, the state's offsets
  (generated);
* ``omnispin_observer_bench.c`` -- a loop timing every call inside C (host only);
* with an example sequence: ``omnispin_observer_example.c`` and its recorded inputs, a program
  that replays them and prints every status, wrench and estimate exactly
  (:func:`build_example`, :func:`run_example`; on the Cortex-M7 under qemu).

:func:`build` compiles it with ``-std=c99 -Wall -Wextra -Werror -O2`` through
:func:`omnispin.solvers.codegen.compile_c` (cached by content), and
:class:`CompiledWrenchObserver` loads it with ctypes: Python runs the very code a flight
computer would.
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
from omnispin.symbolic.omav_loop import ESTIMATE
from omnispin.symbolic.omav_observer import FILTER_STATE, OBSERVER_PARAMETERS, OBSERVER_STATE

__all__ = [
    "OBSERVER_FUNCTION",
    "OBSERVER_STATUS",
    "CompiledWrenchObserver",
    "build",
    "build_example",
    "check_parameters",
    "run_example",
    "write_sources",
]

#: Status names by the C status code (``omnispin_observer.h``).
OBSERVER_STATUS: dict[int, str] = {
    0: "ok",
    -1: "nonfinite_input",
    -2: "solver_failure",
    -3: "invalid_argument",
    -4: "numerical_failure",
    -5: "out_of_range",
}
#: Name of the generated observer (its C symbol and file).
OBSERVER_FUNCTION = "omav_wrench_observer"

_FIXED = ("omnispin_observer.h", "omnispin_observer.c", "omnispin_observer_bench.c")
_POSITIVE = ("dt", "q_velocity", "q_rate", "q_force", "q_torque", "r_velocity", "r_rate",
             "p_force", "p_torque")  # fmt: skip


def check_parameters(parameters: ArrayLike) -> np.ndarray:
    """The observer's parameter vector (:data:`OBSERVER_PARAMETERS`), checked.

    Raises
    ------
    ParameterError
        Naming the entry: all finite, the control period, noise densities and variances
        positive, ``reject`` 0 or 1.

    Examples
    --------
    >>> from omnispin.toolbox.omav import OmavParams
    >>> good = dict(vehicle=OmavParams.reference().vector(), dt=0.004, q_velocity=1e-4,
    ...             q_rate=1e-4, q_force=1.0, q_torque=0.01, r_velocity=1e-4, r_rate=2.5e-5,
    ...             p_force=1.0, p_torque=0.01, reject=1, actuator_time_constant=0.0)
    >>> check_parameters(OBSERVER_PARAMETERS.pack(**good)).size == OBSERVER_PARAMETERS.size
    True
    >>> check_parameters(OBSERVER_PARAMETERS.pack(**{**good, "r_rate": 0.0}))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: parameters.r_rate: must be > 0 (got 0.0)
    """
    values = np.asarray(parameters, dtype=float).ravel()
    if values.size != OBSERVER_PARAMETERS.size:
        raise ParameterError("parameters", f"must have {OBSERVER_PARAMETERS.size} entries "
                             f"({OBSERVER_PARAMETERS!r}), got {values.size}")  # fmt: skip
    c = OBSERVER_PARAMETERS.split(values)
    for name in OBSERVER_PARAMETERS.names:
        if not np.all(np.isfinite(c[name])):
            raise ParameterError(f"parameters.{name}", f"must be finite (got {c[name]})")
    for name in _POSITIVE:
        if not float(c[name][0]) > 0.0:
            raise ParameterError(f"parameters.{name}", f"must be > 0 (got {c[name][0]})")
    if not float(c["actuator_time_constant"][0]) >= 0.0:
        raise ParameterError("parameters.actuator_time_constant",
                             f"must be >= 0 (got {c['actuator_time_constant'][0]})")  # fmt: skip
    if float(c["reject"][0]) not in (0.0, 1.0):
        raise ParameterError("parameters.reject", f"must be 0 or 1 (got {c['reject'][0]})")
    return values


def _checked_function(function: ca.Function) -> ca.Function:
    """The observer Function, refused unless it is the wrench observer without an inner."""
    if (function.name() != OBSERVER_FUNCTION or function.n_in() != 5
            or function.numel_in(3) != OBSERVER_STATE.size
            or function.numel_in(4) != OBSERVER_PARAMETERS.size):
        raise ParameterError("function", f"must be {OBSERVER_FUNCTION!r} of omnispin.symbolic."
                             "omav_observer.wrench_observer without an inner compensator "
                             "(a compensation after it has its own C)")  # fmt: skip
    return function


def _config_header(function: ca.Function, values: np.ndarray, *, with_model: bool) -> str:
    names = ", ".join(OBSERVER_PARAMETERS.names)
    lines = [
        "/* Generated by omnispin (omav_observer_codegen): sizes, parameters, offsets. */",
        "#ifndef OMNISPIN_OBSERVER_CONFIG_H",
        "#define OMNISPIN_OBSERVER_CONFIG_H",
        "/* the estimate: position, velocity (E), attitude R (B to E, column-major), body rate */",
        f"#define OMNISPIN_OBSERVER_N_ESTIMATE {ESTIMATE.size}",
        f"#define OMNISPIN_OBSERVER_N_STATE {OBSERVER_STATE.size}",
        f"#define OMNISPIN_OBSERVER_N_PARAMS {OBSERVER_PARAMETERS.size}",
        "/* the largest magnitude of an input entry (above: OMNISPIN_OBSERVER_OUT_OF_RANGE) */",
        f"#define OMNISPIN_OBSERVER_INPUT_LIMIT {FLIGHT_INPUT_LIMIT!r}",
        "/* indices in the state: the external wrench (d_F^E, d_M^B), the command sent last, the",
        " * actuators' lagged wrench, whether the filter has started */",
        f"#define OMNISPIN_OBSERVER_D {OBSERVER_STATE['z'].start + FILTER_STATE['d_F'].start}",
        f"#define OMNISPIN_OBSERVER_W_PREV {OBSERVER_STATE['W_prev'].start}",
        f"#define OMNISPIN_OBSERVER_W_LAG {OBSERVER_STATE['W_lag'].start}",
        f"#define OMNISPIN_OBSERVER_STARTED {OBSERVER_STATE['started'].start}",
        "/* 1: the learned mismatch (5.12)-(5.13) is in the process model, 0: no model */",
        f"#define OMNISPIN_OBSERVER_WITH_MODEL {int(with_model)}",
        "/* work sizes of the generated observer (at least 1: C has no empty arrays) */",
        *(f"#define OMNISPIN_OBSERVER_SZ_{name.upper()} {size}"
          for name, size in work_sizes([function]).items()),
        "/* the vehicle's parameter vector, the control period [s], the process-noise densities,",
        " * the measurement variances, the initial variances of the external wrench, reject:",
        f" * {names} */",
        f"#define OMNISPIN_OBSERVER_PARAMS {c_list(values)}",
        "#endif /* OMNISPIN_OBSERVER_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def write_sources(
    function: ca.Function,
    parameters: ArrayLike,
    directory: str | Path,
    *,
    with_model: bool = False,
    target: str = "host",
    example: tuple[ArrayLike, ArrayLike, ArrayLike] | None = None,
) -> list[Path]:
    """Write the C package of the wrench observer; return the files.

    Parameters
    ----------
    function
        The observer (:func:`omnispin.symbolic.omav_observer.wrench_observer`, no inner
        compensator; :meth:`omnispin.toolbox.omav.WrenchObserver.write_c` passes its own).
    parameters
        Its parameters (:data:`OBSERVER_PARAMETERS`, :func:`check_parameters`).
    directory
        Output folder (created).
    with_model
        Whether ``function`` carries a GP model (recorded in the configuration).
    target
        ``"host"`` or ``"cortex-m7"`` (with an example: adds the bare-metal start-up and the
        MPS2 AN500 linker script for qemu).
    example
        ``(wrenches_des, estimates, wrenches_sent)``, ``(K, 6)``, ``(K, 18)`` and ``(K, 6)``,
        the example program replays; ``None``: no example program.

    Raises
    ------
    ParameterError
        If ``target`` is unknown, the parameters are out of range, ``function`` is not the
        observer or the example is not finite or of the wrong shape.

    Examples
    --------
    >>> import tempfile
    >>> from omnispin.toolbox.omav import OmavParams, WrenchObserver
    >>> observer = WrenchObserver(OmavParams.reference(), 0.004)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     names = sorted(p.name for p in write_sources(observer.function, observer.parameters,
    ...                                                  tmp))
    >>> names
    ['omav_wrench_observer.c', 'omav_wrench_observer.h', 'omnispin_observer.c',
     'omnispin_observer.h', 'omnispin_observer_bench.c', 'omnispin_observer_config.h']
    """
    check_target(target)
    function = _checked_function(function)
    values = check_parameters(parameters)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    generated: dict[str, str] = {}
    if example is not None:
        wrenches, estimates, sent = (np.atleast_2d(np.asarray(a, dtype=float)) for a in example)
        if (wrenches.shape[1] != 6 or estimates.shape[1] != ESTIMATE.size or sent.shape[1] != 6
                or not wrenches.shape[0] == estimates.shape[0] == sent.shape[0]
                or not all(np.all(np.isfinite(a)) for a in (wrenches, estimates, sent))):
            raise ParameterError("example", "must be finite desired wrenches (K, 6), estimates "
                                 f"(K, {ESTIMATE.size}) and sent wrenches (K, 6)")  # fmt: skip
        generated = example_files(
            "omnispin_observer", "desired wrenches, estimates and sent commands",
            {"wrenches_des": (wrenches, "OMNISPIN_OBSERVER_WRENCH"),
             "estimates": (estimates, "OMNISPIN_OBSERVER_N_ESTIMATE"),
             "wrenches_sent": (sent, "OMNISPIN_OBSERVER_WRENCH")}, target)  # fmt: skip
    files = generate_c(function, directory)
    generated["omnispin_observer_config.h"] = _config_header(function, values,
                                                             with_model=with_model)
    generated.update((name, c_source(name)) for name in _FIXED)
    return write_texts(directory, generated, files)


def build_example(directory: str | Path, target: str = "host") -> Path:
    """Compile the example program of a package written with an example (cached).

    :func:`~omnispin.solvers.codegen.compile_package_example`.
    """
    return compile_package_example(directory, "omnispin_observer",
                                   [f"{OBSERVER_FUNCTION}.c", "omnispin_observer.c"], target)


def run_example(program: str | Path, target: str = "host",
                timeout_s: float = 600.0) -> dict[str, Any]:  # fmt: skip
    """Run an example program natively or (Cortex-M7) under qemu; parse its output.

    Returns
    -------
    dict
        ``status`` (K,) ints, ``wrench`` (K, 6) and ``external_wrench`` (K, 6) doubles (exact:
        printed as bit patterns), ``state_bytes``, ``workspace_bytes``, ``done``,
        ``stack_used_bytes`` (qemu) or ``None``, ``command``, ``returncode``.
    """
    return run_example_program(program, target, timeout_s,
                               [("wrench", 6), ("external_wrench", 6)])  # fmt: skip


def build(function: ca.Function, parameters: ArrayLike, *,
          flags: tuple[str, ...] = HOST_FLAGS) -> Path:  # fmt: skip
    """Generate and compile the shared library of the observer (cached); return its path."""
    with tempfile.TemporaryDirectory(prefix="omnispin-observer-") as tmp:
        folder = Path(tmp)
        write_sources(function, parameters, folder)
        sources = [folder / f"{OBSERVER_FUNCTION}.c", folder / "omnispin_observer.c",
                   folder / "omnispin_observer_bench.c"]  # fmt: skip
        return compile_c(sources, kind="shared", flags=flags, name="libomnispin_observer.so")


class CompiledWrenchObserver(FlightLibrary):
    """The generated C wrench observer, compiled for this host and loaded with ctypes.

    Holds one state (settable through :attr:`state`) and one workspace; :meth:`step` is one
    call of ``omnispin_observer_step``, :meth:`sent` one of ``omnispin_observer_sent``.

    Parameters
    ----------
    function, parameters
        As for :func:`write_sources`.
    library
        A library built by :func:`build` with the same arguments (default: build it, or load
        it from the cache).

    Examples
    --------
    The compiled C against the CasADi observer, estimating only (nothing rejected), fed the
    hover wrench and the velocity of a vehicle pushed by 2 N along x; a NaN in the estimate
    restarts the filter and passes the desired wrench through:

    >>> from omnispin.toolbox.omav import ObserverSettings, OmavParams, WrenchObserver
    >>> omav = OmavParams.reference()
    >>> observer = WrenchObserver(omav, 0.004, settings=ObserverSettings(reject=False))
    >>> compiled = CompiledWrenchObserver(observer.function, observer.parameters)
    >>> rest = ESTIMATE.pack(p=np.zeros(3), v=np.zeros(3), R=np.eye(3).ravel(),
    ...                      omega=np.zeros(3))
    >>> hover = np.array([0.0, 0.0, omav.mass * omav.gravity, 0.0, 0.0, 0.0])
    >>> state, checks = np.zeros(OBSERVER_STATE.size), []
    >>> for k in range(100):
    ...     estimate = rest.copy()
    ...     estimate[ESTIMATE["v"]] = [2.0 / omav.mass * 0.004 * k, 0.0, 0.0]
    ...     status, wrench = compiled.step(hover, estimate)
    ...     expected, state = (np.asarray(v).ravel()
    ...                        for v in observer.function(hover, estimate, 0.0, state,
    ...                                                   observer.parameters))
    ...     checks.append(status == "ok" and bool(np.allclose(wrench, expected, atol=1e-12)))
    >>> all(checks), bool(np.allclose(compiled.state, state, atol=1e-12))
    (True, True)
    >>> round(float(compiled.external_wrench[0]), 2)
    2.0
    >>> estimate[0] = np.nan
    >>> status, wrench = compiled.step(hover, estimate)
    >>> status, bool(np.array_equal(wrench, hover)), float(compiled.external_wrench[0])
    ('nonfinite_input', True, 0.0)
    """

    def __init__(self, function: ca.Function, parameters: ArrayLike,
                 library: str | Path | None = None) -> None:  # fmt: skip
        self.function = _checked_function(function)
        self.parameters = check_parameters(parameters)
        super().__init__(
            Path(library) if library is not None else build(self.function, self.parameters),
            "omnispin_observer", OBSERVER_STATE.size, work_sizes([self.function]),
            [("state_next", ctypes.c_double * OBSERVER_STATE.size),
             ("wrench", ctypes.c_double * 6)],
            {"step": ([STATE_ARG, WORK_ARG, DOUBLE_P, DOUBLE_P, DOUBLE_P], ctypes.c_int),
             "sent": ([STATE_ARG, DOUBLE_P], ctypes.c_int),
             "external_wrench": ([STATE_ARG, DOUBLE_P], None),
             "time_sequence": ([STATE_ARG, WORK_ARG, DOUBLE_P, DOUBLE_P, ctypes.c_int, DOUBLE_P,
                                INT_P, DOUBLE_P], None)},
        )  # fmt: skip

    @property
    def external_wrench(self) -> np.ndarray:
        """The estimated external wrench ``(d_F^E, d_M^B)`` [N, N m]."""
        wrench = np.zeros(6)
        self._lib.omnispin_observer_external_wrench(ctypes.byref(self._state), pointer(wrench))
        return wrench

    def step(self, wrench_des: ArrayLike, estimate: ArrayLike) -> tuple[str, np.ndarray]:
        """One control period: the status name and ``W_des`` minus the external wrench."""
        w = _wrench(wrench_des, "wrench_des")
        e = np.ascontiguousarray(np.asarray(estimate, float).ravel())
        if e.size != ESTIMATE.size:
            raise ParameterError("estimate", f"must have {ESTIMATE.size} entries "
                                 f"({ESTIMATE!r}), got {e.size}")  # fmt: skip
        out = np.zeros(6)
        code = self._lib.omnispin_observer_step(ctypes.byref(self._state),
                                                ctypes.byref(self._work), pointer(w), pointer(e),
                                                pointer(out))  # fmt: skip
        return OBSERVER_STATUS[code], out

    def sent(self, wrench_cmd: ArrayLike) -> str:
        """Tell the filter the command sent this period (after a compensation); the status."""
        w = _wrench(wrench_cmd, "wrench_cmd")
        return OBSERVER_STATUS[self._lib.omnispin_observer_sent(ctypes.byref(self._state),
                                                                pointer(w))]

    def time_sequence(
        self, wrenches_des: ArrayLike, estimates: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Call the observer along ``K`` desired wrenches and estimates from the current state.

        Returns
        -------
        tuple
            Seconds per call timed inside C (K,), wrenches (K, 6), status codes (K,).
        """
        w = np.ascontiguousarray(np.asarray(wrenches_des, float).reshape(-1, 6))
        e = np.ascontiguousarray(np.asarray(estimates, float).reshape(-1, ESTIMATE.size))
        if e.shape[0] != w.shape[0]:
            raise ParameterError("estimates", f"must be one per desired wrench ({w.shape[0]}), "
                                 f"got {e.shape[0]}")  # fmt: skip
        k = w.shape[0]
        seconds, out = np.zeros(k), np.zeros((k, 6))
        status = np.zeros(k, dtype=np.intc)
        self._lib.omnispin_observer_time_sequence(
            ctypes.byref(self._state), ctypes.byref(self._work), pointer(w), pointer(e), k,
            pointer(out), pointer(status, INT_P), pointer(seconds),
        )
        return seconds, out, status.astype(int)


def _wrench(value: ArrayLike, field: str) -> np.ndarray:
    w = np.ascontiguousarray(np.asarray(value, float).ravel())
    if w.size != 6:
        raise ParameterError(field, f"must have the 6 entries of a wrench (got {w.size})")
    return w
