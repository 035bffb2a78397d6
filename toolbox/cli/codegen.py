"""The ``omnispin codegen`` command group: ``compensation``, an alias of the Omav's command.

``omnispin codegen compensation`` is ``omnispin omav compensation-codegen``
(:mod:`omnispin.toolbox.cli.omav_compensation_codegen`), the name it had before the Omav's code
generators were gathered in the ``omav`` group.
"""

from __future__ import annotations

import argparse

from omnispin.toolbox.cli import omav_compensation_codegen

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``codegen`` command group to the ``omnispin`` parser."""
    parser = subparsers.add_parser(
        "codegen", help="generate C code (compensation: same as omav compensation-codegen)"
    )
    commands = parser.add_subparsers(dest="codegen_command", metavar="SUBCOMMAND", required=True)
    omav_compensation_codegen.register(commands, "compensation")
