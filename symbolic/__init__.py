"""CasADi models as pure functions returning ``casadi.Function`` objects.

Every Jacobian used by the toolbox is obtained from these models by CasADi's algorithmic
differentiation. The package imports nothing else from omnispin, and importing it loads no
model: import the module you need.

* :mod:`omnispin.symbolic.layout` -- named slices of flat vectors (:class:`~omnispin.symbolic.
  layout.Layout`);
* :mod:`omnispin.symbolic.rotations` -- quaternions, rotation matrices, Euler angles;
* :mod:`omnispin.symbolic.monospinner` -- the Monospinner's dynamics, hover residual and
  linearizations (Part A, (4.1)-(4.43)), with the layouts of its vectors;
* :mod:`omnispin.symbolic.monospinner_loop` -- its closed loop as CasADi blocks and one
  control step (4.44)-(4.50);
* :mod:`omnispin.symbolic.omav` -- the Omav's rigid body and actuation.
"""

__all__ = ["layout", "monospinner", "monospinner_loop", "omav", "rotations"]
