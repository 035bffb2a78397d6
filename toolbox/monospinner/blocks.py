"""The blocks of the Monospinner's closed loop: estimator, controller and their parameters.

The loop of one control step (``docs/monospinner-simulation.md`` has the whole picture)::

    z         = measurement(plant state, s_ref, noise)            (4.47)-(4.48)
    estimate  = estimator(measurement = (z, u_prev))               x_hat, order (4.58)
    u         = controller(reference, estimate, dt)                thrust command deviation
    u_prev    = clip(f_bar + u, 0, f_max) - f_bar                  the command sent (4.45)
    plant     : f_com = clip(f_bar + u + w_act, 0, f_max), one RK4 step of (4.1)-(4.8), (4.42)

* ``measurement`` is a vector laid out as
  :data:`omnispin.symbolic.monospinner_loop.MEASUREMENT_BLOCKS`: the nine measured deviations
  ``z`` (position, roll, pitch, gyro, motor force) and the command deviation ``u_prev`` the
  controller sent at the step before (the estimator cannot know the actuator noise);
* ``estimate`` and ``reference`` are deviations from the hover equilibrium (4.27) in the
  state order (4.58), :data:`omnispin.symbolic.monospinner.REDUCED_STATES`; the reference is
  zero for hover at the reference position ``s_ref`` (which enters through the measurement
  ``s^C = R^CE (s^E - s_ref)``);
* ``u`` is the thrust command deviation ``f_com - f_bar`` (4.45), a float.

Any estimator or controller that follows these signatures plugs into
:func:`omnispin.toolbox.monospinner.simulate` (the Python loop); an object with ``reset()`` is
reset when a flight starts, and an estimator with ``move_reference(offset)`` is told the known
jump ``offset`` of the C-frame position ``s^C`` when the reference position steps. The
defaults -- :class:`KalmanFilter` (4.49) and :class:`LQRController` (4.44) -- are CasADi
blocks (:class:`omnispin.toolbox.loop.CasadiBlock`), so the same Functions also compile into
the batched step (:func:`omnispin.toolbox.monospinner.simulate_batch`); any other
:class:`EstimatorBlock` or :class:`ControllerBlock` whose Function expands to SX does too.

Examples
--------
>>> import numpy as np
>>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
>>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
>>> design = design_controller(MonospinnerParams.reference())
>>> lqr = LQRController(design)
>>> estimate = np.zeros(12)
>>> estimate[REDUCED_LAYOUT.index("s_z")] = 0.1  # 10 cm above the reference
>>> u = lqr(np.zeros(12), estimate, design.dt)
>>> bool(u < 0.0)  # less thrust
True
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omnispin.solvers.codegen import generate_c
from omnispin.symbolic.layout import Layout
from omnispin.symbolic.monospinner import (
    C_FRAME_BLOCKS,
    REDUCED_BLOCKS,
    YAW_INDEX,
    linearization,
)
from omnispin.symbolic.monospinner_loop import (
    CONTROLLER_PARAMETERS,
    EKF_PARAMETERS,
    ESTIMATOR_PARAMETERS,
    MEASURED_STATES,
    MEASUREMENT_BLOCKS,
    PLANT_PARAMETERS,
    SENSOR_NOISE_STD,
    SENSOR_PARAMETERS,
    c_frame_state,
    extended_kalman_filter,
    kalman_filter,
    lqr_control,
)
from omnispin.toolbox.loop import BlockRunner, CasadiBlock
from omnispin.toolbox.monospinner.control import (
    STATE_NAMES,
    ControllerDesign,
    integral_gains,
)
from omnispin.toolbox.monospinner.noise import MOCAP_MODES
from omnispin.toolbox.monospinner.params import MonospinnerParams

__all__ = [
    "ConstantGainEKF",
    "ControllerBlock",
    "EstimatorBlock",
    "KalmanFilter",
    "LQRController",
    "controller_parameters",
    "ekf_parameters",
    "kalman_parameters",
    "plant_parameters",
    "reference_offset",
    "sensor_parameters",
]

#: The estimate's position entries, moved when the reference position steps.
_POSITION = REDUCED_BLOCKS["s"]


class EstimatorBlock:
    """A CasADi estimator block called as ``estimator(measurement) -> estimate``.

    Parameters
    ----------
    block
        ``(measurement, state, params) -> (estimate, state_next)``; the measurement is laid
        out as :data:`~omnispin.symbolic.monospinner_loop.MEASUREMENT_BLOCKS`, the estimate in
        the order (4.58). The first three entries of the state are the C-frame position
        estimate, which :meth:`move_reference` moves.

    Examples
    --------
    A user's estimator: a low-pass filter of the measured position (gain 0.5 per step), its
    state the estimate itself. Its height estimate approaches a measured 0.1 m as
    ``0.1 (1 - 0.5^k)``; when the reference steps 0.1 m up, the C-frame position jumps down by
    as much; a block without ``u_prev`` in its measurement is refused:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import MEASUREMENT_BLOCKS
    >>> from omnispin.toolbox.loop import CasadiBlock
    >>> z = ca.SX.sym("measurement", MEASUREMENT_BLOCKS.size)  # (z, u_prev)
    >>> x, alpha = ca.SX.sym("state", 12), ca.SX.sym("params")
    >>> x_next = ca.vertcat(x[:3] + alpha * (z[:3] - x[:3]), x[3:])
    >>> f = ca.Function("position_filter", [z, x, alpha], [x_next, x_next])
    >>> estimator = EstimatorBlock(CasadiBlock(f, params=[0.5]))
    >>> measurement = np.zeros(MEASUREMENT_BLOCKS.size)
    >>> measurement[2] = 0.1  # s_z
    >>> [round(float(estimator(measurement)[2]), 4) for _ in range(3)]
    [0.05, 0.075, 0.0875]
    >>> estimator.move_reference([0.0, 0.0, -0.1])
    >>> estimator.state[:3].round(4).tolist()
    [0.0, 0.0, -0.0125]
    >>> estimator.reset()
    >>> estimator.state[:3].tolist()
    [0.0, 0.0, 0.0]
    >>> z9 = ca.SX.sym("z", 9)
    >>> EstimatorBlock(CasadiBlock(ca.Function("no_u_prev", [z9, x, alpha], [x, x])))
    Traceback (most recent call last):
    ...
    ValueError: estimator block 'no_u_prev' must be (measurement[10], state, params) -> ...
    """

    def __init__(self, block: CasadiBlock) -> None:
        f = block.function
        if f.n_in() != 3 or f.numel_in(0) != MEASUREMENT_BLOCKS.size:
            raise ValueError(
                f"estimator block {f.name()!r} must be (measurement[{MEASUREMENT_BLOCKS.size}]"
                ", state, params) -> (estimate, state_next)"
            )
        self.block = block
        self._runner = BlockRunner(block)

    @property
    def state(self) -> np.ndarray:
        """The block's current state."""
        return self._runner.state

    def casadi_block(self, dt: float | None = None) -> CasadiBlock:
        """The CasADi block, for the compiled batch (``dt`` is not needed)."""
        return self.block

    def __call__(self, measurement: np.ndarray) -> np.ndarray:
        """The estimate (12, order (4.58)) after ``measurement``."""
        return self._runner(measurement)[0]

    def reset(self) -> None:
        """Restore the initial state."""
        self._runner.reset()

    def move_reference(self, offset: np.ndarray) -> None:
        """The reference position stepped: the C-frame position jumps by ``offset``."""
        self._runner.state[_POSITION] += np.asarray(offset, dtype=float)

    def export_c(self, directory: str | Path) -> list[Path]:
        """Write the estimator as C for a flight computer: ``NAME.c``, ``.h``, ``NAME_params.h``.

        CasADi's generated code of the block's Function (no CasADi runtime, no dynamic memory;
        CasADi's calling convention ``NAME(arg, res, iw, w, mem)`` with ``arg = {measurement,
        state, params}``, ``res = {estimate, state_next}``) and the block's parameter vector as
        ``static const double NAME_params[]`` (:func:`omnispin.solvers.codegen.generate_c`). A
        pragma at the top of ``NAME.c`` silences ``-Wunused-parameter`` (the generic signature
        leaves some work arguments unused), so it builds with ``-Wall -Wextra -Werror``.
        """
        layout = self._parameter_layout()
        names = () if layout is None else tuple(
            name if layout.width(name) == 1 else f"{name}[{i}]"
            for name in layout.names for i in range(layout.width(name)))  # fmt: skip
        return generate_c(self.block.function, directory, self.block.params, names)

    def _parameter_layout(self) -> Layout | None:
        """Names of the parameter vector, if known (else ``p[i]`` in the header)."""
        return None


