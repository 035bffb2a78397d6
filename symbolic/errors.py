"""The errors every layer raises: a value that violates a constraint, a missing extra.

:class:`ParameterError` lives here, in the lowest layer, so that model files read by
:mod:`omnispin.symbolic` (e.g. the GP model of :mod:`omnispin.symbolic.gp`) report bad fields
the same way as the vehicle parameter files of :mod:`omnispin.toolbox.params`, which re-exports
it. The ``omnispin`` command turns it into one line on stderr and exit status 2.
"""

from __future__ import annotations

__all__ = ["MissingExtraError", "ParameterError"]


class ParameterError(ValueError):
    """A parameter file or value violates a constraint.

    Parameters
    ----------
    field
        Dotted name of the offending field, e.g. ``"vehicle.mass_kg"``.
    constraint
        What the field must satisfy, e.g. ``"must be > 0"``.

    Examples
    --------
    >>> error = ParameterError("vehicle.mass_kg", "must be > 0")
    >>> str(error), error.field, error.constraint
    ('vehicle.mass_kg: must be > 0', 'vehicle.mass_kg', 'must be > 0')
    """

    def __init__(self, field: str, constraint: str) -> None:
        self.field = field
        self.constraint = constraint
        super().__init__(f"{field}: {constraint}")


# Its public name is omnispin.toolbox.params.ParameterError (where users import it from), so
# tracebacks and doctests name it the same whichever layer raised it.
ParameterError.__module__ = "omnispin.toolbox.params"


class MissingExtraError(ImportError):
    """A capability needs an optional extra of the install that is not installed.

    The message names the extra and how to install it; the ``omnispin`` command prints it as
    one line with exit status 2.

    Examples
    --------
    An ``ImportError``, so code that guards an optional import catches it too:

    >>> message = "PPO refinement needs the optional extra: pip install -e '.[rl]'"
    >>> try:
    ...     raise MissingExtraError(message)
    ... except ImportError as error:
    ...     print(type(error).__name__, "-", error)
    MissingExtraError - PPO refinement needs the optional extra: pip install -e '.[rl]'
    """
