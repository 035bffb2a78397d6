"""The Monospinner (thesis Part A): parameters, analysis, control design and simulation."""

from omnispin.toolbox.monospinner.params import MonospinnerParams

__all__ = ["MonospinnerParams"]
