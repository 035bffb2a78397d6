"""The Omav's flight code: its estimator, controller and allocator blocks as one step, and C.

:class:`OmavFlightCode` is what the Omav's flight computer runs in each control period,
assembled from a vehicle and the simulator's settings: the motion-capture and IMU estimator,
the geometric controller (5.4)-(5.7) and the pseudo-inverse allocation (5.8) with the servos'
rate limit, composed by :func:`omnispin.symbolic.omav_loop.flight_step` as the toolbox's
closed loop composes them. :meth:`OmavFlightCode.write_c` writes it as C99 for a flight
computer and :meth:`OmavFlightCode.compiled` loads that C for this host
(:mod:`omnispin.solvers.omav_flight_codegen`); ``omnispin omav codegen --flight`` does both from
the command line. The Monospinner's counterpart is
:class:`omnispin.toolbox.monospinner.FlightCode`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.allocation import idle_command
from omnispin.solvers.compensation import CompensatorSettings
from omnispin.solvers.omav_flight_codegen import CompiledOmavFlight, write_sources
from omnispin.symbolic.block import CasadiBlock
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel
from omnispin.symbolic.omav_loop import MEASUREMENT, RECORD, FlightStep, flight_step, loop_step
from omnispin.toolbox.omav.blocks import loop_blocks, resolve_blocks
from omnispin.toolbox.omav.control import ControllerGains, Estimate, GeometricController
from omnispin.toolbox.omav.observer import WrenchObserver
from omnispin.toolbox.omav.params import OmavParams
from omnispin.toolbox.omav.simulation import (
    SimulationConfig,
    initial_specific_force,
    initial_state,
)
from omnispin.toolbox.omav.trajectories import Trajectory

__all__ = ["FLIGHT_ROLES", "FlightRecording", "OmavFlightCode", "record_flight"]

#: The blocks of the flight code, in the order of its state and parameters.
FLIGHT_ROLES: tuple[str, ...] = ("estimator", "controller", "allocator")


@dataclass(frozen=True)
class OmavFlightCode:
    """One control period of the Omav's flight computer, with the vehicle's parameters.

    Attributes
    ----------
    step
        The composed step ``(measurement, reference, state, params) -> (u, status, W_des,
        state_next, estimate)``.
    parameters
        Its parameter vector (layout ``step.params``).
    initial_state
        The state before the first period: the blocks' initial states, idle thrust at zero
        tilt as the commands held.
    blocks
        The estimator, controller and allocator blocks the step composes, by role.

    Examples
    --------
    At rest at the reference, level, the flight code asks for the weight and sends the same
    thrust to every rotor:

    >>> import numpy as np
    >>> from omnispin.symbolic.omav_loop import MEASUREMENT, REFERENCE
    >>> omav = OmavParams.reference()
    >>> code = OmavFlightCode.geometric(omav)
    >>> m = MEASUREMENT.pack(gyro=np.zeros(3), accel=[0, 0, omav.gravity], mocap_p=np.zeros(3),
    ...                      mocap_R=np.eye(3).ravel(), mocap_new=1)
    >>> r = REFERENCE.pack(p=np.zeros(3), v=np.zeros(3), a=np.zeros(3), R=np.eye(3).ravel(),
    ...                    omega=np.zeros(3), omega_dot=np.zeros(3))
    >>> u, status, w_des, state = code(m, r)
    >>> status, round(float(w_des[2]), 3), bool(np.allclose(u[:12], u[0]))
    (0, 39.24, True)
    """

    step: FlightStep
    parameters: np.ndarray
    initial_state: np.ndarray
    blocks: dict[str, CasadiBlock]

    @classmethod
    def geometric(
        cls,
        params: OmavParams,
        *,
        config: SimulationConfig | None = None,
        gains: ControllerGains | None = None,
        initial: Estimate | None = None,
    ) -> OmavFlightCode:
        """The default blocks: the estimator, the geometric controller, the allocation.

        Parameters
        ----------
        params
            The vehicle.
        config
            The control period, the motion-capture rate, the estimator's filter gains and the
            tilt-rate limit (:class:`~omnispin.toolbox.omav.SimulationConfig`; its default).
        gains
            The controller's gains (the thesis's by default).
        initial
            The estimate the estimator starts from (default: at rest, level, at the origin).

        Raises
        ------
        ParameterError
            ``config.allocation`` is not ``"pinv"``.
        """
        config = SimulationConfig() if config is None else config
        if config.allocation != "pinv":
            raise ParameterError("config.allocation", "must be 'pinv' for the flight code (the "
                                 "allocation (5.8) it generates as C; got "
                                 f"{config.allocation!r})")  # fmt: skip
        initial = initial or Estimate(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
        timing = config.timing
        loop = resolve_blocks(
            params, initial, dt_control=config.dt_control,
            dt_mocap=timing.mocap_every * timing.dt, allocation="pinv",
            rate_limit=config.tilt_rate_limit, filter_alpha=config.filter_alpha,
            filter_beta=config.filter_beta, plant="nominal", plant_seed=0,
            controller=GeometricController(params, gains),
        ).casadi_blocks()  # fmt: skip
        return cls.from_blocks(params, *(loop[role] for role in FLIGHT_ROLES))

    @classmethod
    def from_blocks(
        cls,
        params: OmavParams,
        estimator: CasadiBlock,
        controller: CasadiBlock,
        allocator: CasadiBlock,
    ) -> OmavFlightCode:
        """The flight code of any estimator, controller and allocator block of the loop.

        Parameters
        ----------
        params
            The vehicle: the commands held before the first period are its idle thrust at zero
            tilt.
        estimator, controller, allocator
            CasADi blocks (:class:`~omnispin.symbolic.block.CasadiBlock`) with the signals of
            the Omav's loop (:mod:`omnispin.symbolic.omav_loop`) and SX Functions, e.g. those
            of :func:`~omnispin.toolbox.omav.blocks.resolve_blocks`'s ``casadi_blocks()``.

        Raises
        ------
        ValueError
            A block's Function is not an SX Function.

        Examples
        --------
        The geometric controller with a softer position loop, the other blocks the defaults:

        >>> from omnispin.toolbox.omav import ControllerGains, SimulationConfig, trajectory
        >>> omav = OmavParams.reference()
        >>> soft = GeometricController(omav, ControllerGains(position_frequency_rad_s=2.0))
        >>> blocks = loop_blocks(omav, trajectory("pitch"), SimulationConfig(), plant="nominal",
        ...                      controller=soft).casadi_blocks()
        >>> code = OmavFlightCode.from_blocks(omav, *(blocks[r] for r in FLIGHT_ROLES))
        >>> code.step.state
        Layout(estimator:15, controller:6, allocator:7, u:18)
        """
        blocks = {"estimator": estimator, "controller": controller, "allocator": allocator}
        step = flight_step(*(b.function for b in blocks.values()))
        parameters = step.params.pack({role: b.params for role, b in blocks.items()})
        state = step.state.pack({role: b.state0 for role, b in blocks.items()},
                                u=idle_command(params))  # fmt: skip
        return cls(step, parameters, state, blocks)

    def __call__(
        self, measurement: ArrayLike, reference: ArrayLike, state: ArrayLike | None = None
    ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
        """One period in CasADi: ``(u, allocation status, W_des, state_next)``.

        ``state`` defaults to :attr:`initial_state`.
        """
        x = self.initial_state if state is None else np.asarray(state, dtype=float)
        u, status, w_des, x_next, _ = (np.asarray(v).ravel() for v in
                                       self.step.function(measurement, reference, x,
                                                          self.parameters))  # fmt: skip
        return u, int(status[0]), w_des, x_next

    def write_c(
        self, directory: str | Path, *, target: str = "host",
        example: tuple[ArrayLike, ArrayLike] | None = None, gp: GPModel | None = None,
        gp_settings: CompensatorSettings | None = None, observer: WrenchObserver | None = None,
    ) -> list[Path]:  # fmt: skip
        """Write the C package into ``directory``; return the files.

        :func:`omnispin.solvers.omav_flight_codegen.write_sources` with this code's step,
        parameters and initial state; ``example`` the ``(measurements, references)`` its
        example program replays; ``gp`` a GP model whose compensation (5.15) goes beside it
        and into the example, between the two halves of each period; ``observer`` a wrench
        observer whose C goes beside it and into the example, between the halves before the
        compensation.
        """
        observed = None if observer is None else (observer.function, observer.parameters,
                                                  observer.model is not None)  # fmt: skip
        return write_sources(self.step, self.parameters, self.initial_state, directory,
                             target=target, example=example, gp=gp, gp_settings=gp_settings,
                             observer=observed)  # fmt: skip

    def compiled(self) -> CompiledOmavFlight:
        """The generated C compiled for this host and loaded (cached by content)."""
        return CompiledOmavFlight(self.step, self.parameters, self.initial_state)


@dataclass(frozen=True)
class FlightRecording:
    """What the flight computer was given and sent in a flight of the toolbox's closed loop.

    Attributes
    ----------
    measurements
        ``(K, 19)`` sensor data of each control period (layout
        :data:`~omnispin.symbolic.omav_loop.MEASUREMENT`).
    references
        ``(K, 24)`` reference samples (:data:`~omnispin.symbolic.omav_loop.REFERENCE`).
    u
        ``(K, 18)`` actuator commands the loop sent.
    wrench_des
        ``(K, 6)`` the controller's desired wrench ``W_des``.
    status
        ``(K,)`` the allocation's bits (:data:`~omnispin.symbolic.omav_loop.ALLOCATION_STATUS`).
    """

    measurements: np.ndarray
    references: np.ndarray
    u: np.ndarray
    wrench_des: np.ndarray
    status: np.ndarray


def record_flight(
    params: OmavParams,
    trajectory: Trajectory,
    steps: int,
    *,
    config: SimulationConfig | None = None,
    seed: int = 0,
    **blocks: Any,
) -> FlightRecording:
    """Fly the toolbox's closed loop and record the flight computer's inputs and outputs.

    The loop (:func:`~omnispin.symbolic.omav_loop.loop_step`) of the default blocks, or of the
    ``estimator``, ``controller`` or ``allocator`` given (CasADi blocks or the toolbox's blocks
    with a CasADi form, as for :func:`~omnispin.toolbox.omav.blocks.loop_blocks`), with the
    nominal plant along ``trajectory`` from its start, with the sensor noise of ``config``
    (standard normals drawn with ``seed``). The flight code of the same blocks
    (:meth:`OmavFlightCode.geometric` with the same ``config`` and the reference's initial pose
    as ``initial``, for the defaults), fed these measurements and references, sends these
    commands.

    Examples
    --------
    >>> from omnispin.toolbox.omav import trajectory
    >>> rec = record_flight(OmavParams.reference(), trajectory("figure8"), 50)
    >>> rec.measurements.shape, rec.references.shape, rec.u.shape
    ((50, 19), (50, 24), (50, 18))
    """
    config = SimulationConfig() if config is None else config
    blocks = loop_blocks(params, trajectory, config, plant="nominal", **blocks).casadi_blocks()
    step, loop, flight = loop_step({role: b.function for role, b in blocks.items()},
                                   trajectory.loop_function(), config.timing)  # fmt: skip
    start = trajectory.sample(0.0)
    x = loop.pack({role: b.state0 for role, b in blocks.items()}, x=initial_state(trajectory),
                  mocap_p=start.position, mocap_R=start.rotation.ravel(order="F"), mocap_new=1,
                  accel_true=initial_specific_force(trajectory, params))  # fmt: skip
    p = flight.pack({role: b.params for role, b in blocks.items()}, vehicle=params.vector(),
                    noise=config.noise_vector(), trajectory=trajectory.theta,
                    divergence_distance=np.inf, divergence_rate=np.inf)  # fmt: skip
    reference = trajectory.loop_function()
    normals = np.random.default_rng(seed).standard_normal((int(steps), step.numel_in(2)))
    rows: dict[str, list[np.ndarray]] = {"m": [], "r": [], "u": [], "w": [], "s": []}
    for k, w in enumerate(normals):
        s = loop.split(x)
        x, y, _ = (np.asarray(v).ravel() for v in step(x, p, w, k))
        record = RECORD.split(y)
        rows["m"].append(MEASUREMENT.pack(gyro=record["gyro"], accel=record["accel"],
                                          mocap_p=s["mocap_p"], mocap_R=s["mocap_R"],
                                          mocap_new=s["mocap_new"]))  # fmt: skip
        rows["r"].append(np.concatenate([np.asarray(v).ravel() for v in
                                         reference(k * config.dt_control, trajectory.theta)]))
        rows["u"].append(record["u"])
        rows["w"].append(record["W_des"])
        rows["s"].append(record["status"][0])
    return FlightRecording(np.array(rows["m"]), np.array(rows["r"]), np.array(rows["u"]),
                           np.array(rows["w"]), np.array(rows["s"], dtype=int))  # fmt: skip
