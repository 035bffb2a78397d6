"""Monospinner: parameters, analysis (hover, linearization, controllability)."""
