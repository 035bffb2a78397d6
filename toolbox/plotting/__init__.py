"""Figures of the toolbox (matplotlib, non-interactive backend)."""
