"""The compiled, batched Omav simulator: many flights of one CasADi loop in one call.

When every block of the loop has a CasADi form (the default blocks do: the geometric
controller, the pseudo-inverse allocation, the motion-capture/IMU estimator, the nominal and
the default mismatched plant; so do CasADi compensators and disturbances), the loop composes
into one step Function (:func:`omnispin.symbolic.omav_loop.loop_step`) that
:class:`omnispin.solvers.batch.BatchStep` compiles to lane-parallel C. Flights differ in their
numbers only: vehicles, plant draws, noise seeds, trajectory coefficients. Flight ``i`` with
noise seed ``s`` flies exactly as :func:`omnispin.toolbox.omav.simulate` with
``config.seed = s`` and the same blocks (same noise in, same states out).

Examples
--------
>>> from omnispin.toolbox.omav import DefaultMismatch, OmavParams, simulate_batch, trajectory
>>> omav = OmavParams.reference()
>>> log = simulate_batch(omav, trajectory("pitch"), seeds=[0, 1],
...                      plant=[DefaultMismatch(omav, seed=s) for s in (3, 4)], duration_s=0.2)
>>> log.state.shape, bool(log.alive.all())
((2, 50, 13), True)
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from omnispin.solvers.allocation import status_name
from omnispin.solvers.batch import BatchStep, flight_keys, normals
from omnispin.symbolic.omav_loop import RECORD, loop_step, mocap_sample
from omnispin.toolbox.loop import CasadiBlock
from omnispin.toolbox.omav.blocks import ROLES, loop_blocks
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import (
    SimulationConfig,
    SimulationLog,
    flown_vehicle,
    initial_specific_force,
    initial_state,
    simulate,
)
from omnispin.toolbox.omav.trajectories import Trajectory
from omnispin.toolbox.params import ParameterError

__all__ = ["BatchLog", "CompiledLoop", "fly", "simulate_batch"]


@dataclass(frozen=True)
class BatchLog:
    """Time series of B flights, sampled at the controller rate (flight axis first).

    Attributes
    ----------
    t
        Time [s], (N,).
    state
        Rigid-body state (p, v, q, omega) at t, (B, N, 13).
    position_ref
        ``p_des^E``, (B, N, 3).
    rotation_ref
        ``R_D``, (B, N, 3, 3).
    wrench_des
        ``W_des^B`` of the controller (5.4)-(5.7), (B, N, 6).
    wrench_cmd
        ``W_cmd^B`` after the compensator (5.15), (B, N, 6).
    u_cmd
        Actuator commands of the allocation (5.8), (B, N, 18).
    wrench_true
        The plant's wrench ``W^B`` (5.3) averaged over the control period, (B, N, 6).
    omega_meas
        Measured body rates, (B, N, 3).
    accel_meas
        Measured specific force (body), (B, N, 3).
    status_code
        Allocation status codes, (B, N) (:func:`omnispin.solvers.allocation.status_name`).
    alive
        Whether each flight stayed within the divergence limits, (B,).

    Examples
    --------
    Two flights of four samples at 250 Hz, built by hand; the second diverged after two
    samples (its later states are NaN). :meth:`flight` cuts each flight at its divergence
    and names the allocation status codes:

    >>> import numpy as np
    >>> B, N = 2, 4
    >>> state = np.zeros((B, N, 13))
    >>> state[:, :, 6] = 1.0  # the identity quaternion (w, x, y, z)
    >>> state[1, 2:] = np.nan
    >>> log = BatchLog(
    ...     t=0.004 * np.arange(N), state=state, position_ref=np.zeros((B, N, 3)),
    ...     rotation_ref=np.tile(np.eye(3), (B, N, 1, 1)), wrench_des=np.zeros((B, N, 6)),
    ...     wrench_cmd=np.zeros((B, N, 6)), u_cmd=np.zeros((B, N, 18)),
    ...     wrench_true=np.zeros((B, N, 6)), omega_meas=np.zeros((B, N, 3)),
    ...     accel_meas=np.zeros((B, N, 3)), status_code=np.array([[0, 0, 0, 0], [0, 1, 0, 0]]),
    ...     alive=np.array([True, False]))
    >>> first, second = log.flight(0), log.flight(1)
    >>> first.t.size, first.diverged, first.diverged_at
    (4, False, None)
    >>> second.t.size, second.diverged, second.diverged_at, second.status
    (2, True, 0.008, ('exact', 'saturated'))
    """

    t: np.ndarray
    state: np.ndarray
    position_ref: np.ndarray
    rotation_ref: np.ndarray
    wrench_des: np.ndarray
    wrench_cmd: np.ndarray
    u_cmd: np.ndarray
    wrench_true: np.ndarray
    omega_meas: np.ndarray
    accel_meas: np.ndarray
    status_code: np.ndarray
    alive: np.ndarray

    def flight(self, i: int) -> SimulationLog:
        """Flight ``i`` as a :class:`SimulationLog` (up to its divergence, if any)."""
        n = int(np.sum(np.all(np.isfinite(self.state[i]), axis=1)))
        codes = self.status_code[i, :n]
        return SimulationLog(
            t=self.t[:n],
            state=self.state[i, :n],
            position_ref=self.position_ref[i, :n],
            rotation_ref=self.rotation_ref[i, :n],
            estimate=np.full((n, 18), np.nan),
            wrench_des=self.wrench_des[i, :n],
            wrench_cmd=self.wrench_cmd[i, :n],
            u_cmd=self.u_cmd[i, :n],
            wrench_true=self.wrench_true[i, :n],
            status=tuple(status_name(int(c)) for c in codes),
            omega_meas=self.omega_meas[i, :n],
            accel_meas=self.accel_meas[i, :n],
            diverged=not bool(self.alive[i]),
            diverged_at=None if self.alive[i] else float(self.t[n]) if n < self.t.size else None,
        )


def _per_flight(value: Any, n: int, name: str) -> list[Any]:
    """``value`` repeated ``n`` times, or the sequence of ``n`` values it already is."""
    if isinstance(value, (list, tuple)):
        if len(value) == 1:
            return list(value) * n
        if len(value) != n:
            raise ValueError(f"{name} has {len(value)} entries for {n} flights")
        return list(value)
    return [value] * n


def _count(*values: Any) -> int:
    lengths = {len(v) for v in values if isinstance(v, (list, tuple)) and len(v) != 1}
    if len(lengths) > 1:
        raise ValueError(f"per-flight sequences of different lengths: {sorted(lengths)}")
    return lengths.pop() if lengths else 1


class CompiledLoop:
    """The Omav loop of B flights compiled into one batched step.

    The loop is that of :func:`~omnispin.toolbox.omav.simulate`: controller (5.4)-(5.7),
    compensator (5.15), allocation (5.8), true plant (5.3) and rigid body (5.1). Every
    argument may be one value for all flights or a list with one per flight; the blocks of
    one role must share one CasADi Function (their numbers may differ).

    Parameters
    ----------
    params, trajectory, plant, controller, compensator, allocator, estimator, disturbance
        As for :func:`omnispin.toolbox.omav.simulate` (per flight).
    config
        Shared settings; its ``seed`` is replaced by the per-flight ``seeds`` of :meth:`run`.
    n_flights
        The number of flights when no argument is a list (e.g. one vehicle, many seeds).

    Raises
    ------
    ValueError
        If a block has no CasADi form, the flights' blocks differ in structure, or their
        trajectories are not one family (one loop Function; only ``theta`` may differ).
    """

    def __init__(
        self,
        params: OmavParams | Sequence[OmavParams],
        trajectory: Trajectory | Sequence[Trajectory],
        *,
        plant: Any = "nominal",
        controller: Any = None,
        compensator: Any = None,
        allocator: Any = None,
        estimator: Any = None,
        disturbance: Any = None,
        config: SimulationConfig | None = None,
        n_flights: int | None = None,
        true_params: OmavParams | Sequence[OmavParams] | None = None,
    ) -> None:
        self.config = config = config or SimulationConfig()
        specs = dict(
            params=params, trajectory=trajectory, plant=plant, controller=controller,
            compensator=compensator, allocator=allocator, estimator=estimator,
            disturbance=disturbance, true_params=true_params,
        )  # fmt: skip
        if n_flights is not None and not (int(n_flights) == n_flights and n_flights >= 1):
            raise ParameterError("n_flights", f"must be an integer >= 1 (got {n_flights!r})")
        for key in ("params", "trajectory"):
            if isinstance(specs[key], (list, tuple)) and not specs[key]:
                raise ParameterError(key, "must not be empty (one per flight)")
        n = _count(*specs.values(), [None] * (n_flights or 1))
        self.n_flights = n
        per = {key: _per_flight(value, n, key) for key, value in specs.items()}
        self.trajectories: list[Trajectory] = per["trajectory"]
        #: the vehicles flown (their rigid bodies), ``true_params`` or ``params`` per flight
        self.vehicles: list[OmavParams] = [flown_vehicle(p, t) for p, t in zip(
            per["params"], per["true_params"], strict=True)]  # fmt: skip
        timing = config.timing
        blocks = []
        for i in range(n):
            resolved = loop_blocks(
                per["params"][i], self.trajectories[i], config,
                **{role: per[role][i] for role in ROLES}, true_params=per["true_params"][i],
            )  # fmt: skip
            blocks.append(resolved.casadi_blocks())
        self.blocks: list[dict[str, CasadiBlock]] = blocks
        functions = {role: blocks[0][role].function for role in ROLES}
        for role in ROLES:
            first = functions[role].serialize()
            for flight in blocks[1:]:
                f = flight[role].function
                if f is not functions[role] and f.serialize() != first:
                    raise ValueError(f"the flights' {role} blocks are different Functions")
        trajectory_function = self.trajectories[0].loop_function()
        first = trajectory_function.serialize()
        for trajectory in self.trajectories[1:]:
            f = trajectory.loop_function()
            if f is not trajectory_function and f.serialize() != first:
                raise ValueError(
                    "the flights' trajectories must be one family (the same loop Function, "
                    "its parameters theta per flight); fly other trajectories in another batch"
                )
        self.step, self.loop_layout, self.flight_layout = loop_step(
            functions, trajectory_function, timing
        )
        digest = hashlib.sha256(self.step.serialize().encode()).hexdigest()[:12]
        self.kernel = BatchStep(self.step, config.noise_groups(), f"omav_loop_{digest}")

    def flight_parameters(self) -> np.ndarray:
        """The flights' parameter vectors (B, NP) in the layout ``flight_layout``."""
        config = self.config
        rows = []
        for i in range(self.n_flights):
            values = {role: self.blocks[i][role].params for role in ROLES}
            rows.append(
                self.flight_layout.pack(
                    values,
                    vehicle=self.vehicles[i].vector(),
                    noise=config.noise_vector(),
                    trajectory=self.trajectories[i].theta,
                    divergence_distance=config.divergence_distance_m,
                    divergence_rate=config.divergence_rate_rad_s,
                )
            )
        return np.array(rows)

    def initial_states(self, keys: np.ndarray) -> np.ndarray:
        """The flights' loop states (B, NX) at ``t = 0``, with their first mocap samples."""
        config = self.config
        _, mocap_group = config.noise_groups()
        std = np.array([config.position_noise_m, config.attitude_noise_rad])
        rows = []
        for i in range(self.n_flights):
            x0 = initial_state(self.trajectories[i])
            p_m, r_m = mocap_sample()(x0, normals(keys[i : i + 1], mocap_group, 0)[:, 0], std)
            values = {role: self.blocks[i][role].state0 for role in ROLES}
            rows.append(
                self.loop_layout.pack(
                    values, x=x0, mocap_p=np.asarray(p_m), mocap_R=np.asarray(r_m), mocap_new=1,
                    accel_true=initial_specific_force(self.trajectories[i], self.vehicles[i]),
                )  # fmt: skip
            )
        return np.array(rows)

    def compile(self) -> None:
        """Compile the kernel now (it is otherwise compiled on the first run)."""
        self.kernel.compile()

    def run(
        self,
        seeds: Sequence[int] | int = 0,
        *,
        duration_s: float | None = None,
        backend: str = "c",
    ) -> BatchLog:
        """Fly the B flights with noise seeds ``seeds`` (one per flight, or one for all).

        Parameters
        ----------
        seeds
            Noise seeds; flight ``i`` with seed ``s`` draws the noise of ``simulate`` with
            ``config.seed = s``.
        duration_s
            Simulated time [s]; the first trajectory's duration by default.
        backend
            ``"c"`` (the compiled kernel) or ``"casadi"`` (CasADi's virtual machine).
        """
        seeds = _per_flight(list(np.atleast_1d(seeds)), self.n_flights, "seeds")
        for seed in seeds:  # NumPy's seeds, passed as 64-bit integers (as SimulationConfig)
            if isinstance(seed, bool) or int(seed) != seed or not 0 <= seed < 2**63:
                raise ParameterError("seeds", f"must be integers in [0, 2**63) (got {seed})")
        keys = np.concatenate([flight_keys(int(s), np.array([0])) for s in seeds])
        duration = self.trajectories[0].duration_s if duration_s is None else float(duration_s)
        n_control = self.config.control_steps(duration)
        result = self.kernel.run(
            self.initial_states(keys), self.flight_parameters(), keys, n_control,
            record_state=False, backend=backend,
        )  # fmt: skip
        y = np.transpose(result.records, (1, 0, 2))  # (B, N, NY)
        parts = RECORD.split(y)
        b, n = y.shape[0], y.shape[1]
        return BatchLog(
            t=np.arange(n) * self.config.dt_control,
            state=parts["x"],
            position_ref=parts["p_ref"],
            rotation_ref=parts["R_ref"].reshape(b, n, 3, 3, order="F"),
            wrench_des=parts["W_des"],
            wrench_cmd=parts["W_cmd"],
            u_cmd=parts["u"],
            wrench_true=parts["W_true"],
            omega_meas=parts["gyro"],
            accel_meas=parts["accel"],
            status_code=np.where(np.isfinite(parts["status"][..., 0]), parts["status"][..., 0],
                                 -1).astype(int),  # fmt: skip
            alive=result.alive,
        )