class ControllerBlock:
    """A CasADi controller block called as ``controller(reference, estimate, dt) -> u``.

    Parameters
    ----------
    block
        ``(reference, estimate, dt, state, params) -> (u, state_next)``; reference and
        estimate in the order (4.58), ``u`` the thrust command deviation (4.45).

    Examples
    --------
    A user's controller without state: a proportional law on the height error of gain 2 N/m,
    so 10 cm above the reference it takes 0.2 N of thrust off; a block with two outputs ``u``
    is refused:

    >>> import casadi as ca
    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner import REDUCED_LAYOUT
    >>> from omnispin.toolbox.loop import CasadiBlock
    >>> reference, estimate = ca.SX.sym("reference", 12), ca.SX.sym("estimate", 12)
    >>> dt, state, gain = ca.SX.sym("dt"), ca.SX.sym("state", 0), ca.SX.sym("params")
    >>> z = REDUCED_LAYOUT.index("s_z")
    >>> u = -gain * (estimate[z] - reference[z])
    >>> f = ca.Function("height_p", [reference, estimate, dt, state, gain], [u, state])
    >>> controller = ControllerBlock(CasadiBlock(f, params=[2.0]))
    >>> above = np.zeros(12)
    >>> above[z] = 0.1
    >>> controller(np.zeros(12), above, 0.001)
    -0.2
    >>> f2 = ca.Function("two", [reference, estimate, dt, state, gain], [ca.vertcat(u, u), state])
    >>> ControllerBlock(CasadiBlock(f2, params=[2.0]))
    Traceback (most recent call last):
    ...
    ValueError: controller block 'two' must be (reference, estimate, dt, state, params) -> ...
    """

    def __init__(self, block: CasadiBlock) -> None:
        f = block.function
        if f.n_in() != 5 or f.numel_out(0) != 1:
            raise ValueError(
                f"controller block {f.name()!r} must be (reference, estimate, dt, state, "
                "params) -> (u, state_next)"
            )
        self.block = block
        self._runner = BlockRunner(block)

    @property
    def state(self) -> np.ndarray:
        """The block's current state."""
        return self._runner.state

    def casadi_block(self, dt: float | None = None) -> CasadiBlock:
        """The CasADi block, for the compiled batch (``dt`` is an input of the block)."""
        return self.block

    def __call__(self, reference: np.ndarray, estimate: np.ndarray, dt: float) -> float:
        """The thrust command deviation ``f_com - f_bar`` [N] for one control period."""
        return float(self._runner(reference, estimate, dt)[0][0])

    def reset(self) -> None:
        """Restore the initial state."""
        self._runner.reset()


