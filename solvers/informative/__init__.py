"""Informative trajectories for active model learning (thesis Part B2 section 3).

* :mod:`~omnispin.solvers.informative.posterior` -- conditioning a GP on new data without a
  refit, the rank-k update of the posterior variance at fixed points, posterior function
  samples (random Fourier features with pathwise conditioning);
* :mod:`~omnispin.solvers.informative.neighbourhood` -- the estimated task neighbourhood
  (6.13), its Monte Carlo points and the informative cost (6.14).

The search (6.17) and the outer learning loop, which fly the closed loop, are in
:mod:`omnispin.toolbox.learning.informative`.
"""

from omnispin.solvers.informative.neighbourhood import (
    TaskNeighbourhood,
    effective_points,
    epsilon_from_runs,
    informative_cost,
    kernel_scale,
)
from omnispin.solvers.informative.posterior import (
    FunctionSamples,
    VarianceUpdate,
    condition,
    draw_function_samples,
    kernel_matrix,
    latent_covariance,
    zero_sample_parameters,
)

__all__ = [
    "FunctionSamples",
    "TaskNeighbourhood",
    "VarianceUpdate",
    "condition",
    "draw_function_samples",
    "effective_points",
    "epsilon_from_runs",
    "informative_cost",
    "kernel_matrix",
    "kernel_scale",
    "latent_covariance",
    "zero_sample_parameters",
]
