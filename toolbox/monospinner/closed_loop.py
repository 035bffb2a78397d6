"""Nonlinear closed-loop simulation of the Monospinner (Part A, (4.1)-(4.8), (4.42)-(4.50)).

Two simulators fly the same loop of blocks (:mod:`omnispin.toolbox.monospinner.blocks`):

* :func:`simulate` -- one vehicle in a Python loop that calls the blocks one control step at a
  time, so any estimator or controller (a Python callable, an MPC, ...) can be plugged in;
  it logs the compute time of each block.
* :func:`simulate_batch` -- many vehicles at once: the blocks, which must be CasADi blocks,
  are composed into one step Function
  (:func:`omnispin.symbolic.monospinner_loop.closed_loop_step`) and compiled to lane-parallel
  C by :class:`omnispin.solvers.batch.BatchStep`; ``backend="casadi"`` runs the same step on
  CasADi's virtual machine.

With the default blocks and the same noise both give the same trajectory (to rounding). The
settings of a run are a :class:`SimulationConfig`; ``docs/monospinner-simulation.md``
describes the loop, the noise and the failure rules.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from omnispin.solvers.batch import BatchStep
from omnispin.solvers.monospinner_flight_codegen import CompiledFlightStep
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.monospinner import (
    INERTIAL_BLOCKS,
    INERTIAL_STATES,
    N_INERTIAL,
    N_PARAMETERS,
    REDUCED_BLOCKS,
    REDUCED_STATES,
)
from omnispin.symbolic.monospinner_loop import (
    DIVERGENCE_LIMITS,
    MEASUREMENT_BLOCKS,
    NOISE_BLOCKS,
    SENSOR_NOISE,
    ClosedLoopStep,
    closed_loop_step,
    health,
    measurement,
    thrust_plant,
)
from omnispin.toolbox.flight_log import entry_columns, read_columns, write_columns
from omnispin.toolbox.loop import BlockTimer, CasadiBlock, NumericFunction, reset_block
from omnispin.toolbox.monospinner.blocks import (
    ControllerBlock,
    EstimatorBlock,
    KalmanFilter,
    LQRController,
    plant_parameters,
    reference_offset,
    sensor_parameters,
)
from omnispin.toolbox.monospinner.control import N_STATES, ControllerDesign
from omnispin.toolbox.monospinner.frames import hover_state
from omnispin.toolbox.monospinner.noise import (
    MOCAP_MODES,
    mocap_divider,
    noise_groups,
    noise_sequence,
    vehicle_keys,
)
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError, scalar
from tqdm import tqdm

__all__ = [
    "BACKENDS",
    "DIVERGENCE_DISTANCE",
    "DIVERGENCE_RATE",
    "LOG_COLUMNS",
    "CompiledLoop",
    "SimulationConfig",
    "Trajectories",
    "compiled_loop",
    "simulate",
    "simulate_batch",
]

#: Default divergence limits: distance from the reference [m] and body-rate norm [rad/s].
DIVERGENCE_DISTANCE = 1e3
DIVERGENCE_RATE = 1e3
#: Evaluators of the compiled loop: the lane-parallel C kernel, or CasADi's virtual machine.
BACKENDS: tuple[str, ...] = ("c", "casadi")

#: A piecewise-constant reference position: ``[(t_start, s_ref), ...]``, ``s_ref`` in E [m].
Reference = Sequence[tuple[float, np.ndarray]]


@dataclass(frozen=True)
class SimulationConfig:
    """Settings of a closed-loop simulation, validated on construction.

    Attributes
    ----------
    duration_s
        Simulated time [s], rounded to whole control steps.
    seed
        Noise seed (64-bit); with the vehicle identities it fixes every noise sample.
    noise
        Measurement and actuator noise (4.47), (4.50); ``False`` flies the noise-free loop.
    mocap
        Motion-capture noise model: ``"hold"`` (a 50 Hz sample held over the control steps,
        the default) or ``"white"`` (per-step white noise of the filter's model (4.47)); see
        :mod:`omnispin.toolbox.monospinner.noise`.
    record_every_s
        Record period [s], a multiple of the control period; ``None`` records the initial
        and the final state only.
    tick0
        Control-step counter at the start (the noise counter; the loop is time-invariant).
    divergence_distance_m, divergence_rate_rad_s
        A flight farther than this from the reference [m], or spinning faster [rad/s], is
        stopped and counted as diverged (``alive == False``), never an exception.
    backend
        :func:`simulate_batch` only: ``"c"`` (the compiled kernel) or ``"casadi"`` (CasADi's
        virtual machine, one mapped call per step; slow, for verification).

    Raises
    ------
    ParameterError
        If ``duration_s``, ``record_every_s`` or a divergence limit is not > 0, ``seed`` or
        ``tick0`` not a non-negative integer, ``noise`` not a boolean, or ``mocap`` or
        ``backend`` not one of the names above; the error names the field.

    Examples
    --------
    >>> SimulationConfig(duration_s=2.0, mocap="white").record_every_s
    0.01
    >>> SimulationConfig(duration_s=-1.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: config.duration_s: must be > 0 (got -1)
    """

    duration_s: float = 10.0
    seed: int = 0
    noise: bool = True
    mocap: str = "hold"
    record_every_s: float | None = 0.01
    tick0: int = 0
    divergence_distance_m: float = DIVERGENCE_DISTANCE
    divergence_rate_rad_s: float = DIVERGENCE_RATE
    backend: str = "c"

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", scalar(self.duration_s, "config.duration_s",
                                                      positive=True))  # fmt: skip
        for name in ("seed", "tick0"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ParameterError(f"config.{name}", f"must be a non-negative integer (got "
                                     f"{value!r})")  # fmt: skip
            object.__setattr__(self, name, int(value))
        if not isinstance(self.noise, (bool, np.bool_)):
            raise ParameterError("config.noise", "must be true or false")
        if self.mocap not in MOCAP_MODES:
            raise ParameterError("config.mocap", f"must be one of {MOCAP_MODES}")
        if self.record_every_s is not None:
            object.__setattr__(self, "record_every_s", scalar(
                self.record_every_s, "config.record_every_s", positive=True))  # fmt: skip
        for name in ("divergence_distance_m", "divergence_rate_rad_s"):
            scalar(getattr(self, name), f"config.{name}", positive=True)
        if self.backend not in BACKENDS:
            raise ParameterError("config.backend", f"must be one of {BACKENDS}")

    def replace(self, **changes: Any) -> SimulationConfig:
        """A copy with some fields changed, validated."""
        return replace(self, **changes)

    def ticks(self, dt: float) -> int:
        """Number of control steps of period ``dt`` in :attr:`duration_s`.

        Raises
        ------
        ParameterError
            If that is more than ``2**53`` steps (beyond any memory, and where the step
            count would lose its exactness).
        """
        ticks = self.duration_s / dt
        if not ticks <= 2.0**53:
            limit, got = 2.0**53 * dt, self.duration_s
            raise ParameterError("config.duration_s", f"must be at most {limit:.3g} s at a "
                                 f"control period of {dt:g} s (got {got:g})")  # fmt: skip
        return int(round(ticks))

    def stride(self, dt: float) -> int:
        """Control steps per record (0: no records between the first and the last)."""
        every = self.record_every_s
        return 0 if every is None else max(1, int(round(every / dt)))

    def steps(self, dt: float) -> tuple[int, int]:
        """``(ticks, stride)`` for a control period ``dt``, checked against each other.

        Raises
        ------
        ParameterError
            If ``duration_s`` is shorter than one control period, or ``record_every_s`` does
            not divide it into whole records (the last record would not be the end); a
            record interval longer than the flight records its start and its end.
        """
        ticks, stride = self.ticks(dt), self.stride(dt)
        stride = min(stride, ticks)
        if ticks < 1:
            raise ParameterError("config.duration_s", f"must be at least one control period "
                                 f"({dt:g} s; got {self.duration_s:g})")  # fmt: skip
        if stride and ticks % stride:
            raise ParameterError("config.record_every_s", f"must divide config.duration_s into "
                                 f"whole records ({self.duration_s:g} s is {ticks} control "
                                 f"periods, a record every {stride})")  # fmt: skip
        return ticks, stride


@dataclass(frozen=True)
class Trajectories:
    """Recorded closed-loop trajectories of N vehicles.

    Attributes
    ----------
    t
        Record times [s], shape (T,); ``t[0]`` is the initial time.
    plant
        Inertial states (T, N, 14), :data:`omnispin.symbolic.monospinner.INERTIAL_STATES`.
    estimate
        The estimator's output (T, N, 12), deviations in the order (4.58); at ``t[0]`` the
        estimator's initial state when it is the estimate (the Kalman filter), else NaN.
    f_com
        Applied (noisy, saturated) thrust command over the step ending at ``t`` (T, N) [N];
        ``NaN`` at ``t[0]`` and after a failure.
    s_ref
        Reference position at each record (T, N, 3) [m].
    alive
        Whether each vehicle stayed finite and within the divergence limits (N,).
    tick
        Control-step counter at the end.
    state
        Full loop states (T, N, NX) of :func:`simulate_batch`, laid out as :attr:`layout`
        (``None`` from :func:`simulate`).
    layout
        Layout of :attr:`state` (plant, estimator, u_prev, controller).
    block_times
        :func:`simulate` only: compute time of each block per control step [s].

    Examples
    --------
    A tenth of a second of hover from :func:`simulate`: 100 control steps of 1 ms, recorded
    every 10 ms from ``t[0] = 0``; one vehicle, alive, with no command before the first step:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner import hover_state
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> flight = simulate(vehicle, design, config=SimulationConfig(duration_s=0.1))
    >>> flight.t.shape, float(flight.t[0]), flight.tick
    ((11,), 0.0, 100)
    >>> flight.plant.shape, flight.estimate.shape, flight.f_com.shape, flight.s_ref.shape
    ((11, 1, 14), (11, 1, 12), (11, 1), (11, 1, 3))
    >>> bool(flight.alive[0]), bool(np.isnan(flight.f_com[0, 0])), flight.distance().shape
    (True, True, (11, 1))
    >>> flight.state is None, sorted(flight.block_times)  # the Python loop's
    (True, ['controller', 'estimator', 'plant'])

    Started at control step 50, the records start at ``t[0] = 0.05 s``; a flight 1 m from
    the reference with a divergence limit of 0.5 m is stopped at once, never commanded:

    >>> later = simulate(vehicle, design, config=SimulationConfig(duration_s=0.1, tick0=50))
    >>> float(later.t[0]), later.tick
    (0.05, 150)
    >>> low = hover_state(design, s_ref=np.array([0.0, 0.0, -1.0]))
    >>> config = SimulationConfig(duration_s=0.1, divergence_distance_m=0.5)
    >>> lost = simulate(vehicle, design, config=config, x0=low)
    >>> bool(lost.alive[0]), bool(np.isnan(lost.f_com).all())
    (False, True)
    """

    t: np.ndarray
    plant: np.ndarray
    estimate: np.ndarray
    f_com: np.ndarray
    s_ref: np.ndarray
    alive: np.ndarray
    tick: int
    state: np.ndarray | None = None
    layout: Layout | None = None
    block_times: dict[str, np.ndarray] | None = field(default=None, compare=False)

    def distance(self) -> np.ndarray:
        """Distance of the centre of mass from the reference (T, N) [m]."""
        return np.linalg.norm(self.plant[:, :, INERTIAL_BLOCKS["s"]] - self.s_ref, axis=2)

    @property
    def final_state(self) -> np.ndarray:
        """Loop state at the end (N, NX); ``layout`` names each block's entries."""
        if self.state is None:
            raise ValueError("the Python loop does not record a loop state")
        return self.state[-1]

    @property
    def controller_state(self) -> np.ndarray:
        """The controller block's state (T, N, n); the LQR's is the height integral."""
        if self.state is None or self.layout is None:
            raise ValueError("the Python loop does not record a loop state")
        return self.state[:, :, self.layout["controller"]]

    def write_csv(self, path: str | Path) -> Path:
        """Write the flights as a CSV flight log (:mod:`omnispin.toolbox.flight_log`).

        A row per vehicle and record (vehicle by vehicle), the columns ``vehicle``, ``t_s``
        and :data:`LOG_COLUMNS`: the inertial state, the estimate (deviations in the order
        (4.58)), the applied thrust command and the reference position. Which vehicles stayed
        alive and the final tick are in the first line's facts; the batch's loop state and
        the compute times are not written. Returns ``path``.

        Examples
        --------
        Written and read back, the flight is the same:

        >>> import tempfile, numpy as np
        >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
        >>> vehicle = MonospinnerParams.reference()
        >>> flight = simulate(vehicle, design_controller(vehicle),
        ...                   config=SimulationConfig(duration_s=0.05))
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     again = Trajectories.read_csv(flight.write_csv(f"{folder}/flight.csv"))
        >>> bool(np.array_equal(again.plant, flight.plant)), again.tick == flight.tick
        (True, True)
        >>> LOG_COLUMNS["plant"][:2], LOG_COLUMNS["estimate"][-1], LOG_COLUMNS["f_com"]
        (['s_x_m', 's_y_m'], 'est_f_P_N', ['f_com_N'])
        """
        n_t, n = self.f_com.shape
        columns: dict[str, Any] = {"vehicle": np.repeat(np.arange(n), n_t),
                                   "t_s": np.tile(self.t, n)}  # fmt: skip
        for name, labels in LOG_COLUMNS.items():
            values = np.reshape(getattr(self, name), (n_t, n, len(labels))).transpose(1, 0, 2)
            columns.update(zip(labels, values.reshape(n * n_t, -1).T, strict=True))
        facts = {"vehicle_type": "monospinner", "format": LOG_FORMAT,
                 "alive": self.alive.tolist(), "tick": self.tick}  # fmt: skip
        return write_columns(path, columns, facts)

    @classmethod
    def read_csv(cls, path: str | Path) -> Trajectories:
        """The flights of a log :meth:`write_csv` wrote (without loop state, compute times).

        Raises
        ------
        ParameterError
            Naming the file, when it is not a Monospinner flight log or lacks a column.
        """
        columns, facts = read_columns(
            path, log_format=(LOG_FORMAT, "a Monospinner flight log"),
            required=("vehicle", "t_s", *sum(LOG_COLUMNS.values(), [])))
        n = len(facts["alive"])
        n_t = len(columns["t_s"]) // max(n, 1)
        fields = {name: np.column_stack([columns[c] for c in labels])
                  .reshape(n, n_t, len(labels)).transpose(1, 0, 2)
                  for name, labels in LOG_COLUMNS.items()}  # fmt: skip
        fields["f_com"] = fields["f_com"][:, :, 0]
        return cls(t=np.asarray(columns["t_s"][:n_t], dtype=float), alive=np.array(facts["alive"]),
                   tick=int(facts["tick"]), **fields)  # fmt: skip


#: Format of a Monospinner flight log's facts (:meth:`Trajectories.write_csv`).
LOG_FORMAT = "omnispin-monospinner-flight-1"
#: Units of the states' entries in the log's column names (the quaternion's: none).
_UNITS = {"phi": "rad", "theta": "rad", "p": "rad_s", "q": "rad_s", "r": "rad_s",
          "p_B": "rad_s", "q_B": "rad_s", "r_B": "rad_s", "f_P": "N",
          **{f"s_{a}": "m" for a in "xyz"}, **{f"v_{a}": "m_s" for a in "xyz"}}  # fmt: skip
#: The columns of a Monospinner flight log, by :class:`Trajectories` field (besides
#: ``vehicle`` and ``t_s``), with their units.
LOG_COLUMNS: dict[str, list[str]] = {
    "plant": entry_columns(Layout.from_names(INERTIAL_STATES), units=_UNITS),
    "estimate": entry_columns(Layout.from_names(REDUCED_STATES), "est_", units=_UNITS),
    "f_com": ["f_com_N"],
    "s_ref": entry_columns(Layout(("s_ref", 3)), units={"s_ref": "m"}),
}


# --------------------------------------------------------------------------------------------
# The compiled batch


@dataclass(frozen=True)
class CompiledLoop:
    """The loop of given blocks as one step Function compiled for batches of flights.

    Attributes
    ----------
    step
        The composed step and its layouts (:class:`~omnispin.symbolic.monospinner_loop.
        ClosedLoopStep`).
    batch
        Its compiled runner, with the noise groups of ``mocap_div``.
    """

    step: ClosedLoopStep
    batch: BatchStep

    def initial_state(
        self, x0: np.ndarray, estimator: np.ndarray, controller: np.ndarray, n: int
    ) -> np.ndarray:
        """Loop states (n, NX): plant ``x0`` (14 or 14 x n), block states, ``u_prev = 0``."""
        layout = self.step.state
        state = np.zeros((n, layout.size))
        state[:, layout["plant"]] = np.broadcast_to(
            np.asarray(x0, dtype=float).reshape(N_INERTIAL, -1), (N_INERTIAL, n)
        ).T
        for name, value in (("estimator", estimator), ("controller", controller)):
            width = layout.width(name)
            state[:, layout[name]] = np.broadcast_to(
                np.asarray(value, dtype=float).reshape(width, -1), (width, n)
            ).T
        return state

    def flight_parameters(
        self,
        design: ControllerDesign,
        vehicle_p: np.ndarray,
        estimator: np.ndarray,
        controller: np.ndarray,
        config: SimulationConfig,
    ) -> np.ndarray:
        """Parameter vectors (n, NP) of flights of one design; ``s_ref`` at the origin.

        ``vehicle_p`` is (n, N_PARAMETERS); ``estimator`` and ``controller`` are the blocks'
        parameters.
        """
        layout = self.step.params
        n = vehicle_p.shape[0]
        out = np.empty((n, layout.size))
        out[:, layout["vehicle"]] = vehicle_p
        out[:, layout["sensor"]] = sensor_parameters(design, config.noise, config.mocap)
        out[:, layout["f_bar"]] = design.f_bar
        out[:, layout["f_max"]] = design.max_thrust
        out[:, layout["dt"]] = design.dt
        out[:, layout["actuator_std"]] = design.noise.actuator_std_N if config.noise else 0.0
        out[:, layout["estimator"]] = estimator
        out[:, layout["controller"]] = controller
        out[:, layout["s_ref"]] = 0.0
        out[:, layout["limits"]] = _divergence_limits(config)
        return out


@cache
def compiled_loop(
    drag_law: str = "norm",
    mocap_div: int = 20,
    estimator: ca.Function | None = None,
    controller: ca.Function | None = None,
) -> CompiledLoop:
    """The :class:`CompiledLoop` of the blocks' Functions (default: Kalman filter and LQR).

    Built once per process and drag law, motion-capture divider and block Functions; the
    compiled kernel is cached on disk (:func:`omnispin.solvers.codegen.compile_c`).
    """
    step = closed_loop_step(drag_law, estimator, controller)
    name = f"monospinner_closed_loop_{drag_law}_{mocap_div}"
    return CompiledLoop(step, BatchStep(step.function, noise_groups(mocap_div), name))


def _divergence_limits(config: SimulationConfig) -> np.ndarray:
    """The divergence limits of ``config`` as the input of :func:`health`."""
    return DIVERGENCE_LIMITS.pack(distance=config.divergence_distance_m,
                                  rate=config.divergence_rate_rad_s)  # fmt: skip


def _casadi_block(block: Any, kind: str, dt: float) -> CasadiBlock:
    """The CasADi form of a block: itself, or its ``casadi_block(dt)``."""
    if isinstance(block, CasadiBlock):
        return block
    method = getattr(block, "casadi_block", None)
    inner = method(dt) if callable(method) else None
    if isinstance(inner, CasadiBlock):
        return inner
    raise TypeError(
        f"the compiled batch needs a CasADi {kind} block (a CasadiBlock or an object whose "
        f"casadi_block(dt) returns one), got {type(block).__name__}; fly Python blocks with "
        "simulate()"
    )


def _vehicle_rows(plant: MonospinnerParams | np.ndarray) -> tuple[np.ndarray, str | None]:
    """Vehicle parameter rows (n, N_PARAMETERS) and the drag law if known."""
    if isinstance(plant, MonospinnerParams):
        return plant.vector()[None, :], plant.drag_law
    p = np.asarray(plant, dtype=float)
    return p.reshape(N_PARAMETERS, -1).T, None


def _schedule(
    reference: Reference | None, n: int, dt: float, tick0: int
) -> list[tuple[int, np.ndarray]]:
    """``(first tick relative to tick0, s_ref (n, 3))`` of each reference segment flown.

    Start times are on the flight's clock (tick ``tick0`` is the first): the segment active at
    ``tick0`` (the last one starting at or before it; the first one if none does) starts the
    flight, the later ones follow.

    Raises
    ------
    ParameterError
        If the segments' start times do not increase by at least one control period.
    """
    schedule = list(reference) if reference is not None else [(0.0, np.zeros(3))]
    ticks = [int(round(t_start / dt)) for t_start, _ in schedule]
    if any(b <= a for a, b in zip(ticks, ticks[1:], strict=False)):
        raise ParameterError("reference", "the segments' start times must increase by at "
                             f"least one control period (got {[t for t, _ in schedule]})")
    first = max((k for k, tick in enumerate(ticks) if tick <= tick0), default=0)
    segments = []
    for k in range(first, len(schedule)):
        s = schedule[k][1]
        s_ref = np.broadcast_to(np.asarray(s, dtype=float).reshape(3, -1), (3, n)).T.copy()
        segments.append((0 if k == first else ticks[k] - tick0, s_ref))
    return segments


#: Simulated seconds per chunk of a batch flown with a progress bar.
PROGRESS_CHUNK_S = 0.5


def _chunks(start: int, end: int, chunk: int) -> list[tuple[int, int]]:
    """``(first tick, length)`` of the runs that cover ticks ``[start, end)``."""
    return [(tick, min(chunk, end - tick)) for tick in range(start, end, chunk)]


def simulate_batch(
    design: ControllerDesign,
    plant: MonospinnerParams | np.ndarray,
    x0: np.ndarray | None = None,
    config: SimulationConfig | None = None,
    *,
    reference: Reference | None = None,
    x_hat0: np.ndarray | None = None,
    estimator: EstimatorBlock | CasadiBlock | None = None,
    controller: ControllerBlock | CasadiBlock | None = None,
    vehicle_ids: np.ndarray | None = None,
    drag_law: str = "norm",
    progress: bool = False,
) -> Trajectories:
    """Fly N vehicles at once in the compiled closed loop (4.44)-(4.50).

    Parameters
    ----------
    design
        The controller design: equilibrium, sensor model, command limits, default blocks.
    plant
        The flown vehicles: a :class:`MonospinnerParams`, or parameter vectors
        (N_PARAMETERS, N) or (N_PARAMETERS,) with the drag law ``drag_law``.
    x0
        Initial inertial states, (14, N) or (14,); the hover state (4.27) by default.
    config
        Duration, seed, noise, records, divergence limits, backend.
    reference
        Piecewise-constant reference position ``[(t_start, s_ref), ...]``, ``s_ref`` of shape
        (3,) or (3, N), start times increasing, on the flight's clock (``config.tick0``
        first); the origin by default. At a step the estimator state's position entries move
        by the known jump (:func:`~omnispin.toolbox.monospinner.blocks.reference_offset`).
        Steps must fall on record times.
    x_hat0
        Initial estimator state, (n_e,) or (n_e, N); the estimator block's own by default
        (zero, the equilibrium, for the Kalman filter).
    estimator, controller
        CasADi blocks (:class:`~omnispin.toolbox.loop.CasadiBlock`, or an object whose
        ``casadi_block(dt)`` returns one, as
        :class:`~omnispin.toolbox.monospinner.blocks.EstimatorBlock` and
        :class:`~omnispin.toolbox.monospinner.blocks.ControllerBlock` do), shared by every
        vehicle; the design's Kalman filter and LQR by default.
    vehicle_ids
        Noise identities of the vehicles (default ``0..N-1``).
    drag_law
        The plant's drag law when ``plant`` is a parameter array.
    progress
        Show a progress bar over the simulated time (the flights advance in chunks of about
        :data:`PROGRESS_CHUNK_S`, whole record periods, which gives the same result).

    Returns
    -------
    Trajectories

    Examples
    --------
    Eight throws with their body rates 20 % too slow, flown at once:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> x0 = np.repeat(hover_state(design)[:, None], 8, axis=1)
    >>> x0[INERTIAL_BLOCKS["omega"]] *= 0.8
    >>> flights = simulate_batch(design, vehicle, x0, SimulationConfig(duration_s=3.0))
    >>> flights.plant.shape, bool(flights.alive.all())
    ((301, 8, 14), True)
    >>> bool(np.all(flights.distance()[-1] < 0.1))  # back near the reference
    True
    """
    config = config or SimulationConfig()
    rows, law = _vehicle_rows(plant)
    drag_law = law or drag_law
    est = _casadi_block(estimator if estimator is not None else KalmanFilter(design),
                        "estimator", design.dt)  # fmt: skip
    ctrl = _casadi_block(controller if controller is not None else LQRController(design),
                         "controller", design.dt)  # fmt: skip
    loop = compiled_loop(drag_law, mocap_divider(config.mocap, design.noise.rate_ratio),
                         est.function, ctrl.function)  # fmt: skip
    layout = loop.step.state
    x0 = hover_state(design) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape[0] != N_INERTIAL or x0.size == 0 or x0.ndim > 2:
        raise ParameterError("x0", f"must be ({N_INERTIAL},) or ({N_INERTIAL}, N) with N >= 1 "
                             f"(got {x0.shape})")  # fmt: skip
    n = max(x0.reshape(N_INERTIAL, -1).shape[1], rows.shape[0])
    if x_hat0 is not None:
        width = layout.width("estimator")
        x_hat = np.asarray(x_hat0, dtype=float)
        if x_hat.shape[0] != width or x_hat.size == 0 or x_hat.ndim > 2:
            raise ParameterError("x_hat0", f"must be ({width},) or ({width}, N), the "
                                 f"estimator's state (got {x_hat.shape})")  # fmt: skip
        n = max(n, x_hat.reshape(width, -1).shape[1])
    if rows.shape[0] not in (1, n):
        raise ValueError(f"{rows.shape[0]} parameter vectors for {n} vehicles")
    if vehicle_ids is not None and np.size(vehicle_ids) != n:
        raise ParameterError("vehicle_ids", f"must have one entry per vehicle ({n}, got "
                             f"{np.size(vehicle_ids)})")  # fmt: skip
    state = loop.initial_state(x0, est.state0 if x_hat0 is None else x_hat0, ctrl.state0, n)
    rows = np.broadcast_to(rows, (n, N_PARAMETERS))
    params = loop.flight_parameters(design, rows, est.params, ctrl.params, config)
    ids = np.arange(n) if vehicle_ids is None else np.asarray(vehicle_ids)
    keys = vehicle_keys(config.seed, ids)
    dt = design.dt
    n_ticks, stride = config.steps(dt)
    segments = _schedule(reference, n, dt, config.tick0)
    bounds = [start for start, _ in segments[1:]] + [n_ticks]
    alive = np.ones(n, dtype=bool)
    estimate0 = (
        state[:, layout["estimator"]].copy()
        if layout.width("estimator") == N_STATES
        else np.full((n, N_STATES), np.nan)
    )
    record = loop.step.record
    states, f_com, estimates, refs = [state.copy()], [np.full(n, np.nan)], [estimate0], [
        segments[0][1]
    ]
    previous = segments[0][1]
    # chunks of whole record periods, so the records fall where one run puts them
    chunk = max(1, int(PROGRESS_CHUNK_S / dt)) if progress else max(n_ticks, 1)
    if progress and stride:
        chunk = max(stride, chunk - chunk % stride)
    bar = tqdm(total=round(n_ticks * dt, 9), unit="s", desc="flights", disable=not progress)
    for (start, s_ref), end in zip(segments, bounds, strict=True):
        end = min(end, n_ticks)
        if end <= start:
            continue
        if start > 0:
            offset = reference_offset(state[:, layout["plant"]], design.lin.R_CB, previous, s_ref)
            estimator_state = state[:, layout["estimator"]]  # a view: moved in place
            estimator_state[:, REDUCED_BLOCKS["s"]] += offset
        previous = s_ref
        if stride and (start % stride or (end - start) % stride) and end != n_ticks:
            raise ValueError("reference changes must fall on record times")
        params[:, loop.step.params["s_ref"]] = s_ref
        for tick, length in _chunks(start, end, chunk):
            run = loop.batch.run(
                state, params, keys, length, tick0=config.tick0 + tick, stride=stride,
                alive=alive, backend=config.backend,
            )  # fmt: skip
            state, alive = run.state, run.alive
            for rec in run.records:
                states.append(rec[:, : layout.size])
                y = rec[:, layout.size :]
                f_com.append(y[:, record["f_com"]][:, 0])
                estimates.append(y[:, record["estimate"]])
                refs.append(s_ref)
            bar.update(length * dt)
    bar.close()
    if not stride:
        states.append(state.copy())
        f_com.append(np.full(n, np.nan))
        estimates.append(np.full((n, N_STATES), np.nan))
        refs.append(segments[-1][1])
        t = config.tick0 * dt + np.array([0.0, dt * n_ticks])
    else:
        t = config.tick0 * dt + dt * stride * np.arange(len(states))
    all_states = np.array(states)
    return Trajectories(
        t=t,
        plant=all_states[:, :, layout["plant"]],
        estimate=np.array(estimates),
        f_com=np.array(f_com),
        s_ref=np.array(refs),
        alive=alive,
        tick=config.tick0 + n_ticks,
        state=all_states,
        layout=layout,
    )


# --------------------------------------------------------------------------------------------
# The Python loop


def _python_block(block: Any, kind: str) -> Any:
    """A block to call as the protocol says: a callable, or a CasADi block wrapped."""
    if isinstance(block, CasadiBlock):
        block = EstimatorBlock(block) if kind == "estimator" else ControllerBlock(block)
    if not callable(block):
        raise TypeError(f"the {kind} must be callable or a CasadiBlock, got {block!r}")
    return block


def _command(value: Any) -> float:
    """A controller's output as a float thrust command deviation."""
    u = np.asarray(value, dtype=float).ravel()
    if u.size != 1:
        raise ValueError(f"the controller must return one thrust command deviation, got {u.size}")
    return float(u[0])


def _check_flight_code(flight_code: CompiledFlightStep, design: ControllerDesign,
                       **given: Any) -> None:  # fmt: skip
    """The flight code replaces those arguments and runs at the design's control period."""
    names = sorted(name for name, value in given.items() if value is not None)
    if names:
        raise ParameterError("flight_code", "replaces the estimator and the controller: pass "
                             f"none of {', '.join(names)}")  # fmt: skip
    dt = float(flight_code.flight.params.split(flight_code.parameters)["dt"][0])
    if not np.isclose(dt, design.dt, rtol=1e-9, atol=0.0):
        raise ParameterError("flight_code", f"was built for a control period of {dt:g} s; the "
                             f"design's is {design.dt:g} s")  # fmt: skip


def _with_estimate(flight_code: CompiledFlightStep, x_hat0: np.ndarray) -> np.ndarray:
    """The flight code's state with its estimator's state set to ``x_hat0``."""
    layout = flight_code.flight.state
    x_hat0 = np.asarray(x_hat0, dtype=float).ravel()
    if layout.width("estimator") != N_STATES or x_hat0.size != N_STATES:
        raise ParameterError("x_hat0", f"must be the {N_STATES} states of the flight code's "
                             f"estimator ({layout!r}; got {x_hat0.size})")  # fmt: skip
    state = flight_code.state
    state[layout["estimator"]] = x_hat0
    return state


def simulate(
    params: MonospinnerParams,
    design: ControllerDesign,
    *,
    controller: Callable[[np.ndarray, np.ndarray, float], float] | CasadiBlock | None = None,
    estimator: Callable[[np.ndarray], np.ndarray] | CasadiBlock | None = None,
    config: SimulationConfig | None = None,
    x0: np.ndarray | None = None,
    x_hat0: np.ndarray | None = None,
    reference: Reference | None = None,
    vehicle_id: int = 0,
    flight_code: CompiledFlightStep | None = None,
) -> Trajectories:
    """Fly one vehicle in a Python loop of blocks, one control step at a time.

    Each step: the measurement (4.47)-(4.48) of the plant state with the noise of step ``k``
    (:func:`omnispin.toolbox.monospinner.noise.noise_samples`, the compiled kernel's samples),
    ``estimate = estimator(measurement)``, ``u = controller(reference, estimate, dt)``, the
    command limit ``u_sent = clip(f_bar + u, 0, f_max) - f_bar`` (the next measurement's
    ``u_prev``) and one RK4 step of the plant with the actuator noise and the thrust
    saturation (:func:`omnispin.symbolic.monospinner_loop.thrust_plant`). The signals are
    described in :mod:`omnispin.toolbox.monospinner.blocks`; the reference handed to the
    controller is zero (hover at the reference position).

    Parameters
    ----------
    params
        The flown vehicle (may differ from the one ``design`` was made for).
    design
        The controller design: equilibrium, sensor model, command limits, default blocks.
    controller
        ``controller(reference, estimate, dt) -> u`` or a CasADi controller block; the
        design's LQR (4.44) by default.
    estimator
        ``estimator(measurement) -> estimate`` or a CasADi estimator block; the design's
        Kalman filter (4.49) by default.
    config
        Duration, seed, noise, records and divergence limits (``backend`` is not used).
    x0
        Initial inertial state (14,); the hover state (4.27) by default.
    x_hat0
        Initial estimate of the default Kalman filter (12), or of the flight code's estimator;
        give your own estimator its initial state instead.
    reference
        Piecewise-constant reference position ``[(t_start, s_ref), ...]`` in E [m], start
        times increasing, on the flight's clock as in :func:`simulate_batch`. At a step an
        estimator with ``move_reference(offset)`` is told the jump of ``s^C``.
    vehicle_id
        The vehicle's noise identity (its index in a batch).
    flight_code
        The compiled C of a flight code (:meth:`~omnispin.toolbox.monospinner.FlightCode.
        compiled`): it replaces the estimator, the controller and the command limit, fed the
        measurement ``z`` of each step and told a reference step, a software-in-the-loop
        flight of the very code a flight computer runs. It is reset first; its step is timed
        as the ``controller``'s and the estimate recorded is the C's; the plant takes its
        command ``f_bar + u`` before the limit, as in the loop of blocks (the actuator noise
        enters before the saturation). Its control period must be the design's.

    Returns
    -------
    Trajectories
        One vehicle (N = 1), with the compute time of each block per step.

    Examples
    --------
    Hover for half a second with the default blocks, then with a controller of one's own:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> config = SimulationConfig(duration_s=0.5)
    >>> flight = simulate(vehicle, design, config=config)
    >>> flight.plant.shape  # records at t = 0, 0.01, ..., 0.5 s; one vehicle; inertial state
    (51, 1, 14)
    >>> bool(flight.alive[0]), bool(flight.distance()[-1, 0] < 0.01)
    (True, True)
    >>> def lqr(reference, estimate, dt):  # u = -K_d (x_hat - x_ref), (4.44)
    ...     return float(-design.K_d[0] @ (estimate - reference))
    >>> mine = simulate(vehicle, design, controller=lqr, config=config)
    >>> bool(np.allclose(mine.plant, flight.plant, rtol=0, atol=1e-12))
    True

    The compiled C of the flight code in place of the blocks (software in the loop):

    >>> from omnispin.toolbox.monospinner import FlightCode
    >>> c = simulate(vehicle, design, config=config, flight_code=FlightCode.lqr(design).compiled())
    >>> bool(np.allclose(c.plant, flight.plant, rtol=0, atol=1e-12))
    True
    """
    config = config or SimulationConfig()
    if flight_code is not None:
        _check_flight_code(flight_code, design, controller=controller, estimator=estimator)
        flight_code.reset()
        if x_hat0 is not None:
            flight_code.state = _with_estimate(flight_code, x_hat0)
        x_hat0 = None
    if estimator is not None and x_hat0 is not None:
        raise ValueError("x_hat0 initialises the default Kalman filter; set the initial state "
                         "of your own estimator on it")  # fmt: skip
    est = _python_block(estimator if estimator is not None else KalmanFilter(design, x_hat0),
                        "estimator")  # fmt: skip
    ctrl = _python_block(controller if controller is not None else LQRController(design),
                         "controller")  # fmt: skip
    reset_block(est)
    reset_block(ctrl)
    x = hover_state(design) if x0 is None else np.asarray(x0, dtype=float).ravel().copy()
    plant = NumericFunction(thrust_plant(params.drag_law))
    plant_p = plant_parameters(params.vector(), design, config.noise)
    sensor = NumericFunction(measurement())
    sensor_p = sensor_parameters(design, config.noise, config.mocap)
    healthy = NumericFunction(health())
    limits = _divergence_limits(config)
    sensor_rows = np.concatenate([np.arange(NOISE_BLOCKS.size)[NOISE_BLOCKS[name]]
                                  for name in SENSOR_NOISE.names])  # fmt: skip
    actuator = NOISE_BLOCKS.index("actuator")
    dt, f_bar, f_max = design.dt, design.f_bar, design.max_thrust
    n_ticks, stride = config.steps(dt)
    key = int(vehicle_keys(config.seed, np.array([vehicle_id]))[0])
    noise = noise_sequence(key, config.tick0, n_ticks, mocap_divider(config.mocap,
                                                                     design.noise.rate_ratio))
    segments = _schedule(reference, 1, dt, config.tick0)
    starts = {start: s_ref[0] for start, s_ref in segments}
    s_ref = segments[0][1][0]
    x_ref = np.zeros(N_STATES)
    u_prev = 0.0
    alive = True
    timer = BlockTimer(("estimator", "controller", "plant"))
    state0 = (getattr(est, "state", None) if flight_code is None
              else flight_code.state[flight_code.flight.state["estimator"]])  # fmt: skip
    estimate = (
        np.array(state0, dtype=float)
        if state0 is not None and np.size(state0) == N_STATES
        else np.full(N_STATES, np.nan)
    )
    rows: list[tuple[np.ndarray, np.ndarray, float, np.ndarray]] = [
        (x.copy(), estimate, np.nan, s_ref)
    ]
    f_com = np.nan
    for k in range(n_ticks):
        if k in starts and k > 0:
            new_ref = starts[k]
            move = getattr(est if flight_code is None else flight_code, "move_reference", None)
            if alive and callable(move):
                move(reference_offset(x, design.lin.R_CB, s_ref, new_ref)[0])
            s_ref = new_ref
        if alive:
            w = noise[k]
            (z,) = sensor(x, s_ref, w[sensor_rows], sensor_p)
            if flight_code is None:
                meas = MEASUREMENT_BLOCKS.pack(z=z, u_prev=u_prev)
                estimate = np.asarray(timer.call("estimator", est, meas), dtype=float).ravel()
                u = _command(timer.call("controller", ctrl, x_ref, estimate, dt))
                f_cmd = f_bar + u
                u_prev = min(max(f_cmd, 0.0), f_max) - f_bar  # (4.45)
            else:  # the C limits the command (4.45) and keeps u_prev itself
                status, f_sent = timer.call("controller", flight_code.step, z)
                # the plant takes the command before the limit, as in the loop: the actuator
                # noise enters before the saturation (4.50)
                f_cmd = f_bar + flight_code.u if status == "ok" else f_sent
                estimate = flight_code.estimate
            f_out, x_next = timer.call("plant", plant, f_cmd, w[actuator], x, plant_p)
            ok = bool(np.all(np.isfinite(x_next))) and healthy(x_next, s_ref, limits)[0][0] > 0
            if ok:
                x, f_com = x_next, float(f_out[0])
            else:
                alive, f_com = False, np.nan
        if stride and (k + 1) % stride == 0:
            rows.append((x.copy(), estimate if alive else np.full(N_STATES, np.nan),
                         f_com, s_ref))  # fmt: skip
    if not stride:
        rows.append((x.copy(), np.full(N_STATES, np.nan), np.nan, s_ref))
        t = config.tick0 * dt + np.array([0.0, dt * n_ticks])
    else:
        t = config.tick0 * dt + dt * stride * np.arange(len(rows))
    return Trajectories(
        t=t,
        plant=np.array([r[0] for r in rows])[:, None, :],
        estimate=np.array([r[1] for r in rows])[:, None, :],
        f_com=np.array([r[2] for r in rows])[:, None],
        s_ref=np.array([r[3] for r in rows])[:, None, :],
        alive=np.array([alive]),
        tick=config.tick0 + n_ticks,
        block_times=timer.arrays(),
    )