def kalman_parameters(design: ControllerDesign) -> np.ndarray:
    """Parameters of the filter (4.49): ``M``, ``N``, ``K_f`` (:data:`ESTIMATOR_PARAMETERS`).

    Examples
    --------
    With them, one step of the filter block is (4.49): the prediction ``A_d x_hat + B_d u``
    corrected by ``K_f`` with the measurement's innovation:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import kalman_filter
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> params = kalman_parameters(design)
    >>> params.shape  # M (12 x 12), N (12), K_f (12 x 9)
    (264,)
    >>> rng = np.random.default_rng(0)
    >>> x_hat, z, u = 0.01 * rng.standard_normal(12), 0.01 * rng.standard_normal(9), 0.05
    >>> estimate = kalman_filter()(np.append(z, u), x_hat, params)[0].full().ravel()
    >>> prediction = design.A_d @ x_hat + design.B_d.ravel() * u
    >>> expected = prediction + design.K_f @ (z - design.C_d @ prediction)
    >>> bool(np.allclose(estimate, expected))
    True
    """
    I_KC = np.eye(len(STATE_NAMES)) - design.K_f @ design.C_d
    return ESTIMATOR_PARAMETERS.pack(
        M=(I_KC @ design.A_d).ravel(order="F"),
        N=(I_KC @ design.B_d).ravel(),
        K_f=design.K_f.ravel(order="F"),
    )


