"""omnispin toolbox: what users call.

Vehicle parameter types and files, analysis (linearisation, controllability), controller and
estimator design, simulation, design-study runners, plotting and the ``omnispin`` command.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
