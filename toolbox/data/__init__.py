"""Shipped reference vehicle parameter files."""