class KalmanFilter(EstimatorBlock):
    """The steady-state Kalman filter (4.49) of a design.

    Parameters
    ----------
    design
        The controller design (``A_d``, ``B_d``, ``C_d``, ``K_f``).
    x_hat0
        Initial estimate (12, order (4.58)); zero (the equilibrium) by default.

    Examples
    --------
    From the equilibrium, the first estimate is the correction ``K_f z`` of (4.49); a
    height measurement held at 1 cm (nothing else moving) becomes the estimate:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import MEASUREMENT_BLOCKS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.control import STATE_NAMES
    >>> design = design_controller(MonospinnerParams.reference())
    >>> kf = KalmanFilter(design)
    >>> measurement = np.zeros(MEASUREMENT_BLOCKS.size)  # (z, u_prev)
    >>> measurement[STATE_NAMES.index("s_z")] = 0.01
    >>> bool(np.allclose(kf(measurement), design.K_f @ measurement[:9]))
    True
    >>> estimate = [kf(measurement) for _ in range(5000)][-1]  # 5 s at 1 kHz
    >>> bool(np.allclose(estimate, 0.01 * np.eye(12)[STATE_NAMES.index("s_z")], atol=1e-6))
    True
    >>> kf.reset()
    >>> bool((kf.state == 0).all())
    True
    """

    def __init__(self, design: ControllerDesign, x_hat0: np.ndarray | None = None) -> None:
        super().__init__(
            CasadiBlock(kalman_filter(), state0=x_hat0, params=kalman_parameters(design),
                        name="kalman_filter")  # fmt: skip
        )

    def _parameter_layout(self) -> Layout:
        return ESTIMATOR_PARAMETERS


def ekf_parameters(design: ControllerDesign, vehicle: MonospinnerParams) -> np.ndarray:
    """Parameters of the extended filter: ``vehicle``, its hover body rates, ``K_f``, ``dt``.

    ``vehicle`` must be the one ``design`` was designed for (its hover solution fixes the
    C-frame the estimate lives in); the body rates are ``R^BC (0, 0, |omega_bar|)``.

    Examples
    --------
    The body rates are the vehicle's hover solution (4.11)-(4.12):

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import EKF_PARAMETERS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> params = EKF_PARAMETERS.split(ekf_parameters(design, vehicle))
    >>> bool(np.allclose(params["omega_bar_B"], analyze(vehicle).hover.omega_body))
    True
    >>> bool(np.array_equal(params["vehicle"], vehicle.vector())), params["dt"].tolist()
    (True, [0.001])
    """
    lin = design.lin
    return EKF_PARAMETERS.pack(
        vehicle=vehicle.vector(),
        omega_bar_B=lin.R_CB.T @ np.array([0.0, 0.0, lin.omega_bar]),
        K_f=design.K_f.ravel(order="F"),
        dt=design.dt,
    )


