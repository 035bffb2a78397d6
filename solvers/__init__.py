"""Numerical formulations (root finding, NLP, QP) built on the models in :mod:`symbolic`."""
