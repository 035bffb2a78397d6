"""The Omav (thesis Parts B and C): parameters, nominal controller, true plant and simulator.

The CasADi model is in :mod:`omnispin.symbolic.omav` and the allocations (5.8) in
:mod:`omnispin.solvers.allocation`; see ``docs/omav.md``.
"""

from omnispin.toolbox.omav.params import MismatchParams, OmavParams

__all__ = ["MismatchParams", "OmavParams"]
