"""The Monospinner MPC's command-line options, shared by ``roa`` and ``codegen``.

``--horizon``, ``--block`` and ``--iterations`` are the fields of
:class:`~omnispin.toolbox.monospinner.mpc.MPCSettings` with its defaults.
"""

from __future__ import annotations

import argparse

from omnispin.toolbox.monospinner.mpc import MPCSettings
from omnispin.toolbox.params import ParameterError

__all__ = ["add_mpc_arguments", "mpc_settings"]


def add_mpc_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--horizon``, ``--block`` and ``--iterations`` with the defaults of MPCSettings."""
    defaults = MPCSettings()
    parser.add_argument("--horizon", type=int, default=defaults.horizon,
                        help="MPC: predicted inputs N (default: %(default)s)")  # fmt: skip
    parser.add_argument("--block", type=int, default=defaults.block,
                        help="MPC: control periods each input is held (default: %(default)s)")
    parser.add_argument("--iterations", type=int, default=defaults.iterations,
                        help="MPC: fast-gradient iterations per step (default: %(default)s)")


def mpc_settings(args: argparse.Namespace, solver: str) -> MPCSettings:
    """The settings the options give; MPCSettings' own check, the error naming the option.

    Raises
    ------
    ParameterError
        ``--horizon`` or ``--block`` below 1, or ``--iterations`` below 0.
    """
    try:
        return MPCSettings(horizon=args.horizon, block=args.block, iterations=args.iterations,
                           solver=solver)  # fmt: skip
    except ParameterError as exc:  # "mpc.block" -> "--block"
        raise ParameterError(f"--{exc.field.removeprefix('mpc.')}", exc.constraint) from None
