"""Learning the actuation mismatch from flight data (thesis Part B1 section 5.2 and 6.1).

* :func:`subsample_kmedoids` -- pick ``N`` representative wrench commands by k-medoids on the
  squared Euclidean distance (FasterPAM, the maintained ``kmedoids`` package);
* :func:`fit_mismatch_gp` -- independent single-output GPs (squared-exponential ARD kernel
  (5.14)) on the wrench command, hyperparameters by maximum likelihood with GPy, returned as an
  :class:`omnispin.symbolic.gp.GPModel` (its file format is ``omnispin-gp-1``).

Active model learning with informative trajectories (Part B2: the search (6.17), the outer
loop, the compiled loop of a task family) is in :mod:`omnispin.toolbox.learning.informative`.
"""

from omnispin.toolbox.learning.gp_regression import fit_mismatch_gp, gpy_regression
from omnispin.toolbox.learning.subsampling import subsample_kmedoids

__all__ = ["fit_mismatch_gp", "gpy_regression", "subsample_kmedoids"]
