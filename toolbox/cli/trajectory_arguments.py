"""The Omav commands' ``--trajectory`` option.

Shared by ``fly``, ``analyze``, ``learn``, ``codegen --flight`` and ``nmpc-codegen``.

A value is one of the shipped trajectories' names, a CSV file of samples or
``MODULE:FUNCTION`` (:func:`omnispin.toolbox.omav.trajectories.load_trajectory`).
"""

from __future__ import annotations

import argparse

from omnispin.toolbox.cli.main import UsageError
from omnispin.toolbox.omav.trajectories import TRAJECTORIES, Trajectory, load_trajectory

__all__ = ["add_trajectory_argument", "reference_trajectory"]

#: What ``--trajectory`` takes, for the commands' help.
TRAJECTORY_METAVAR = "{" + ",".join(TRAJECTORIES) + "},FILE.csv,MODULE:FUNCTION"


def add_trajectory_argument(
    parser: argparse.ArgumentParser, purpose: str, default: str | None = None
) -> None:
    """Add ``--trajectory`` to ``parser``; ``purpose`` says what the command does with it."""
    shown = "" if default is None else f" (default: {default})"
    parser.add_argument(
        "--trajectory", default=default, metavar=TRAJECTORY_METAVAR,
        help=f"{purpose}{shown}: a shipped one, a CSV file of samples (t_s, x_m, y_m, z_m, "
        "roll_deg, pitch_deg, yaw_deg) or a Python Trajectory (docs/omav.md, 'Trajectories')",
    )  # fmt: skip


def reference_trajectory(spec: str) -> Trajectory:
    """The trajectory ``--trajectory`` names.

    Raises
    ------
    UsageError
        ``--trajectory: ...`` saying what is wrong with the name, the file or the module.

    Examples
    --------
    >>> reference_trajectory("pitch").name
    'pitch'
    >>> reference_trajectory("nowhere.csv")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.cli.main.UsageError: --trajectory: nowhere.csv: cannot be read (No such ...)
    """
    try:
        return load_trajectory(spec)
    except ValueError as exc:
        raise UsageError(f"--trajectory: {exc}") from None
