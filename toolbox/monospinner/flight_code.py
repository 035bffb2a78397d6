"""The Monospinner's flight code: its estimator and controller blocks as one step, and its C.

:class:`FlightCode` is what the flight computer runs in each control period, assembled from a
design: the estimator block (the Kalman filter (4.49), or the constant-gain extended filter),
the controller block (the LQR (4.44), optionally with its height integral, or any CasADi
controller block) and the thrust limit (4.45), composed by
:func:`omnispin.symbolic.monospinner_loop.flight_step` -- the same composition the toolbox's
closed loop flies. :meth:`FlightCode.write_c` writes it as C99 for a flight computer and
:meth:`FlightCode.compiled` loads that C for this host
(:mod:`omnispin.solvers.monospinner_flight_codegen`); ``omnispin monospinner codegen
--controller lqr`` does both from the command line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.monospinner_flight_codegen import CompiledFlightStep, write_sources
from omnispin.symbolic.block import CasadiBlock
from omnispin.symbolic.monospinner_loop import FlightStep, flight_step
from omnispin.toolbox.monospinner.blocks import (
    ConstantGainEKF,
    ControllerBlock,
    EstimatorBlock,
    KalmanFilter,
    LQRController,
)
from omnispin.toolbox.monospinner.control import ControllerDesign
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.params import ParameterError

__all__ = ["FLIGHT_ESTIMATORS", "FlightCode"]

#: Estimators :meth:`FlightCode.lqr` takes: the Kalman filter (4.49) and the constant-gain
#: extended Kalman filter.
FLIGHT_ESTIMATORS: tuple[str, ...] = ("kalman", "ekf")


@dataclass(frozen=True)
class FlightCode:
    """One control period of the flight computer, with the design's parameters.

    Attributes
    ----------
    step
        The composed step ``(z, state, params) -> (f_com, state_next, estimate, u)``.
    parameters
        Its parameter vector (layout ``step.params``).
    initial_state
        The state before the first measurement: the blocks' initial states, ``u_prev = 0``.
    estimator, controller
        The blocks the step composes.

    Examples
    --------
    The thesis's flight code, the LQR and the Kalman filter (4.49): one period from the hover
    state with a measured height 1 cm above the reference takes thrust off:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import MEASURED_STATES
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> code = FlightCode.lqr(design)
    >>> code.step.state
    Layout(estimator:12, u_prev:1, controller:1)
    >>> z = np.zeros(len(MEASURED_STATES))
    >>> z[MEASURED_STATES.index("s_z")] = 0.01
    >>> f_com, state, estimate, u = code(z)
    >>> bool(f_com < design.f_bar), bool(np.isclose(f_com, design.f_bar + u))
    (True, True)
    """

    step: FlightStep
    parameters: np.ndarray
    initial_state: np.ndarray
    estimator: CasadiBlock
    controller: CasadiBlock

    @classmethod
    def from_blocks(
        cls, design: ControllerDesign, estimator: EstimatorBlock, controller: ControllerBlock
    ) -> FlightCode:
        """The flight code of any estimator and controller block of the design.

        Parameters
        ----------
        design
            The controller design (``f_bar``, the thrust limit, ``dt``).
        estimator, controller
            The blocks (:class:`~omnispin.toolbox.monospinner.EstimatorBlock`,
            :class:`~omnispin.toolbox.monospinner.ControllerBlock`), whose CasADi Functions
            must expand to SX.
        """
        e, c = estimator.block, controller.block
        step = flight_step(e.function, c.function)
        parameters = step.params.pack(
            f_bar=design.f_bar, f_max=design.max_thrust, dt=design.dt, estimator=e.params,
            controller=c.params,
        )  # fmt: skip
        state = step.state.pack(estimator=e.state0, u_prev=0.0, controller=c.state0)
        return cls(step, parameters, state, e, c)

    @classmethod
    def lqr(
        cls,
        design: ControllerDesign,
        vehicle: MonospinnerParams | None = None,
        *,
        estimator: str = "kalman",
        integral_weight: float | None = None,
    ) -> FlightCode:
        """The LQR (4.44) with the Kalman filter (4.49) or the extended filter.

        Parameters
        ----------
        design
            The controller design.
        vehicle
            The vehicle of the design: the extended filter's model (needed for ``"ekf"``).
        estimator
            ``"kalman"`` (the thesis's) or ``"ekf"`` (:data:`FLIGHT_ESTIMATORS`).
        integral_weight
            Weight of the height integral (:meth:`LQRController.with_integral`); ``None``: the
            LQR alone.

        Raises
        ------
        ParameterError
            For an unknown estimator, ``"ekf"`` without the vehicle, or a weight that is not
            positive.
        """
        if estimator not in FLIGHT_ESTIMATORS:
            raise ParameterError("estimator", f"must be one of {FLIGHT_ESTIMATORS} "
                                 f"(got {estimator!r})")  # fmt: skip
        if estimator == "ekf":
            if vehicle is None:
                raise ParameterError("vehicle", "is needed for the extended Kalman filter")
            block: EstimatorBlock = ConstantGainEKF(design, vehicle)
        else:
            block = KalmanFilter(design)
        if integral_weight is None:
            controller = LQRController(design)
        elif not (np.isfinite(integral_weight) and integral_weight > 0.0):
            raise ParameterError("integral_weight", f"must be > 0 (got {integral_weight!r})")
        else:
            controller = LQRController.with_integral(design, integral_weight)
        return cls.from_blocks(design, block, controller)

    def __call__(
        self, z: ArrayLike, state: ArrayLike | None = None
    ) -> tuple[float, np.ndarray, np.ndarray, float]:
        """One period in CasADi: ``(f_com, state_next, estimate, u)`` after the measurement ``z``.

        ``state`` defaults to :attr:`initial_state`.
        """
        x = self.initial_state if state is None else np.asarray(state, dtype=float)
        f_com, x_next, estimate, u = self.step.function(z, x, self.parameters)
        return (float(f_com), np.asarray(x_next).ravel(), np.asarray(estimate).ravel(),
                float(u))  # fmt: skip

    def write_c(
        self, directory: str | Path, *, target: str = "host", example: ArrayLike | None = None
    ) -> list[Path]:
        """Write the C package into ``directory``; return the files.

        :func:`omnispin.solvers.monospinner_flight_codegen.write_sources` with this code's
        step, parameters and initial state.
        """
        return write_sources(self.step, self.parameters, directory, target=target,
                             example=example, initial_state=self.initial_state)  # fmt: skip

    def compiled(self) -> CompiledFlightStep:
        """The generated C compiled for this host and loaded (cached by content)."""
        return CompiledFlightStep(self.step, self.parameters, self.initial_state)
