"""Aerial sliding of the Omav with learned variable impedance (thesis Part C)."""
