"""Reading and validating vehicle parameter files (TOML, SI units in the key names).

Every vehicle type (Monospinner, Omav) stores its parameters in a TOML file whose keys carry
their unit as a suffix (``mass_kg``, ``inertia_kg_m2``, ...). The helpers here turn a parsed
table into validated NumPy values and raise :class:`ParameterError` naming the offending field
and the constraint it violates, so the CLI can print one line and exit with status 2.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import tomli_w
from omnispin.symbolic.errors import ParameterError

__all__ = [
    "DICT_SOURCE",
    "ParameterError",
    "ParameterTable",
    "Spec",
    "VehicleParams",
    "check_keys",
    "file_key",
    "inertia_matrix",
    "nonnegative",
    "nonnegative3",
    "one_of",
    "positive",
    "read_toml",
    "real",
    "scalar",
    "spec_field",
    "table",
    "table_field",
    "text",
    "vector",
    "vector3",
]


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax problems into :class:`ParameterError`.

    Examples
    --------
    >>> from importlib import resources
    >>> path = resources.files("omnispin.toolbox.data") / "monospinner_reference.toml"
    >>> data = read_toml(path)
    >>> data["vehicle"]["type"], data["vehicle"]["mass_kg"]
    ('monospinner', 0.208)
    >>> read_toml("no-such-file.toml")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: no-such-file.toml: file not found
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(str(path), "file not found") from None
    except IsADirectoryError:
        raise ParameterError(str(path), "is a directory, not a parameter file") from None
    except OSError as exc:
        raise ParameterError(str(path), f"cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ParameterError(str(path), "is not valid TOML (not UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(str(path), f"is not valid TOML ({exc})") from None


#: ``source`` of a table read from a mapping rather than a file.
DICT_SOURCE = "<dict>"


def check_keys(
    table: Mapping[str, Any], section: str, required: Iterable[str], optional: Iterable[str] = ()
) -> None:
    """Reject unknown keys (typos) and missing required keys in one table.

    Unknown keys are reported first: a misspelt key is also a missing one, and its own name
    is the useful one to report.

    Examples
    --------
    >>> check_keys({"mass_kg": 0.2}, "vehicle", required=["mass_kg"], optional=["name"])
    >>> check_keys({"mass_g": 200}, "vehicle", required=["mass_kg"], optional=["name"])
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass_g: is not a known field
    (known: mass_kg, name)
    >>> check_keys({"name": "mine"}, "vehicle", required=["mass_kg"], optional=["name"])
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass_kg: is required
    """
    required = tuple(required)
    allowed = set(required) | set(optional)
    for key in table:
        if key not in allowed:
            raise ParameterError(
                f"{section}.{key}", f"is not a known field (known: {', '.join(sorted(allowed))})"
            )
    for key in required:
        if key not in table:
            raise ParameterError(f"{section}.{key}", "is required")


def scalar(
    value: Any,
    field: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    upper: float | None = None,
) -> float:
    """Validate a finite real scalar with optional sign and upper-bound constraints.

    Examples
    --------
    An integer becomes a float; a value above ``upper``, a bool and an integer beyond the
    largest double are rejected:

    >>> scalar(2, "vehicle.max_thrust_N", positive=True, upper=5.0)
    2.0
    >>> scalar(6.5, "vehicle.max_thrust_N", positive=True, upper=5.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.max_thrust_N: must be <= 5 (got 6.5)
    >>> scalar(True, "vehicle.max_thrust_N")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.max_thrust_N: must be a number
    >>> scalar(10**400, "vehicle.max_thrust_N")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.max_thrust_N: must be finite
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ParameterError(field, "must be a number")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the largest double
        raise ParameterError(field, "must be finite") from None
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
    """Validate a list of ``length`` finite numbers.

    Examples
    --------
    A bad entry is named by its index:

    >>> vector((1, 2), "controller.gains", 2).tolist()
    [1.0, 2.0]
    >>> vector([1, -2], "controller.gains", 2, nonnegative=True)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: controller.gains[1]: must be >= 0 (got -2)
    >>> vector([1, 2, 3], "controller.gains", 2)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: controller.gains: must be a list of 2 numbers
    """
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

    Examples
    --------
    The tensor comes back as a symmetric array; an asymmetric one, and one whose moments no
    body can have (a flat plate is the limit, ``I1 + I2 = I3``), are rejected:

    >>> rows = [[2e-3, 0, 0], [0, 3e-3, 0], [0, 0, 4e-3]]
    >>> inertia = inertia_matrix(rows, "vehicle.inertia_kg_m2")
    >>> inertia.diagonal().tolist(), bool((inertia == inertia.T).all())
    ([0.002, 0.003, 0.004], True)
    >>> inertia_matrix([[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 1e-3]], "vehicle.inertia_kg_m2")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.inertia_kg_m2: must be symmetric
    >>> inertia_matrix(np.diag([1e-3, 1e-3, 3e-3]), "vehicle.inertia_kg_m2")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.inertia_kg_m2: principal moments must satisfy
    the triangle inequality I1 + I2 >= I3 (got 0.001 + 0.001 < 0.003)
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


# --------------------------------------------------------------------------------------------
# The parameter-type template shared by every vehicle


@dataclass(frozen=True)
class Spec:
    """Where a parameter lives in the file and the constraint it must satisfy.

    The file key is the attribute name followed by its SI unit (``mass`` in ``kg`` is stored
    as ``mass_kg``); dimensionless and text values have no suffix. This is the one naming
    rule of every vehicle's parameter file.

    Examples
    --------
    A vehicle's mass, in kilograms, must be positive:

    >>> spec = Spec("vehicle", "kg", positive)
    >>> file_key("mass", spec), spec.check(0.208, "vehicle.mass_kg"), spec.optional
    ('mass_kg', 0.208, False)
    >>> spec.check(-0.208, "vehicle.mass_kg")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass_kg: must be > 0 (got -0.208)
    """

    table: str  #: TOML table of the field, e.g. ``"vehicle"``
    unit: str  #: SI unit suffix of the file key, e.g. ``"kg"``, ``"N_m_s2"``; "" for none
    check: Callable[[Any, str], Any]  #: ``check(value, path) -> validated value``
    optional: bool = False  #: the field may be ``None`` (absent from the file)
    nested: bool = False  #: the field is a whole table (a :class:`ParameterTable`)


def spec_field(
    table: str,
    unit: str,
    check: Callable[[Any, str], Any],
    *,
    default: Any = MISSING,
    compare: bool = True,
) -> Any:
    """A dataclass field carrying its :class:`Spec` (a ``default`` of ``None`` is optional).

    Examples
    --------
    The fields of a :class:`ParameterTable`: the file keys carry the units, a default of
    ``None`` makes a field optional (absent from the file), and every value is checked:

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True, eq=False)
    ... class Motor(ParameterTable):
    ...     max_thrust: float = spec_field("motor", "N", positive)
    ...     time_constant: float | None = spec_field("motor", "s", positive, default=None)
    >>> motor = Motor.from_dict({"motor": {"max_thrust_N": 2.8}})
    >>> motor.time_constant, motor.to_dict()
    (None, {'motor': {'max_thrust_N': 2.8}})
    >>> Motor.from_dict({"motor": {"max_thrust_N": 2.8, "time_constant_s": 0}})
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: motor.time_constant_s: must be > 0 (got 0)
    """
    meta = {"spec": Spec(table, unit, check, optional=default is None)}
    return _spec_field(meta, default, compare)


def table_field(kind: type[ParameterTable]) -> Any:
    """A field holding a whole table of type ``kind`` (absent from the file: its defaults).

    Examples
    --------
    The Omav's ``[mismatch]`` table is one: the keys a file gives replace the defaults, and
    an invalid one is named inside its table:

    >>> from omnispin.toolbox.omav import OmavParams
    >>> data = OmavParams.reference().to_dict()
    >>> data["mismatch"] = {"servo_backlash_rad": 0.02}
    >>> omav = OmavParams.from_dict(data)
    >>> type(omav.mismatch).__name__, omav.mismatch.servo_backlash
    ('MismatchParams', 0.02)
    >>> omav.mismatch.motor_time_constant == type(omav.mismatch)().motor_time_constant  # default
    True
    >>> omav.replace(mismatch={"servo_backlash_rad": -0.02})
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: mismatch.servo_backlash_rad: must be >= 0 (got -0.02)
    """

    def check(value: Any, path: str) -> ParameterTable:
        if isinstance(value, kind):
            return value
        return kind.from_dict({path: value}, source=path)

    meta = {"spec": Spec(kind.tables()[0], "", check, nested=True)}
    return field(default_factory=kind, metadata=meta)


def _spec_field(meta: dict[str, Spec], default: Any, compare: bool) -> Any:
    if default is MISSING:
        return field(metadata=meta, compare=compare)
    if isinstance(default, (list, dict, np.ndarray)):
        return field(
            default_factory=lambda: copy.deepcopy(default), metadata=meta, compare=compare
        )
    return field(default=default, metadata=meta, compare=compare)


def file_key(name: str, spec: Spec) -> str:
    """The file key of the attribute ``name``: the name with its unit suffix.

    Examples
    --------
    >>> from dataclasses import fields
    >>> from omnispin.toolbox.monospinner import MonospinnerParams
    >>> keys = {f.name: file_key(f.name, f.metadata["spec"]) for f in fields(MonospinnerParams)}
    >>> keys["mass"], keys["drag_coefficients"], keys["drag_law"]  # a text value has no unit
    ('mass_kg', 'drag_coefficients_N_m_s2', 'drag_law')
    """
    return f"{name}_{spec.unit}" if spec.unit else name


def positive(value: Any, path: str) -> float:
    """A finite number > 0.

    Examples
    --------
    >>> positive(2, "vehicle.mass_kg")
    2.0
    >>> positive(0.0, "vehicle.mass_kg")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass_kg: must be > 0 (got 0)
    """
    return scalar(value, path, positive=True)


def nonnegative(value: Any, path: str) -> float:
    """A finite number >= 0.

    Examples
    --------
    >>> nonnegative(0, "vehicle.prop_inertia_kg_m2")
    0.0
    >>> nonnegative(float("nan"), "vehicle.prop_inertia_kg_m2")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.prop_inertia_kg_m2: must be finite
    """
    return scalar(value, path, nonnegative=True)


def real(value: Any, path: str) -> float:
    """A finite number.

    Examples
    --------
    >>> real(-0.05, "vehicle.arm_offset_z_m")
    -0.05
    >>> real(float("inf"), "vehicle.arm_offset_z_m")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.arm_offset_z_m: must be finite
    >>> real("-0.05", "vehicle.arm_offset_z_m")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.arm_offset_z_m: must be a number
    """
    return scalar(value, path)


def vector3(value: Any, path: str) -> np.ndarray:
    """Three finite numbers.

    Examples
    --------
    An invalid entry is named by its index:

    >>> vector3([0.18, -0.03, 0], "vehicle.prop_position_m").tolist()
    [0.18, -0.03, 0.0]
    >>> vector3([0.18, "x", 0], "vehicle.prop_position_m")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.prop_position_m[1]: must be a number
    >>> vector3([0.18, -0.03], "vehicle.prop_position_m")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.prop_position_m: must be a list of 3 numbers
    """
    return vector(value, path, 3)


def nonnegative3(value: Any, path: str) -> np.ndarray:
    """Three finite numbers >= 0.

    Examples
    --------
    >>> nonnegative3([0, 7e-5, 1e-4], "vehicle.drag_coefficients_N_m_s2").tolist()
    [0.0, 7e-05, 0.0001]
    >>> nonnegative3([0, -7e-5, 1e-4], "vehicle.drag_coefficients_N_m_s2")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.drag_coefficients_N_m_s2[1]: must be >= 0
    (got -7e-05)
    """
    return vector(value, path, 3, nonnegative=True)


def text(value: Any, path: str) -> str:
    """A string.

    Examples
    --------
    >>> text("monospinner-reference", "vehicle.name")
    'monospinner-reference'
    >>> text(1, "vehicle.name")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.name: must be a string
    """
    if not isinstance(value, str):
        raise ParameterError(path, "must be a string")
    return value


def table(value: Any, path: str) -> dict[str, Any]:
    """A free-form TOML table.

    Examples
    --------
    >>> table({"source": "thesis, Part A"}, "provenance")
    {'source': 'thesis, Part A'}
    >>> table("thesis, Part A", "provenance")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: provenance: must be a TOML table
    """
    if not isinstance(value, Mapping):
        raise ParameterError(path, "must be a TOML table")
    return dict(value)


def one_of(*choices: str) -> Callable[[Any, str], str]:
    """A string among ``choices``.

    Examples
    --------
    >>> drag_law = one_of("norm", "yaw")
    >>> drag_law("yaw", "vehicle.drag_law")
    'yaw'
    >>> drag_law("Norm", "vehicle.drag_law")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.drag_law: must be one of norm, yaw (got 'Norm')
    """

    def check(value: Any, path: str) -> str:
        if not isinstance(value, str) or value not in choices:
            raise ParameterError(path, f"must be one of {', '.join(choices)} (got {value!r})")
        return value

    return check


def _to_file_value(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


@dataclass(frozen=True, eq=False)
class ParameterTable:
    """A frozen dataclass of specified fields, validated on construction and on ``replace``.

    Subclasses declare their fields with :func:`spec_field` and may add cross-field
    constraints in :meth:`_check`. Every field is checked by its :class:`Spec` (which also
    converts, e.g. lists to arrays), so an invalid value raises :class:`ParameterError` naming
    the file field, whether it came from a file or from Python.

    Examples
    --------
    A table of thrust limits whose cross-field constraint lives in ``_check``; it reads back
    what it writes, and a bad value is named by its file field, whether it comes from a file
    or from :meth:`replace`:

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True, eq=False)
    ... class Limits(ParameterTable):
    ...     low: float = spec_field("limits", "N", nonnegative, default=0.0)
    ...     high: float = spec_field("limits", "N", positive, default=1.0)
    ...
    ...     def _check(self):
    ...         if not self.low < self.high:
    ...             raise ParameterError("limits.low_N", "must be < limits.high_N")
    >>> limits = Limits.from_dict({"limits": {"high_N": 2}})
    >>> limits.high, limits.to_dict(), Limits.from_dict(limits.to_dict()) == limits
    (2.0, {'limits': {'low_N': 0.0, 'high_N': 2.0}}, True)
    >>> limits.replace(low=3.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: limits.low_N: must be < limits.high_N
    >>> Limits.from_dict({"limits": {"high_N": "2 N"}})
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: limits.high_N: must be a number
    >>> Limits.from_dict({"limit": {}})
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: limit: is not a known table (known: limits)
    """

    def __post_init__(self) -> None:
        for f in fields(self):
            spec = f.metadata.get("spec")
            if spec is None:
                continue
            value = getattr(self, f.name)
            if value is None and spec.optional:
                continue
            object.__setattr__(self, f.name, spec.check(value, self._path(f.name, spec)))
        self._check()

    def _path(self, name: str, spec: Spec) -> str:
        """Dotted file path of a field, e.g. ``vehicle.mass_kg``."""
        if spec.nested or spec.table == "provenance":  # a whole table
            return spec.table
        return f"{spec.table}.{file_key(name, spec)}"

    def _check(self) -> None:
        """Cross-field constraints (none by default)."""

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            if isinstance(getattr(self, f.name), np.ndarray)
            else getattr(self, f.name) == getattr(other, f.name)
            for f in fields(self)
            if f.compare
        )

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def _specs(cls) -> list[tuple[str, Spec]]:
        return [(f.name, f.metadata["spec"]) for f in fields(cls) if "spec" in f.metadata]

    @classmethod
    def tables(cls) -> tuple[str, ...]:
        """The TOML tables this type reads, in declaration order."""
        return tuple(dict.fromkeys(spec.table for _, spec in cls._specs()))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = DICT_SOURCE) -> Self:
        """Validate a parsed file (a mapping of tables) and build the type.

        Raises
        ------
        ParameterError
            Naming the first missing, unknown or invalid field.
        """
        if not isinstance(data, Mapping):
            raise ParameterError(source, "must be a mapping of TOML tables")
        known = cls.tables()
        for key in data:
            if key not in known:
                raise ParameterError(
                    str(key), f"is not a known table (known: {', '.join(sorted(known))})"
                )
        by_table: dict[str, dict[str, tuple[str, Spec]]] = {}
        values: dict[str, Any] = {}
        for name, spec in cls._specs():
            if spec.nested:
                if spec.table in data:
                    values[name] = data[spec.table]
                continue
            by_table.setdefault(spec.table, {})[file_key(name, spec)] = (name, spec)
        for table_name, entries in by_table.items():
            if table_name == "provenance":
                continue
            raw = data.get(table_name, {})
            if not isinstance(raw, Mapping):
                raise ParameterError(table_name, f"must be a TOML table ([{table_name}])")
            required = [
                key
                for key, (name, spec) in entries.items()
                if not spec.optional and cls._has_no_default(name)
            ]
            check_keys(raw, table_name, required, entries)
            for key, (name, _) in entries.items():
                if key in raw:
                    values[name] = raw[key]
        if "provenance" in data:
            values["provenance"] = data["provenance"]
        return cls(**cls._prepare(values, source))

    @classmethod
    def _prepare(cls, values: dict[str, Any], source: str) -> dict[str, Any]:
        """Hook to fill values derived from the file's context (e.g. a name from its path)."""
        return values

    @classmethod
    def _has_no_default(cls, name: str) -> bool:
        f = next(f for f in fields(cls) if f.name == name)
        return f.default is MISSING and f.default_factory is MISSING

    def to_dict(self) -> dict[str, Any]:
        """The file representation: a mapping of tables (inverse of :meth:`from_dict`)."""
        out: dict[str, dict[str, Any]] = {}
        for name, spec in self._specs():
            value = getattr(self, name)
            if value is None:
                continue
            if spec.nested:
                out[spec.table] = value.to_dict()[spec.table]
                continue
            if spec.table == "provenance":
                if value:
                    out["provenance"] = dict(value)
                continue
            out.setdefault(spec.table, {})[file_key(name, spec)] = _to_file_value(value)
        return out

    @classmethod
    def from_toml(cls, path: str | Path) -> Self:
        """Read and validate a parameter file."""
        return cls.from_dict(read_toml(path), source=str(path))

    def with_file_values(self, values: Mapping[str, Any]) -> Self:
        """A validated copy with values set by their file keys, ``"TABLE.KEY"``.

        Parameters
        ----------
        values
            New values by file path, e.g. ``{"vehicle.mass_kg": 7.0}``, in the file's units.

        Raises
        ------
        ParameterError
            Naming a path that is not ``TABLE.KEY``, an unknown table or key, or a value
            that breaks its constraint.

        Examples
        --------
        >>> from omnispin.toolbox.omav import OmavParams
        >>> heavy = OmavParams.reference().with_file_values({"vehicle.mass_kg": 7.0})
        >>> heavy.mass, heavy == OmavParams.reference().replace(mass=7.0)
        (7.0, True)
        >>> OmavParams.reference().with_file_values({"vehicle.mass": 7.0})
        Traceback (most recent call last):
        ...
        omnispin.toolbox.params.ParameterError: vehicle.mass: is not a known field (known: ...)
        >>> OmavParams.reference().with_file_values({"actuators.thrust_max_N": -1})
        Traceback (most recent call last):
        ...
        omnispin.toolbox.params.ParameterError: actuators.thrust_max_N: must be > 0 (got -1)
        """
        data = self.to_dict()
        for path, value in values.items():
            table_name, dot, key = str(path).rpartition(".")
            if not dot or not table_name or not key:
                raise ParameterError(str(path), "must be TABLE.KEY, e.g. vehicle.mass_kg")
            node: Any = data
            for part in table_name.split("."):
                if not isinstance(node, dict):
                    raise ParameterError(str(path), f"{part!r} is not inside a TOML table")
                node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ParameterError(str(path), f"{table_name} is not a TOML table")
            node[key] = value
        return type(self).from_dict(data)

    def toml_text(self, header: str = "") -> str:
        """The parameter file's text, each line of ``header`` a comment above the tables."""
        comment = "".join(f"# {line}\n" for line in header.splitlines())
        return comment + tomli_w.dumps(self.to_dict())

    def to_toml(self, path: str | Path, header: str = "") -> None:
        """Write the parameter file (read back unchanged by :meth:`from_toml`)."""
        Path(path).write_text(self.toml_text(header))


