"""C code of the learned gain schedule of aerial sliding, its build and its Python binding.

The deployed part of the learned variable impedance controller (thesis Part C, sections 3.3
and 3.6) is the gain schedule of :func:`omnispin.symbolic.impedance.gain_schedule`: input
filters, the trained policy network, output filter and slew-rate limit, (7.6)-(7.7).
:func:`write_sources` writes it as a C99 package for a flight computer:

* ``sliding_gain_schedule.c`` / ``.h`` -- CasADi's generated code of the schedule (the network's
  weights and normalisation as constants) and of ``sliding_held_gains`` (the gains a state
  holds, :func:`omnispin.symbolic.impedance.held_gains`); no CasADi runtime, no dynamic memory,
  no loops (a pragma at the top silences exactly ``-Wunused-parameter``, which CasADi's generic
  signature would raise);
* ``omnispin_sliding.h`` / ``omnispin_sliding.c`` -- the flight API (``omnispin_sliding_step``):
  a non-finite measurement gives status ``-1``, a non-finite result ``-4``, a NULL argument
  ``-3``; on an error the state is kept and the gains are those it holds, so the output is
  always finite and inside the ranges of (7.6);
* ``omnispin_sliding_config.h`` -- sizes, the schedule's parameters, the initial state
  (generated);
* ``omnispin_sliding_bench.c`` -- a loop timing every call inside C (host only);
* with an example sequence: ``omnispin_sliding_example.c`` and its recorded measurements, a
  program that replays them and prints every status and gain exactly (:func:`build_example`,
  :func:`run_example`; on the Cortex-M7 under qemu, with the start-up and the board's linker
  script).

:func:`build` compiles it through :func:`omnispin.solvers.codegen.compile_c` (cached by content)
with ``-std=c99 -Wall -Wextra -Werror -O2``, and :class:`CompiledGainSchedule` loads it with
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
    HOST_FLAGS,
    INT_P,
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
from omnispin.symbolic.impedance import (
    ADAPTED_GAINS,
    FILTERED_MEASUREMENTS,
    SCHEDULE_MEASUREMENT,
    SCHEDULE_PARAMETERS,
    SCHEDULE_STATE,
    SCHEDULED_GAINS,
    gain_schedule,
    held_gains,
)

__all__ = [
    "INITIAL_ACTION",
    "SCHEDULE_FUNCTION",
    "SLIDING_STATUS",
    "CompiledGainSchedule",
    "build",
    "build_example",
    "check_parameters",
    "initial_state",
    "run_example",
    "schedule_functions",
    "write_sources",
]

#: Status names by the C status code (``omnispin_sliding.h``).
SLIDING_STATUS: dict[int, str] = {
    0: "ok",
    -1: "nonfinite_input",
    -2: "solver_failure",
    -3: "invalid_argument",
    -4: "numerical_failure",
}
#: Name of the generated schedule (its C symbol and file).
SCHEDULE_FUNCTION = "sliding_gain_schedule"
#: The filtered normalised gains after a reset: the middle of each range, as the toolbox's
#: simulators start a flight with a policy.
INITIAL_ACTION: tuple[float, ...] = (0.5,) * ADAPTED_GAINS.size

_HELD_FUNCTION = "sliding_held_gains"
_FIXED = ("omnispin_sliding.h", "omnispin_sliding.c", "omnispin_sliding_bench.c")


def check_parameters(parameters: ArrayLike) -> np.ndarray:
    """The schedule's parameter vector (:data:`SCHEDULE_PARAMETERS`), checked.

    Raises
    ------
    ParameterError
        Naming the entry: the filter gains must lie in (0, 1], the slew limit be positive, each
        gain range ``0 <= k_min <= k_max`` and ``zeta`` positive, all finite.

    Examples
    --------
    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS
    >>> good = dict(alpha_in=0.1, alpha_out=0.05, slew=0.01, k_min=[5.0, 25.0],
    ...             k_max=[20.0, 100.0], zeta=0.8)
    >>> check_parameters(SCHEDULE_PARAMETERS.pack(**good)).tolist()
    [0.1, 0.05, 0.01, 5.0, 25.0, 20.0, 100.0, 0.8]
    >>> check_parameters(SCHEDULE_PARAMETERS.pack(**{**good, "alpha_in": 1.5}))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: parameters.alpha_in: must be in (0, 1] (got 1.5)
    >>> check_parameters(SCHEDULE_PARAMETERS.pack(**{**good, "k_max": [20.0, 10.0]}))
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: parameters.k_min, parameters.k_max: must satisfy ...
    """
    values = np.asarray(parameters, dtype=float).ravel()
    if values.size != SCHEDULE_PARAMETERS.size:
        raise ParameterError("parameters", f"must have {SCHEDULE_PARAMETERS.size} entries "
                             f"{SCHEDULE_PARAMETERS.names} (got {values.size})")  # fmt: skip
    c = SCHEDULE_PARAMETERS.split(values)
    for name in SCHEDULE_PARAMETERS.names:
        if not np.all(np.isfinite(c[name])):
            raise ParameterError(f"parameters.{name}", f"must be finite (got {c[name]})")
    for name in ("alpha_in", "alpha_out"):
        if not 0.0 < float(c[name][0]) <= 1.0:
            raise ParameterError(f"parameters.{name}", f"must be in (0, 1] (got {c[name][0]})")
    for name in ("slew", "zeta"):
        if float(c[name][0]) <= 0.0:
            raise ParameterError(f"parameters.{name}", f"must be > 0 (got {c[name][0]})")
    if np.any(c["k_min"] < 0.0) or np.any(c["k_max"] < c["k_min"]):
        raise ParameterError("parameters.k_min, parameters.k_max",
                             f"must satisfy 0 <= k_min <= k_max per axis (got {c['k_min']}, "
                             f"{c['k_max']})")  # fmt: skip
    return values


def initial_state() -> np.ndarray:
    """The state after ``omnispin_sliding_reset``: filters at zero, :data:`INITIAL_ACTION`.

    Examples
    --------
    >>> from omnispin.symbolic.impedance import SCHEDULE_STATE
    >>> state = SCHEDULE_STATE.split(initial_state())
    >>> state["pitch_rate_f"], state["friction_f"], state["normal_f"], state["action_f"]
    (array([0.]), array([0.]), array([0.]), array([0.5, 0.5]))
    """
    state = np.zeros(SCHEDULE_STATE.size)
    state[SCHEDULE_STATE["action_f"]] = INITIAL_ACTION
    return state


def schedule_functions(policy: ca.Function) -> tuple[ca.Function, ca.Function]:
    """The generated Functions: the schedule with ``policy`` and the held gains.

    Raises
    ------
    ParameterError
        If ``policy`` does not map the six measurements to two normalised gains.

    Examples
    --------
    With a policy that asks for the middle of both gain ranges, the schedule holds the gains
    of the reset state, which :func:`~omnispin.symbolic.impedance.held_gains` gives too:

    >>> import numpy as np
    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS
    >>> z = ca.SX.sym("z", 6)
    >>> middle = ca.Function("middle", [z], [ca.DM([0.5, 0.5]) + 0 * z[:2]])
    >>> schedule, held = schedule_functions(middle)
    >>> schedule.name(), held.name()
    ('sliding_gain_schedule', 'sliding_held_gains')
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> gains, state_next, pi = (np.asarray(v).ravel()
    ...                          for v in schedule(np.zeros(6), initial_state(), params))
    >>> bool(np.allclose(gains, np.asarray(held(initial_state(), params)).ravel()))
    True
    >>> bool(np.array_equal(state_next, initial_state()))  # zero measurements: a fixed point
    True
    >>> schedule_functions(ca.Function("wide", [z], [z]))  # six outputs, not two
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: policy: must be a Function of one input (6 x 1) ...
    """
    if (policy.n_in() != 1 or policy.n_out() != 1
            or policy.sparsity_in(0).shape != (SCHEDULE_MEASUREMENT.size, 1)
            or policy.sparsity_out(0).shape != (ADAPTED_GAINS.size, 1)):
        raise ParameterError("policy", f"must be a Function of one input "
                             f"({SCHEDULE_MEASUREMENT.size} x 1) and one output "
                             f"({ADAPTED_GAINS.size} x 1)")  # fmt: skip
    return gain_schedule(policy, SCHEDULE_FUNCTION), held_gains(_HELD_FUNCTION)


def _config_header(schedule: ca.Function, held: ca.Function, parameters: np.ndarray) -> str:
    functions = (schedule, held)
    axes = ", ".join(ADAPTED_GAINS.names)
    names = ", ".join(name if SCHEDULE_PARAMETERS.width(name) == 1 else f"{name} ({axes})"
                      for name in SCHEDULE_PARAMETERS.names)  # fmt: skip
    gains = np.asarray(held(initial_state(), parameters)).ravel()
    lines = [
        "/* Generated by omnispin (sliding_codegen): sizes, parameters, initial state. */",
        "#ifndef OMNISPIN_SLIDING_CONFIG_H",
        "#define OMNISPIN_SLIDING_CONFIG_H",
        f"#define OMNISPIN_SLIDING_N_MEASUREMENT {SCHEDULE_MEASUREMENT.size}",
        f"#define OMNISPIN_SLIDING_N_FILTERS {len(FILTERED_MEASUREMENTS)}",
        f"#define OMNISPIN_SLIDING_N_ACTION {ADAPTED_GAINS.size}",
        f"#define OMNISPIN_SLIDING_N_STATE {SCHEDULE_STATE.size}",
        f"#define OMNISPIN_SLIDING_N_GAINS {SCHEDULED_GAINS.size}",
        f"#define OMNISPIN_SLIDING_N_PARAMS {SCHEDULE_PARAMETERS.size}",
        "/* work sizes: the largest of the generated Functions' (at least 1: C has no empty",
        " * arrays) */",
        *(f"#define OMNISPIN_SLIDING_SZ_{name.upper()} {size}"
          for name, size in work_sizes(functions).items()),
        "/* the filters' gains and the slew limit per control period, the stiffness range of the",
        " * normal and the pitch axis [1/s^2], zeta of (7.7):",
        f" * {names} */",
        f"#define OMNISPIN_SLIDING_PARAMS {c_list(parameters)}",
        "/* the filtered normalised gains after a reset, and the gains they give */",
        f"#define OMNISPIN_SLIDING_INITIAL_ACTION {c_list(INITIAL_ACTION)}",
        f"#define OMNISPIN_SLIDING_INITIAL_GAINS {c_list(gains)}",
        "#endif /* OMNISPIN_SLIDING_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def write_sources(
    policy: ca.Function,
    parameters: ArrayLike,
    directory: str | Path,
    *,
    target: str = "host",
    example: ArrayLike | None = None,
) -> list[Path]:
    """Write the C package of the gain schedule with ``policy``; return the files.

    Parameters
    ----------
    policy
        The trained policy ``z -> pi`` with its weights as constants
        (:meth:`omnispin.toolbox.sliding.controllers.StudentPolicy.casadi`).
    parameters
        The schedule's parameters (:data:`SCHEDULE_PARAMETERS`;
        :func:`omnispin.toolbox.sliding.simulation.schedule_parameters` of a vehicle).
    directory
        Output folder (created).
    target
        ``"host"`` or ``"cortex-m7"`` (with an example: adds the bare-metal start-up and the
        MPS2 AN500 linker script for qemu).
    example
        ``(K, 6)`` measurements the example program ``omnispin_sliding_example.c`` replays
        (:func:`build_example`); ``None``: no example program.

    Raises
    ------
    ParameterError
        If ``target`` is unknown, the parameters are out of range
        (:func:`check_parameters`), the policy has the wrong shape or the example is not
        finite or of the wrong shape.

    Examples
    --------
    The host package of a small sigmoid policy, and what an example program and the
    Cortex-M7 target add:

    >>> import tempfile
    >>> import numpy as np
    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS
    >>> z = ca.SX.sym("z", 6)
    >>> W = ca.DM([[1.0, -1.0, 0.5, 0.0, 0.1, 0.0], [0.0, 0.5, -1.0, 1.0, 0.0, 0.05]])
    >>> policy = ca.Function("policy", [z], [1 / (1 + ca.exp(-W @ z))])  # gains in (0, 1)
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     host = {path.name for path in write_sources(policy, params, tmp)}
    ...     example = {path.name for path in write_sources(policy, params, Path(tmp) / "ex",
    ...                                                    example=np.zeros((3, 6)))}
    ...     board = {path.name for path in write_sources(policy, params, Path(tmp) / "m7",
    ...                                                  target="cortex-m7",
    ...                                                  example=np.zeros((3, 6)))}
    >>> sorted(host)
    ['omnispin_sliding.c', 'omnispin_sliding.h', 'omnispin_sliding_bench.c',
     'omnispin_sliding_config.h', 'sliding_gain_schedule.c', 'sliding_gain_schedule.h']
    >>> sorted(example - host), sorted(board - example)
    (['omnispin_example_output.h', 'omnispin_sliding_example.c',
      'omnispin_sliding_example_inputs.h'], ['omnispin_sliding_mps2_an500.ld',
      'omnispin_startup.c'])
    """
    check_target(target)
    values = check_parameters(parameters)
    schedule, held = schedule_functions(policy)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    generated: dict[str, str] = {}
    if example is not None:
        measurements = np.atleast_2d(np.asarray(example, dtype=float))
        if (measurements.shape[1] != SCHEDULE_MEASUREMENT.size
                or not np.all(np.isfinite(measurements))):
            raise ParameterError("example", f"must be finite measurements "
                                 f"(K, {SCHEDULE_MEASUREMENT.size})")  # fmt: skip
        generated = example_files(
            "omnispin_sliding", "measurements",
            {"measurements": (measurements, "OMNISPIN_SLIDING_N_MEASUREMENT")}, target)
    files = generate_c(schedule, directory, more=(held,))
    generated["omnispin_sliding_config.h"] = _config_header(schedule, held, values)
    generated.update((name, c_source(name)) for name in _FIXED)
    return write_texts(directory, generated, files)


def build_example(directory: str | Path, target: str = "host") -> Path:
    """Compile the example program of a package written with an example (cached).

    :func:`~omnispin.solvers.codegen.compile_package_example`.
    """
    return compile_package_example(directory, "omnispin_sliding",
                                   [f"{SCHEDULE_FUNCTION}.c", "omnispin_sliding.c"], target)


def run_example(program: str | Path, target: str = "host",
                timeout_s: float = 600.0) -> dict[str, Any]:  # fmt: skip
    """Run an example program natively or (Cortex-M7) under qemu; parse its output.

    Returns
    -------
    dict
        ``status`` (K,) ints, ``gains`` (K, 4) doubles (exact: printed as bit patterns),
        ``state_bytes`` and ``workspace_bytes`` (``sizeof`` on the target), ``done``,
        ``stack_used_bytes`` (qemu) or ``None``, ``command``, ``returncode``.
    """
    return run_example_program(program, target, timeout_s,
                               [("gains", SCHEDULED_GAINS.size)])


def build(policy: ca.Function, parameters: ArrayLike, *,
          flags: tuple[str, ...] = HOST_FLAGS) -> Path:  # fmt: skip
    """Generate and compile the shared library of the schedule (cached); return its path."""
    with tempfile.TemporaryDirectory(prefix="omnispin-sliding-") as tmp:
        folder = Path(tmp)
        write_sources(policy, parameters, folder)
        sources = [folder / f"{SCHEDULE_FUNCTION}.c", folder / "omnispin_sliding.c",
                   folder / "omnispin_sliding_bench.c"]  # fmt: skip
        return compile_c(sources, kind="shared", flags=flags, name="libomnispin_sliding.so")


class CompiledGainSchedule:
    """The generated C gain schedule, compiled for this host and loaded with ctypes.

    Holds one schedule state (settable through :attr:`state`) and one workspace; :meth:`step`
    is one call of ``omnispin_sliding_step``.

    Parameters
    ----------
    policy
        The trained policy ``z -> pi`` (weights as constants).
    parameters
        The schedule's parameters (:data:`SCHEDULE_PARAMETERS`).
    library
        A library built by :func:`build` (default: build it, or load it from the cache).

    Examples
    --------
    The compiled C of a small sigmoid policy's schedule against the CasADi schedule
    (:func:`schedule_functions`) along five measurements from the reset state; a non-finite
    measurement keeps the state and returns the gains it holds:

    >>> import numpy as np
    >>> from omnispin.symbolic.impedance import SCHEDULE_PARAMETERS
    >>> z = ca.SX.sym("z", 6)
    >>> W = ca.DM([[1.0, -1.0, 0.5, 0.0, 0.1, 0.0], [0.0, 0.5, -1.0, 1.0, 0.0, 0.05]])
    >>> policy = ca.Function("policy", [z], [1 / (1 + ca.exp(-W @ z))])  # gains in (0, 1)
    >>> params = SCHEDULE_PARAMETERS.pack(alpha_in=0.1, alpha_out=0.05, slew=0.01,
    ...                                   k_min=[5.0, 25.0], k_max=[20.0, 100.0], zeta=0.8)
    >>> compiled = CompiledGainSchedule(policy, params)  # built with build(), or cached
    >>> schedule, held = schedule_functions(policy)
    >>> state, checks = initial_state(), []
    >>> for m in np.random.default_rng(0).normal(size=(5, 6)):
    ...     status, gains = compiled.step(m)
    ...     expected, state, _ = (np.asarray(v).ravel() for v in schedule(m, state, params))
    ...     checks.append(status == "ok" and bool(np.allclose(gains, expected))
    ...                   and bool(np.allclose(compiled.state, state)))
    >>> checks
    [True, True, True, True, True]
    >>> status, gains = compiled.step(np.full(6, np.nan))
    >>> status, bool(np.allclose(gains, np.asarray(held(state, params)).ravel()))
    ('nonfinite_input', True)
    >>> bool(np.array_equal(compiled.state, state))
    True
    """

    def __init__(self, policy: ca.Function, parameters: ArrayLike,
                 library: str | Path | None = None) -> None:  # fmt: skip
        self.parameters = check_parameters(parameters)
        schedule, held = schedule_functions(policy)
        self.library_path = (Path(library) if library is not None
                             else build(policy, self.parameters))  # fmt: skip
        sz = work_sizes((schedule, held))
        n_x, n_k, n_a = SCHEDULE_STATE.size, SCHEDULED_GAINS.size, ADAPTED_GAINS.size

        class State(ctypes.Structure):
            _fields_ = [("x", ctypes.c_double * n_x)]

        class Workspace(ctypes.Structure):
            _fields_ = [
                ("arg", ctypes.c_void_p * sz["arg"]), ("res", ctypes.c_void_p * sz["res"]),
                ("iw", ctypes.c_longlong * sz["iw"]), ("w", ctypes.c_double * sz["w"]),
                ("state_next", ctypes.c_double * n_x), ("gains", ctypes.c_double * n_k),
                ("pi", ctypes.c_double * n_a),
            ]  # fmt: skip

        lib = ctypes.CDLL(str(self.library_path))
        state_p, work_p = ctypes.POINTER(State), ctypes.POINTER(Workspace)
        lib.omnispin_sliding_reset.argtypes = [state_p]
        lib.omnispin_sliding_reset.restype = None
        lib.omnispin_sliding_step.argtypes = [state_p, work_p, DOUBLE_P, DOUBLE_P]
        lib.omnispin_sliding_step.restype = ctypes.c_int
        lib.omnispin_sliding_time_sequence.argtypes = [state_p, work_p, DOUBLE_P, ctypes.c_int,
                                                       DOUBLE_P, INT_P, DOUBLE_P]
        lib.omnispin_sliding_time_sequence.restype = None
        self._lib = lib
        self._state = State()
        self._work = Workspace()
        self.reset()

    def reset(self) -> None:
        """Filters at zero, the gains at :data:`INITIAL_ACTION` (``omnispin_sliding_reset``)."""
        self._lib.omnispin_sliding_reset(ctypes.byref(self._state))

    @property
    def state(self) -> np.ndarray:
        """The schedule state (layout :data:`SCHEDULE_STATE`)."""
        return np.array(self._state.x[:])

    @state.setter
    def state(self, value: ArrayLike) -> None:
        self._state.x[:] = [float(v) for v in np.asarray(value, float).ravel()]

    def step(self, measurement: ArrayLike) -> tuple[str, np.ndarray]:
        """One control period: the status name and the gains (layout :data:`SCHEDULED_GAINS`)."""
        m = np.ascontiguousarray(np.asarray(measurement, float).ravel())
        if m.size != SCHEDULE_MEASUREMENT.size:
            raise ParameterError("measurement", f"must have {SCHEDULE_MEASUREMENT.size} entries "
                                 f"{SCHEDULE_MEASUREMENT.names} (got {m.size})")  # fmt: skip
        gains = np.zeros(SCHEDULED_GAINS.size)
        code = self._lib.omnispin_sliding_step(ctypes.byref(self._state),
                                               ctypes.byref(self._work), pointer(m), pointer(gains))
        return SLIDING_STATUS[code], gains

    def time_sequence(self, measurements: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Call the schedule along ``K`` measurements (K, 6) from the current state, timed in C.

        Returns
        -------
        tuple
            Seconds per call (K,), gains (K, 4), status codes (K,).
        """
        m = np.ascontiguousarray(np.asarray(measurements, float).reshape(-1,
                                                                         SCHEDULE_MEASUREMENT.size))
        k = m.shape[0]
        seconds, gains = np.zeros(k), np.zeros((k, SCHEDULED_GAINS.size))
        status = np.zeros(k, dtype=np.intc)
        self._lib.omnispin_sliding_time_sequence(
            ctypes.byref(self._state), ctypes.byref(self._work), pointer(m), k, pointer(gains),
            pointer(status, INT_P), pointer(seconds),
        )
        return seconds, gains, status.astype(int)