class ConstantGainEKF(EstimatorBlock):
    """The filter (4.49) with the nonlinear prediction of the reduced model, a constant gain.

    :func:`~omnispin.symbolic.monospinner_loop.extended_kalman_filter`: one RK4 step of the
    nonlinear C/L-frame model with the motor (:func:`~omnispin.symbolic.monospinner.
    reduced_dynamics`) predicts, and the steady-state gain ``K_f`` of the design corrects.
    Near hover it estimates what :class:`KalmanFilter` does; on a throw that spins the
    vehicle away from its hover rates it keeps the velocity estimate consistent, which a
    model predictive controller, planning from the whole estimate, needs
    (``docs/monospinner-simulation.md``, "Constrained MPC").

    Parameters
    ----------
    design
        The controller design (``K_f``, ``dt``, the hover solution).
    vehicle
        The vehicle the design is for: the filter's model.
    x_hat0
        Initial estimate (12, order (4.58)); zero (the equilibrium) by default.

    Raises
    ------
    ValueError
        If ``design`` is not a design of ``vehicle`` (its hover thrust differs).

    Examples
    --------
    Near hover it agrees with the linear filter :class:`KalmanFilter`; it refuses a design
    of another vehicle:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> ekf, kf = ConstantGainEKF(design, vehicle), KalmanFilter(design)
    >>> rng = np.random.default_rng(0)
    >>> for _ in range(20):
    ...     measurement = np.append(1e-3 * rng.standard_normal(9), 0.0)
    ...     a, b = ekf(measurement), kf(measurement)
    >>> bool(np.allclose(a, b, atol=1e-6)), bool(np.abs(b).max() > 1e-3)
    (True, True)
    >>> ConstantGainEKF(design, vehicle.replace(mass=0.25))
    Traceback (most recent call last):
    ...
    ValueError: the design is not one of 'monospinner-reference': hover thrust 2.54704 N, ...
    """

    def __init__(
        self,
        design: ControllerDesign,
        vehicle: MonospinnerParams,
        x_hat0: np.ndarray | None = None,
    ) -> None:
        params = ekf_parameters(design, vehicle)
        check = linearization(vehicle.drag_law)(
            p=vehicle.vector(), omega_bar_B=EKF_PARAMETERS.split(params)["omega_bar_B"]
        )
        if not np.isclose(float(check["f_bar"]), design.f_bar, rtol=1e-9):
            raise ValueError(f"the design is not one of {vehicle.name!r}: hover thrust "
                             f"{float(check['f_bar']):.6g} N, the design's {design.f_bar:.6g} N")
        super().__init__(
            CasadiBlock(extended_kalman_filter(vehicle.drag_law), state0=x_hat0, params=params,
                        name="extended_kalman_filter")  # fmt: skip
        )

    def _parameter_layout(self) -> Layout:
        return EKF_PARAMETERS


def controller_parameters(
    design: ControllerDesign, gain: np.ndarray | None = None, integral_gain: float = 0.0
) -> np.ndarray:
    """Parameters of the LQR block: ``K`` (default ``design.K_d``) and ``k_i``.

    Examples
    --------
    The design's gain and no integral by default; the gains of :func:`integral_gains`
    otherwise:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import CONTROLLER_PARAMETERS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> design = design_controller(MonospinnerParams.reference())
    >>> params = CONTROLLER_PARAMETERS.split(controller_parameters(design))
    >>> bool(np.array_equal(params["K"], design.K_d.ravel())), params["k_i"].tolist()
    (True, [0.0])
    >>> gain, k_i = integral_gains(design)
    >>> params = CONTROLLER_PARAMETERS.split(controller_parameters(design, gain, k_i))
    >>> bool(np.array_equal(params["K"], gain)), bool(params["k_i"][0] == k_i)
    (True, True)
    """
    K = design.K_d if gain is None else gain
    return CONTROLLER_PARAMETERS.pack(K=np.asarray(K, dtype=float).ravel(), k_i=integral_gain)