@dataclass(frozen=True, eq=False)
class VehicleParams(ParameterTable):
    """Base of every vehicle's parameter type: the one template both vehicles follow.

    A vehicle type sets :attr:`VEHICLE_TYPE` (the file's ``vehicle.type``),
    :attr:`REFERENCE_FILE` (its shipped reference in ``omnispin/toolbox/data``) and
    :attr:`LAYOUT` (the names of its symbolic parameter vector), declares its fields with
    :func:`spec_field` and implements :meth:`named_values`. It then has :meth:`reference`,
    :meth:`from_toml`, :meth:`to_toml`, :meth:`from_dict`, :meth:`to_dict`, :meth:`replace`
    and :meth:`vector`. A file of another vehicle type is rejected naming ``vehicle.type``.

    Examples
    --------
    A minimal vehicle type following the template: its file keys carry the units, it reads
    back what it writes, and an invalid value, a misspelt key or another vehicle's file is
    rejected naming the field:

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True, eq=False)
    ... class Ball(VehicleParams):
    ...     VEHICLE_TYPE = "ball"
    ...     LAYOUT = ("mass", "radius")
    ...     mass: float = spec_field("vehicle", "kg", positive)
    ...     radius: float = spec_field("vehicle", "m", positive, default=0.1)
    ...
    ...     def named_values(self):
    ...         return {"mass": self.mass, "radius": self.radius}
    >>> ball = Ball.from_dict({"vehicle": {"type": "ball", "mass_kg": 0.5}})
    >>> ball.vector().tolist(), ball.to_dict()
    ([0.5, 0.1], {'vehicle': {'type': 'ball', 'mass_kg': 0.5, 'radius_m': 0.1}})
    >>> Ball.from_dict(ball.to_dict()) == ball
    True
    >>> ball.replace(mass=-1.0)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass_kg: must be > 0 (got -1)
    >>> Ball.from_dict({"vehicle": {"mass": 0.5}})
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.mass: is not a known field (known: ...)
    >>> Ball.from_dict({"vehicle": {"type": "omav", "mass_kg": 0.5}})
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: vehicle.type: must be 'ball' for this command ...
    """

    VEHICLE_TYPE: ClassVar[str] = ""
    REFERENCE_FILE: ClassVar[str] = ""
    LAYOUT: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = DICT_SOURCE) -> Self:
        """Validate a parsed file; its ``vehicle.type``, if given, must be this type's."""
        vehicle = data.get("vehicle") if isinstance(data, Mapping) else None
        if not isinstance(vehicle, Mapping):
            raise ParameterError("vehicle", "must be a TOML table ([vehicle])")
        kind = vehicle.get("type", cls.VEHICLE_TYPE)
        if kind != cls.VEHICLE_TYPE:
            raise ParameterError(
                "vehicle.type",
                f"must be {cls.VEHICLE_TYPE!r} for this command (the file describes {kind!r})",
            )
        data = {**data, "vehicle": {k: v for k, v in vehicle.items() if k != "type"}}
        return super().from_dict(data, source)

    def to_dict(self) -> dict[str, Any]:
        """The file representation, with ``vehicle.type`` first."""
        out = super().to_dict()
        out["vehicle"] = {"type": self.VEHICLE_TYPE, **out.get("vehicle", {})}
        return out

    @classmethod
    def reference(cls) -> Self:
        """The shipped reference vehicle."""
        resource = resources.files("omnispin.toolbox.data").joinpath(cls.REFERENCE_FILE)
        with resources.as_file(resource) as path:
            return cls.from_toml(path)

    @classmethod
    def reference_text(cls) -> str:
        """The shipped reference vehicle's file as it is, with the comments on each value.

        Examples
        --------
        >>> from omnispin.toolbox.omav import OmavParams
        >>> text = OmavParams.reference_text()
        >>> text.startswith("# Reference Omav"), 'type = "omav"' in text
        (True, True)
        """
        resource = resources.files("omnispin.toolbox.data").joinpath(cls.REFERENCE_FILE)
        return resource.read_text(encoding="utf-8")

    def named_values(self) -> dict[str, float]:
        """Every entry of the symbolic parameter vector by its :attr:`LAYOUT` name."""
        raise NotImplementedError

    def vector(self) -> np.ndarray:
        """The numeric parameter vector in the layout :attr:`LAYOUT`."""
        values = self.named_values()
        return np.array([values[name] for name in self.LAYOUT], dtype=float)
