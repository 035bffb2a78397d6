"""The Omav (thesis Parts B and C): parameters, analysis, the closed loop, simulation.

The CasADi models are in :mod:`omnispin.symbolic.omav` (rigid body, actuation map),
:mod:`omnispin.symbolic.omav_loop` (the loop's blocks) and :mod:`omnispin.symbolic.omav_plant`
(true actuation); the allocations (5.8) in :mod:`omnispin.solvers.allocation`. See
``docs/omav.md``.

Examples
--------
>>> from omnispin.toolbox.omav import (
...     OmavParams, analyze, simulate, trajectory, tracking_errors)
>>> log = simulate(OmavParams.reference(), trajectory("figure8"), duration_s=1.0)
>>> max(tracking_errors(log)["attitude_rms_deg"]) < 0.5
True
>>> analyze(OmavParams.reference(), resolution_deg=30.0).envelope.hovers_at_any_attitude
True
"""

from omnispin.toolbox.omav.analysis import (
    ForceEnvelope,
    OmavAnalysis,
    OmavLinearization,
    TrajectoryDemand,
    allocation_reach,
    analyze,
    hover_allocation,
    trajectory_demand,
)
from omnispin.toolbox.omav.batch import BatchLog, CompiledLoop, fly, simulate_batch
from omnispin.toolbox.omav.control import (
    ControllerGains,
    Estimate,
    GeometricController,
    Reference,
)
from omnispin.toolbox.omav.estimation import Measurement, MocapImuEstimator
from omnispin.toolbox.omav.flight_code import FlightRecording, OmavFlightCode, record_flight
from omnispin.toolbox.omav.mpc import NMPCController
from omnispin.toolbox.omav.observer import ObserverSettings, WrenchObserver, wind_gust
from omnispin.toolbox.omav.params import MismatchParams, OmavParams
from omnispin.toolbox.omav.plant import (
    CommandHistory,
    DefaultMismatch,
    NominalPlant,
    as_plant,
)
from omnispin.toolbox.omav.simulation import (
    SimulationConfig,
    SimulationLog,
    simulate,
    tracking_errors,
)
from omnispin.toolbox.omav.trajectories import (
    TRAJECTORIES,
    Trajectory,
    load_trajectory,
    read_trajectory_file,
    sampled_trajectory,
    trajectory,
    write_trajectory_file,
)

__all__ = [
    "TRAJECTORIES",
    "BatchLog",
    "CommandHistory",
    "CompiledLoop",
    "ControllerGains",
    "DefaultMismatch",
    "Estimate",
    "FlightRecording",
    "ForceEnvelope",
    "GeometricController",
    "Measurement",
    "MismatchParams",
    "MocapImuEstimator",
    "NMPCController",
    "NominalPlant",
    "ObserverSettings",
    "OmavAnalysis",
    "OmavFlightCode",
    "OmavLinearization",
    "OmavParams",
    "Reference",
    "SimulationConfig",
    "SimulationLog",
    "Trajectory",
    "TrajectoryDemand",
    "WrenchObserver",
    "allocation_reach",
    "analyze",
    "as_plant",
    "fly",
    "hover_allocation",
    "load_trajectory",
    "read_trajectory_file",
    "record_flight",
    "sampled_trajectory",
    "simulate",
    "simulate_batch",
    "tracking_errors",
    "trajectory",
    "trajectory_demand",
    "wind_gust",
    "write_trajectory_file",
]
