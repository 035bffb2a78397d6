"""CasADi models as pure functions returning ``casadi.Function`` objects.

Every Jacobian used by the toolbox is obtained from these models by CasADi's algorithmic
differentiation.
"""