def simulate_batch(
    params: OmavParams | Sequence[OmavParams],
    trajectory: Trajectory | Sequence[Trajectory],
    *,
    seeds: Sequence[int] | int = 0,
    plant: Any = "nominal",
    controller: Any = None,
    compensator: Any = None,
    allocator: Any = None,
    estimator: Any = None,
    disturbance: Any = None,
    config: SimulationConfig | None = None,
    duration_s: float | None = None,
    backend: str = "c",
    true_params: OmavParams | Sequence[OmavParams] | None = None,
) -> BatchLog:
    """Fly B flights of the compiled loop (see :class:`CompiledLoop`) in one call.

    Every argument but ``config``, ``duration_s`` and ``backend`` may be one value for all
    flights or a list with one per flight; B is the length of the lists. Flight ``i`` flies
    as :func:`~omnispin.toolbox.omav.simulate` with ``config.seed = seeds[i]`` would: the
    loop (5.1)-(5.8), the compensator (5.15) and the true plant (5.3).

    Parameters
    ----------
    params, trajectory, plant, controller, compensator, allocator, estimator, disturbance
        As for :func:`~omnispin.toolbox.omav.simulate`, one for all flights or one per
        flight; every block must have a CasADi form.
    true_params
        As for :func:`~omnispin.toolbox.omav.simulate` (the vehicle flown), one or one per
        flight.
    seeds
        Noise seeds, one per flight (or one for all).
    config
        Shared settings (its ``seed`` is replaced by ``seeds``).
    duration_s
        Simulated time [s]; the first trajectory's duration by default.
    backend
        ``"c"`` (the compiled kernel) or ``"casadi"`` (CasADi's virtual machine).

    Returns
    -------
    BatchLog
        The B flights at the controller rate (flight axis first).

    Raises
    ------
    ParameterError
        If ``duration_s`` is shorter than one control period (``duration_s``).
    ValueError
        If a block has no CasADi form, the flights' blocks differ in structure, their
        trajectories are not one family (one loop Function, ``theta`` per flight), or the
        per-flight lists differ in length.

    Examples
    --------
    Four draws of the default mismatch (5.3) with four noise seeds; flight 2 is the flight
    the Python loop flies with that draw and seed:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import DefaultMismatch, OmavParams, simulate, trajectory
    >>> omav, pitch = OmavParams.reference(), trajectory("pitch")
    >>> plants = [DefaultMismatch(omav, seed=s) for s in range(4)]
    >>> batch = simulate_batch(omav, pitch, seeds=[0, 1, 2, 3], plant=plants, duration_s=0.2)
    >>> batch.state.shape, bool(batch.alive.all())
    ((4, 50, 13), True)
    >>> one = simulate(omav, pitch, plant=DefaultMismatch(omav, seed=2),
    ...                config=SimulationConfig(seed=2), duration_s=0.2)
    >>> bool(np.allclose(batch.state[2], one.state, rtol=0, atol=1e-9))
    True
    """
    seeds = list(np.atleast_1d(seeds))
    loop = CompiledLoop(
        params, trajectory, plant=plant, controller=controller, compensator=compensator,
        allocator=allocator, estimator=estimator, disturbance=disturbance, config=config,
        n_flights=len(seeds) if len(seeds) > 1 else None, true_params=true_params,
    )  # fmt: skip
    return loop.run(seeds, duration_s=duration_s, backend=backend)