class LQRController(ControllerBlock):
    """The discrete LQR (4.44), ``u = -K_d (x_hat - x_ref)``, optionally with a height integral.

    Parameters
    ----------
    design
        The controller design.
    gain
        State-feedback gain (12); ``design.K_d`` by default.
    integral_gain
        Gain ``k_i`` of the integral of the C-frame height error (0: pure LQR);
        ``u = -K e - k_i xi`` with ``xi`` clipped against wind-up
        (:func:`omnispin.symbolic.monospinner_loop.lqr_control`).

    Examples
    --------
    The command is ``-K_d (x_hat - x_ref)``; with the integral, the first command (``xi = 0``)
    is ``-gain e`` of :func:`integral_gains`, and ``xi`` integrates the height error:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.control import STATE_NAMES, integral_gains
    >>> design = design_controller(MonospinnerParams.reference())
    >>> rng = np.random.default_rng(0)
    >>> estimate, reference = 0.01 * rng.standard_normal((2, 12))
    >>> u = LQRController(design)(reference, estimate, design.dt)
    >>> bool(np.isclose(u, -(design.K_d @ (estimate - reference)).item()))
    True
    >>> above = 0.01 * np.eye(12)[STATE_NAMES.index("s_z")]  # 1 cm above the reference
    >>> lqr_i = LQRController.with_integral(design)
    >>> u_i = lqr_i(np.zeros(12), above, design.dt)
    >>> gain, k_i = integral_gains(design)
    >>> bool(np.isclose(u_i, -gain @ above))
    True
    >>> bool(u_i < 0), bool(np.allclose(lqr_i.state, design.dt * 0.01))
    (True, True)
    """

    def __init__(
        self,
        design: ControllerDesign,
        gain: np.ndarray | None = None,
        integral_gain: float = 0.0,
    ) -> None:
        super().__init__(
            CasadiBlock(lqr_control(), params=controller_parameters(design, gain, integral_gain),
                        name="lqr")  # fmt: skip
        )

    @classmethod
    def with_integral(cls, design: ControllerDesign, weight: float = 1.0) -> LQRController:
        """The LQR with a height integral of weight ``weight`` (:func:`integral_gains`)."""
        gain, k_i = integral_gains(design, weight)
        return cls(design, gain, k_i)


def sensor_parameters(
    design: ControllerDesign, noise: bool = True, mocap: str = "hold"
) -> np.ndarray:
    """Parameters of the measurement (4.47)-(4.48) (:data:`SENSOR_PARAMETERS`).

    The motion-capture standard deviations are inflated by ``sqrt(rate_ratio)`` for
    ``mocap="white"`` (:mod:`omnispin.toolbox.monospinner.noise`); ``noise=False`` zeroes
    them all.

    Examples
    --------
    Measured at the hover equilibrium (4.27) without noise, the deviations ``z`` are zero;
    a unit normal on every channel gives the standard deviations per sample:

    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import (SENSOR_NOISE, SENSOR_PARAMETERS,
    ...                                                 measurement)
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.frames import hover_state
    >>> design = design_controller(MonospinnerParams.reference())
    >>> params, x = sensor_parameters(design), hover_state(design)
    >>> z = measurement()(x, np.zeros(3), np.zeros(SENSOR_NOISE.size), params).full().ravel()
    >>> bool(np.allclose(z, 0.0, atol=1e-12))
    True
    >>> z = measurement()(x, np.zeros(3), np.ones(SENSOR_NOISE.size), params).full().ravel()
    >>> z.round(6).tolist()  # s (3), phi, theta, p, q, r, f_P
    [0.001, 0.001, 0.001, 0.01, 0.01, 0.05, 0.05, 0.05, 0.02]
    >>> white = SENSOR_PARAMETERS.split(sensor_parameters(design, mocap="white"))["std"]
    >>> (white / SENSOR_PARAMETERS.split(params)["std"]).round(4).tolist()  # sqrt(20)
    [4.4721, 4.4721, 1.0, 1.0]
    >>> sensor_parameters(design, mocap="gauss")
    Traceback (most recent call last):
    ...
    ValueError: mocap must be one of ('hold', 'white'), got 'gauss'
    """
    if mocap not in MOCAP_MODES:
        raise ValueError(f"mocap must be one of {MOCAP_MODES}, got {mocap!r}")
    nm = design.noise
    inflate = np.sqrt(nm.rate_ratio) if mocap == "white" else 1.0
    std = SENSOR_NOISE_STD.pack(
        position=nm.position_std_m * inflate,
        attitude=nm.attitude_std_rad * inflate,
        gyro=nm.gyro_std_rad_s,
        motor_force=nm.motor_force_std_N,
    )
    x_bar = dict(zip(STATE_NAMES, np.append(np.delete(design.lin.x_bar, YAW_INDEX), design.f_bar),
                     strict=True))  # fmt: skip
    return SENSOR_PARAMETERS.pack(
        R_CB=design.lin.R_CB.ravel(order="F"),
        z_bar=[x_bar[name] for name in MEASURED_STATES],
        std=std if noise else np.zeros_like(std),
    )


