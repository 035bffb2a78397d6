"""The Monospinner (thesis Part A): parameters, analysis, control design and simulation.

The workflow a user runs, each step one call:

* :class:`MonospinnerParams` -- the vehicle (``reference()``, ``from_toml()``, ...);
* :func:`analyze` -- hover solution (4.9)-(4.12), linearization (4.33)-(4.43), controllability;
* :func:`design_controller` -- LQR (4.44), discrete model (4.46), Kalman filter (4.49);
  :func:`saturation_probability` -- (4.50)-(4.54);
* :func:`simulate` -- one flight in a Python loop of replaceable blocks (estimator,
  controller), :func:`simulate_batch` -- many flights in the compiled loop, both configured by
  a :class:`SimulationConfig`;
* :func:`monte_carlo` -- the robustness test of section 5.2; :func:`takeoff`,
  :func:`hand_launch` -- the experiments of section 7 (with any controller and estimator
  block; :func:`flight_summary` their verdict as ``omnispin monospinner fly`` prints it);
  :func:`region_of_attraction`;
* :class:`MPCController` -- the thrust-constrained linear MPC, a controller block
  (:meth:`MPCController.compiled`: its generated C, :class:`CompiledMPCController`);
  :func:`compare_roa` -- the throws it and the LQR recover;
* :class:`FlightCode` -- the estimator, the controller and the thrust limit as the flight
  computer runs them, and their generated C (``FlightCode.lqr(design).write_c(DIR)``).

``docs/monospinner.md``, ``docs/monospinner-design.md`` and ``docs/monospinner-simulation.md``
explain the conventions.

Examples
--------
>>> from omnispin.toolbox.monospinner import MonospinnerParams, analyze, design_controller
>>> vehicle = MonospinnerParams.reference()
>>> analysis = analyze(vehicle)
>>> analysis.hover.exists, analysis.controllability.augmented.controllable
(True, True)
>>> design = design_controller(vehicle, analysis=analysis)
>>> design.K_d.shape, design.K_f.shape
((1, 12), (12, 9))
"""

from omnispin.toolbox.monospinner.analysis import Analysis, Linearization, analyze
from omnispin.toolbox.monospinner.blocks import (
    ConstantGainEKF,
    ControllerBlock,
    EstimatorBlock,
    KalmanFilter,
    LQRController,
)
from omnispin.toolbox.monospinner.closed_loop import (
    SimulationConfig,
    Trajectories,
    simulate,
    simulate_batch,
)
from omnispin.toolbox.monospinner.control import (
    ControllerDesign,
    LQRCosts,
    NoiseModel,
    SaturationResult,
    design_controller,
    integral_gains,
    saturation_probability,
)
from omnispin.toolbox.monospinner.flight import FlightResult, flight_summary, hand_launch, takeoff
from omnispin.toolbox.monospinner.flight_code import FlightCode
from omnispin.toolbox.monospinner.frames import (
    from_c_frame,
    hover_state,
    reduced_deviation,
    to_c_frame,
)
from omnispin.toolbox.monospinner.mpc import CompiledMPCController, MPCController, MPCSettings
from omnispin.toolbox.monospinner.params import MonospinnerParams
from omnispin.toolbox.monospinner.roa import (
    RegionOfAttraction,
    compare_roa,
    region_of_attraction,
    roa_maps,
    saturated_fractions,
)
from omnispin.toolbox.monospinner.robustness import (
    MonteCarloResult,
    monte_carlo,
    monte_carlo_many,
    perturbed_vehicles,
)

__all__ = [
    "Analysis",
    "ConstantGainEKF",
    "ControllerBlock",
    "ControllerDesign",
    "EstimatorBlock",
    "FlightCode",
    "FlightResult",
    "KalmanFilter",
    "LQRController",
    "LQRCosts",
    "Linearization",
    "CompiledMPCController",
    "MPCController",
    "MPCSettings",
    "MonospinnerParams",
    "MonteCarloResult",
    "NoiseModel",
    "RegionOfAttraction",
    "SaturationResult",
    "SimulationConfig",
    "Trajectories",
    "analyze",
    "compare_roa",
    "design_controller",
    "flight_summary",
    "from_c_frame",
    "hand_launch",
    "hover_state",
    "integral_gains",
    "monte_carlo",
    "monte_carlo_many",
    "perturbed_vehicles",
    "reduced_deviation",
    "region_of_attraction",
    "roa_maps",
    "saturated_fractions",
    "saturation_probability",
    "simulate",
    "simulate_batch",
    "takeoff",
    "to_c_frame",
]