def fly(
    params: OmavParams,
    trajectory: Trajectory,
    *,
    seeds: Sequence[int],
    plant: Any = "nominal",
    controller: Any = None,
    compensator: Any = None,
    allocator: Any = None,
    estimator: Any = None,
    disturbance: Any = None,
    config: SimulationConfig | None = None,
    duration_s: float | None = None,
    true_params: OmavParams | None = None,
) -> list[SimulationLog]:
    """Flights of one loop with several noise seeds, as :class:`SimulationLog` each.

    In one compiled batch when every block has a CasADi form; otherwise one after the other
    in the Python loop (:func:`omnispin.toolbox.omav.simulate`). The two give the same flights
    (to 1e-9), so callers need not know which ran.

    Parameters
    ----------
    params, trajectory, plant, controller, compensator, allocator, estimator, disturbance
        As for :func:`~omnispin.toolbox.omav.simulate` (the loop (5.1)-(5.8)).
    true_params
        The vehicle flown, as for :func:`~omnispin.toolbox.omav.simulate`.
    seeds
        Noise seeds, one per flight.
    config
        Shared settings (its ``seed`` is replaced by each of ``seeds``).
    duration_s
        Simulated time [s]; the trajectory's duration by default.

    Returns
    -------
    list of SimulationLog
        One flight per seed, in order (``estimate`` is NaN for the compiled ones).

    Examples
    --------
    A Python compensator has no CasADi form, so these flights run in the Python loop:

    >>> import numpy as np
    >>> from omnispin.toolbox.omav import OmavParams, trajectory
    >>> offset = np.array([0, 0, 0, 0.0, 0.0, 0.1])
    >>> logs = fly(OmavParams.reference(), trajectory("pitch"), seeds=[0, 1],
    ...            compensator=lambda w: w + offset, duration_s=0.1)
    >>> len(logs), bool(np.allclose(logs[1].wrench_cmd - logs[1].wrench_des, offset))
    (2, True)
    """
    config = config or SimulationConfig()
    blocks = dict(
        plant=plant, controller=controller, compensator=compensator, allocator=allocator,
        estimator=estimator, disturbance=disturbance,
    )  # fmt: skip
    try:
        loop_blocks(params, trajectory, config, **blocks).casadi_blocks()
    except ValueError:
        return [
            simulate(params, trajectory, config=config.replace(seed=int(s)),
                     duration_s=duration_s, true_params=true_params, **blocks)  # fmt: skip
            for s in seeds
        ]
    log = simulate_batch(params, trajectory, seeds=list(seeds), config=config,
                         duration_s=duration_s, true_params=true_params, **blocks)  # fmt: skip
    return [log.flight(i) for i in range(len(seeds))]
