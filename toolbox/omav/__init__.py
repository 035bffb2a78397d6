"""The Omav: parameters, nominal controller (5.4)-(5.7), true plant (5.3) and simulator.

The CasADi model is in :mod:`omnispin.symbolic.omav` and the allocations (5.8) in
:mod:`omnispin.solvers.allocation`; see ``docs/omav.md``.
"""
