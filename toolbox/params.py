"""Reading and validating vehicle parameter files (TOML, SI units in the key names).

Every vehicle type (Monospinner, Omav) stores its parameters in a TOML file whose keys carry
their unit as a suffix (``mass_kg``, ``inertia_kg_m2``, ...). The helpers here turn a parsed
table into validated NumPy values and raise :class:`ParameterError` naming the offending field
and the constraint it violates, so the CLI can print one line and exit with status 2.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np


class ParameterError(ValueError):
    """A parameter file or value violates a constraint.

    Parameters
    ----------
    field
        Dotted name of the offending field, e.g. ``"vehicle.mass_kg"``.
    constraint
        What the field must satisfy, e.g. ``"must be > 0"``.
    """

    def __init__(self, field: str, constraint: str) -> None:
        self.field = field
        self.constraint = constraint
        super().__init__(f"{field}: {constraint}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax problems into :class:`ParameterError`."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(str(path), "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(str(path), f"is not valid TOML ({exc})") from None


def check_keys(
    table: Mapping[str, Any], section: str, required: Iterable[str], optional: Iterable[str] = ()
) -> None:
    """Reject missing required keys and unknown keys (typos) in one table."""
    required = tuple(required)
    allowed = set(required) | set(optional)
    for key in required:
        if key not in table:
            raise ParameterError(f"{section}.{key}", "is required")
    for key in table:
        if key not in allowed:
            raise ParameterError(
                f"{section}.{key}", f"is not a known field (known: {', '.join(sorted(allowed))})"
            )


def section(data: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    """Return the table ``name`` of a parsed file, which must exist and be a table."""
    value = data.get(name)
    if not isinstance(value, Mapping):
        raise ParameterError(name, "must be a TOML table ([" + name + "])")
    return value


def scalar(
    value: Any,
    field: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    upper: float | None = None,
) -> float:
    """Validate a finite real scalar with optional sign and upper-bound constraints."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(field, "must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(field, "must be finite")
    if positive and not value > 0.0:
        raise ParameterError(field, f"must be > 0 (got {value:g})")
    if nonnegative and not value >= 0.0:
        raise ParameterError(field, f"must be >= 0 (got {value:g})")
    if upper is not None and not value <= upper:
        raise ParameterError(field, f"must be <= {upper:g} (got {value:g})")
    return value


def vector(value: Any, field: str, length: int, *, nonnegative: bool = False) -> np.ndarray:
    """Validate a list of ``length`` finite numbers."""
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != length:
        raise ParameterError(field, f"must be a list of {length} numbers")
    out = np.array(
        [scalar(v, f"{field}[{i}]", nonnegative=nonnegative) for i, v in enumerate(value)]
    )
    return out


def inertia_matrix(value: Any, field: str) -> np.ndarray:
    """Validate a rigid-body inertia tensor.

    It must be a 3x3 list of finite numbers, symmetric, positive definite, and its principal
    moments must satisfy the triangle inequalities ``I1 + I2 >= I3`` (for every permutation),
    which every physical mass distribution does.
    """
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != 3:
        raise ParameterError(field, "must be a 3x3 matrix (list of 3 rows of 3 numbers)")
    rows = [vector(row, f"{field}[{i}]", 3) for i, row in enumerate(value)]
    inertia = np.vstack(rows)
    scale = float(np.max(np.abs(inertia)))
    if scale == 0.0:
        raise ParameterError(field, "must be positive definite (got the zero matrix)")
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-9 * scale):
        raise ParameterError(field, "must be symmetric")
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if moments[0] <= 0.0:
        raise ParameterError(field, f"must be positive definite (eigenvalues {moments})")
    if moments[0] + moments[1] < moments[2] * (1.0 - 1e-9):
        raise ParameterError(
            field,
            "principal moments must satisfy the triangle inequality I1 + I2 >= I3 "
            f"(got {moments[0]:.4g} + {moments[1]:.4g} < {moments[2]:.4g})",
        )
    return 0.5 * (inertia + inertia.T)
