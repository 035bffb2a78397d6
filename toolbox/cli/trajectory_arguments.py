"""The Omav commands' ``--trajectory`` option.

Shared by ``fly``, ``analyze``, ``learn``, ``codegen --flight`` and ``nmpc-codegen``.

A value is one of the shipped trajectories' names, a CSV file of samples or
``MODULE:FUNCTION`` (:func:`omnispin.toolbox.omav.trajectories.load_trajectory`).
"""

from __future__ import annotations

import argparse

from omnispin.toolbox.cli.main import UsageError
from omnispin.toolbox.omav.trajectories import TRAJECTORIES, Trajectory, load_trajectory
from omnispin.toolbox.params import ParameterError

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
    parser.add_argument(
        "--trajectory-smoothing", type=_smoothing, metavar="gcv|LAMBDA",
        help="with --trajectory FILE.csv of recorded (noisy) samples: smooth them first, the "
        "smoothing parameter by cross-validation (gcv) or given",
    )  # fmt: skip


def _smoothing(text: str) -> str | float:
    """``--trajectory-smoothing``: ``gcv`` or a number (checked by the trajectory)."""
    if text == "gcv":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be gcv or a number (got {text!r})") from None


def reference_trajectory(spec: str, smoothing: str | float | None = None) -> Trajectory:
    """The trajectory ``--trajectory`` names (``--trajectory-smoothing`` for a file).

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
        return load_trajectory(spec, smoothing)
    except ParameterError as exc:
        if exc.field == "smoothing":
            raise ParameterError("--trajectory-smoothing", exc.constraint) from None
        raise UsageError(f"--trajectory: {exc}") from None
    except ValueError as exc:
        raise UsageError(f"--trajectory: {exc}") from None
