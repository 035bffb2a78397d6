"""CasADi models as pure functions returning ``casadi.Function`` objects.

Every Jacobian used by the toolbox is obtained from these models by CasADi's algorithmic
differentiation. The package imports nothing else from omnispin, and importing it loads no
model: import the module you need.

* :mod:`~omnispin.symbolic.layout` -- named slices of flat vectors;
  :mod:`~omnispin.symbolic.block` -- a loop block as a Function with explicit state;
  :mod:`~omnispin.symbolic.errors` -- the error every layer raises for a bad value;
  :mod:`~omnispin.symbolic.rotations` -- quaternions, rotation matrices, Euler angles;
* :mod:`~omnispin.symbolic.monospinner` -- the Monospinner's dynamics, hover residual and
  linearizations (Part A, (4.1)-(4.43)), with the layouts of its vectors;
  :mod:`~omnispin.symbolic.monospinner_loop` -- its closed loop as blocks and one control
  step (4.44)-(4.50);
* :mod:`~omnispin.symbolic.omav`, :mod:`~omnispin.symbolic.omav_plant`,
  :mod:`~omnispin.symbolic.omav_loop` -- the Omav's rigid body, actuation, true plant and
  closed loop; :mod:`~omnispin.symbolic.omav_observer` -- its Kalman-filter wrench observer
  and wind gusts; :mod:`~omnispin.symbolic.gp` -- the GP mismatch model;
  :mod:`~omnispin.symbolic.contact`, :mod:`~omnispin.symbolic.impedance`,
  :mod:`~omnispin.symbolic.policy` -- contact, impedance control and the gain policy of
  aerial sliding;
* :mod:`~omnispin.symbolic.deviation` -- the DFT deviations of an informative trajectory
  (6.15)-(6.16); :mod:`~omnispin.symbolic.gp_sample` -- GP posterior function samples and the
  Omav plant they make (6.11)-(6.12).
"""

__all__ = [
    "block",
    "contact",
    "deviation",
    "errors",
    "gp",
    "gp_sample",
    "impedance",
    "layout",
    "monospinner",
    "monospinner_loop",
    "omav",
    "omav_loop",
    "omav_observer",
    "omav_plant",
    "policy",
    "rotations",
]
