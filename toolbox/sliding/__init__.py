"""Aerial sliding of the Omav with learned variable impedance (thesis Part C).

* :class:`SlidingParams` -- the vehicle, actuators, contact, controller, task and domain
  randomisation (TOML file ``omav_sliding.toml``);
* :class:`SlidingBatch`, :func:`closed_loop_step` -- the simplified dynamics of section 3.4,
  one compiled step mapped over a batch of randomised instances;
  :class:`SlidingVectorEnv` -- the same batch as a gymnasium vector environment;
* :class:`ConstantGains` (the baseline), :class:`HandcraftedTeacher` and
  :class:`ScheduledTeacher` (privileged teachers, section 3.5), :class:`StudentPolicy` (the
  network of section 3.3, exported to CasADi and C);
* :func:`search_teacher`, :func:`train_student` -- the teacher's gain schedule by CMA-ES on the
  reward (7.12), the student by (7.13) with DAgger;
* :class:`ImpedanceController`, :class:`ContactDisturbance`, :func:`sliding_reference` -- the
  controller (7.6)-(7.8), the wall's contact wrench and the task as blocks of the Omav's loop;
  :class:`FlightCodeImpedanceController` -- the controller with its gain schedule in the
  generated flight C (software in the loop); :func:`schedule_parameters` -- the gain
  schedule's parameters of a vehicle;
* :mod:`~omnispin.toolbox.sliding.surfaces` -- training and evaluation surfaces;
  :mod:`~omnispin.toolbox.sliding.ppo` -- PPO refinement (the optional ``[rl]`` extra, imported
  only from there).
"""

from omnispin.toolbox.sliding.blocks import (
    ContactDisturbance,
    FlightCodeImpedanceController,
    ImpedanceController,
    sliding_reference,
)
from omnispin.toolbox.sliding.controllers import (
    ConstantGains,
    HandcraftedTeacher,
    ScheduledTeacher,
    StudentPolicy,
)
from omnispin.toolbox.sliding.gym import SlidingVectorEnv
from omnispin.toolbox.sliding.learning import search_teacher, train_student
from omnispin.toolbox.sliding.params import SlidingParams
from omnispin.toolbox.sliding.simulation import (
    SlidingBatch,
    Trajectory,
    closed_loop_step,
    env_vector,
    randomised_env,
    schedule_parameters,
)

__all__ = [
    "ConstantGains",
    "ContactDisturbance",
    "FlightCodeImpedanceController",
    "HandcraftedTeacher",
    "ImpedanceController",
    "ScheduledTeacher",
    "SlidingBatch",
    "SlidingParams",
    "SlidingVectorEnv",
    "StudentPolicy",
    "Trajectory",
    "closed_loop_step",
    "env_vector",
    "randomised_env",
    "schedule_parameters",
    "search_teacher",
    "sliding_reference",
    "train_student",
]