def plant_parameters(
    vehicle_p: np.ndarray, design: ControllerDesign, noise: bool = True
) -> np.ndarray:
    """Parameters of the plant block (:data:`PLANT_PARAMETERS`) for each vehicle.

    ``vehicle_p`` is (N_PARAMETERS,) or (N, N_PARAMETERS); the thrust limit is the design's
    ``max_thrust``, the actuator noise ``design.noise.actuator_std_N`` (0 without noise).

    Examples
    --------
    >>> import numpy as np
    >>> from omnispin.symbolic.monospinner_loop import PLANT_PARAMETERS
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> vehicle = MonospinnerParams.reference()
    >>> design = design_controller(vehicle)
    >>> params = PLANT_PARAMETERS.split(plant_parameters(vehicle.vector(), design))
    >>> bool(np.array_equal(params["vehicle"], vehicle.vector()))
    True
    >>> params["f_max"].tolist(), params["actuator_std"].tolist(), params["dt"].tolist()
    ([2.8267], [0.1], [0.001])
    >>> three = plant_parameters(np.tile(vehicle.vector(), (3, 1)), design, noise=False)
    >>> three.shape, three[:, PLANT_PARAMETERS["actuator_std"]].ravel().tolist()
    ((3, 21), [0.0, 0.0, 0.0])
    """
    vehicle_p = np.asarray(vehicle_p, dtype=float)
    n = 1 if vehicle_p.ndim == 1 else vehicle_p.shape[0]
    rows = np.atleast_2d(vehicle_p)
    out = np.empty((n, PLANT_PARAMETERS.size))
    out[:, PLANT_PARAMETERS["vehicle"]] = rows
    out[:, PLANT_PARAMETERS["f_max"]] = design.max_thrust
    out[:, PLANT_PARAMETERS["actuator_std"]] = design.noise.actuator_std_N if noise else 0.0
    out[:, PLANT_PARAMETERS["dt"]] = design.dt
    return out[0] if vehicle_p.ndim == 1 else out


def reference_offset(
    plant: np.ndarray, R_CB: np.ndarray, old_ref: np.ndarray, new_ref: np.ndarray
) -> np.ndarray:
    """The jump of the C-frame position when the reference steps, (N, 3).

    The filter estimates ``s^C = R^CE (s^E - s_ref)``; a reference step moves that state by
    ``R^CE (s_ref_old - s_ref_new)``, applied with the current attitude (which the vehicle
    knows from its attitude measurement), so that the estimator does not mistake the step for
    a measurement error. ``plant`` holds inertial states (N, 14), the references are (N, 3).

    Examples
    --------
    A reference 1 m further along E's x: hovering without yaw the vehicle finds itself 1 m
    behind along C's x; yawed by 90 deg (``psi_L``), the same step lies along C's y:

    >>> import numpy as np
    >>> from omnispin.toolbox.monospinner import MonospinnerParams, design_controller
    >>> from omnispin.toolbox.monospinner.frames import hover_state
    >>> design = design_controller(MonospinnerParams.reference())
    >>> plant = np.stack([hover_state(design), hover_state(design, psi_L=np.pi / 2)])
    >>> offset = reference_offset(plant, design.lin.R_CB, np.zeros(3), np.array([1.0, 0, 0]))
    >>> (offset.round(9) + 0.0).tolist()
    [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    """
    plant = np.atleast_2d(plant)
    n = plant.shape[0]
    f = c_frame_state().map(n)
    R = np.tile(R_CB, (1, n))
    psi = np.zeros((1, n))
    y_old = np.asarray(f(plant.T, R, psi, np.atleast_2d(old_ref).T))
    y_new = np.asarray(f(plant.T, R, psi, np.atleast_2d(new_ref).T))
    s = C_FRAME_BLOCKS["s"]
    return (y_new[s] - y_old[s]).T

