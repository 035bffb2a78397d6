"""The ``omnispin`` command-line interface."""
