"""omnispin: modelling, analysis, design and control of novel flying machines, on CasADi.

Subpackages, in import order (each imports only the ones before it):

* :mod:`omnispin.symbolic` -- CasADi models as pure functions returning ``casadi.Function``;
* :mod:`omnispin.solvers` -- hover solutions, allocation, NLP/QP formulations, code generation;
* :mod:`omnispin.toolbox` -- what users call: vehicles, analysis, control, simulation, the CLI;
* :mod:`omnispin.studies` -- one module per reproduced result of the thesis.
"""

__version__ = "0.1.0"
