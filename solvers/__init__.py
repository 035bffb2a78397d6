"""Numerical formulations (root finding, NLP, QP) and code generation built on the models.

* :mod:`omnispin.solvers.hover` -- the Monospinner's relaxed hover solutions (4.9)-(4.12);
* :mod:`omnispin.solvers.identification` -- the fit of the reference Monospinner;
* :mod:`omnispin.solvers.allocation` -- the Omav's wrench allocation and its registry;
* :mod:`omnispin.solvers.compensation`, :mod:`omnispin.solvers.compensation_codegen` -- the
  GP-compensated wrench command, in Python and as C;
* :mod:`omnispin.solvers.batch` -- compiled batched loop steps (many flights at once);
* :mod:`omnispin.solvers.codegen` -- C for flight computers, the one compile helper;
  :mod:`omnispin.solvers.native` -- calling compiled Functions on NumPy arrays.

Examples
--------
>>> from omnispin.solvers import BatchStep, NoiseGroup, solve_hover
>>> NoiseGroup("mocap", 5, denominator=20).sample_index(45)
2
"""

from omnispin.solvers.batch import BatchRun, BatchStep, NoiseGroup, flight_keys, normals
from omnispin.solvers.codegen import compile_c, generate_c
from omnispin.solvers.hover import HoverSolution, solve_hover, solve_hover_batch

__all__ = [
    "BatchRun",
    "BatchStep",
    "HoverSolution",
    "NoiseGroup",
    "compile_c",
    "flight_keys",
    "generate_c",
    "normals",
    "solve_hover",
    "solve_hover_batch",
]
