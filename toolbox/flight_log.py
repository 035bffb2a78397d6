"""Flight logs as CSV files: a row per sample, a named column per entry, units in the names.

Both vehicles' logs (:meth:`omnispin.toolbox.omav.SimulationLog.write_csv`,
:meth:`omnispin.toolbox.monospinner.Trajectories.write_csv`) are written by
:func:`write_columns` and read back by :func:`read_columns`: a first comment line
``# omnispin flight log {...}`` with the log's facts as JSON (vehicle, whether it diverged,
...), a header of column names and the values as the shortest decimals that read back
exactly (Python's ``repr``), so a log read back is the log written. Any CSV reader takes
the file once it skips the first, ``#`` line (``pandas.read_csv(path, comment="#")``).

Column names are the thesis's vector entries with their unit appended (``p_x_m``,
``omega_x_rad_s``, ``f_1u_N``); :func:`entry_columns` builds them from a
:class:`~omnispin.symbolic.layout.Layout`.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.layout import Layout

__all__ = [
    "AXES",
    "LOG_MARKER",
    "QUATERNION",
    "entry_columns",
    "numbers",
    "read_columns",
    "write_columns",
]

#: The first line of a flight log starts with this, the log's facts as JSON after it.
LOG_MARKER = "# omnispin flight log "
#: Component names of vectors of three (inertial or body axes) and of quaternions.
AXES = ("x", "y", "z")
QUATERNION = ("w", "x", "y", "z")


def entry_columns(
    layout: Layout, prefix: str = "", *, components: Mapping[str, Sequence[str]] | None = None,
    units: Mapping[str, str] | None = None,
) -> list[str]:
    """The column names of a vector laid out as ``layout``: ``PREFIX ENTRY _COMPONENT _UNIT``.

    An entry of width 3 takes the components ``x, y, z``, of width 4 ``w, x, y, z``, a
    scalar none, any other width ``1, 2, ...``, unless ``components`` names them; ``units``
    gives each entry's unit (none: no suffix).

    Examples
    --------
    >>> state = Layout(("p", 3), ("q", 4), "f_P")
    >>> entry_columns(state, units={"p": "m", "f_P": "N"})
    ['p_x_m', 'p_y_m', 'p_z_m', 'q_w', 'q_x', 'q_y', 'q_z', 'f_P_N']
    >>> entry_columns(Layout(("F", 2)), "cmd_", components={"F": ("1u", "1l")}, units={"F": "N"})
    ['cmd_F_1u_N', 'cmd_F_1l_N']
    """
    components, units = components or {}, units or {}
    names = []
    for entry in layout.names:
        width = layout.width(entry)
        parts = components.get(entry) or (
            () if width == 1 else AXES if width == 3 else QUATERNION if width == 4
            else tuple(str(i + 1) for i in range(width)))  # fmt: skip
        if width > 1 and len(parts) != width:
            raise ValueError(f"entry {entry!r} has {width} components, {len(parts)} names given")
        unit = f"_{units[entry]}" if units.get(entry) else ""
        names += [f"{prefix}{entry}{unit}"] if width == 1 else [
            f"{prefix}{entry}_{part}{unit}" for part in parts]  # fmt: skip
    return names


def write_columns(
    path: str | Path, columns: Mapping[str, np.ndarray | Sequence[str]], facts: Mapping[str, Any]
) -> Path:
    """Write equally long columns (numbers or strings) as a flight log; returns ``path``.

    Non-finite numbers are written ``nan``, ``inf``, ``-inf`` (what Python, NumPy and pandas
    read). ``facts`` must be JSON.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_columns(f"{folder}/log.csv", {"t_s": np.array([0.0, 0.1]),
    ...                          "status": ["ok", "saturated"]}, {"vehicle": "omav"})
    ...     print(path.read_text(), end="")
    ...     columns, facts = read_columns(path)
    # omnispin flight log {"vehicle": "omav"}
    t_s,status
    0.0,ok
    0.1,saturated
    >>> columns["t_s"].tolist(), columns["status"], facts
    ([0.0, 0.1], ['ok', 'saturated'], {'vehicle': 'omav'})
    """
    lengths = {len(values) for values in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of unequal lengths {sorted(lengths)}")
    path = Path(path)
    text = [[v if isinstance(v, str) else repr(float(v)) for v in values]
            for values in columns.values()]  # fmt: skip
    with path.open("w", newline="") as stream:
        stream.write(LOG_MARKER + json.dumps(dict(facts)) + "\n")
        writer = csv.writer(stream)
        writer.writerow(columns)
        writer.writerows(zip(*text, strict=True))
    return path


def read_columns(
    path: str | Path, *, require_facts: bool = True, log_format: tuple[str, str] | None = None,
    required: Sequence[str] = (),
) -> tuple[dict[str, np.ndarray | list[str]], dict[str, Any]]:
    """The columns and facts of a flight log of :func:`write_columns`.

    A column of numbers comes back as a float array, any other as a list of strings. With
    ``require_facts=False`` any CSV with a header is read (a log of another program): the
    facts line is optional (``{}`` without), further ``#`` lines are skipped.
    ``log_format = (format, what)`` requires the facts' ``format`` (``what`` names it in the
    error, e.g. ``"an Omav flight log"``); ``required`` names columns the file must have.

    Raises
    ------
    ParameterError
        Naming the file when it cannot be read or is not a flight log.
    """
    path = Path(path)
    try:  # utf-8-sig: a spreadsheet's byte order mark is no part of the header
        with path.open(newline="", encoding="utf-8-sig") as stream:
            first = stream.readline()
            rest = list(csv.reader(stream))
    except OSError as exc:
        raise ParameterError(str(path), f"cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ParameterError(str(path), "must be a text (UTF-8) CSV file") from None
    facts: dict[str, Any] = {}
    if first.startswith(LOG_MARKER):
        try:
            facts = json.loads(first[len(LOG_MARKER):])
        except json.JSONDecodeError:
            raise ParameterError(str(path), "has no JSON after the flight log's marker") from None
    elif require_facts:
        raise ParameterError(str(path), f"is not a flight log (its first line must start "
                                        f"with {LOG_MARKER.strip()!r})")  # fmt: skip
    else:
        rest = list(csv.reader([first])) + rest
    # rows of the csv module (quoted commas and line breaks kept); blank and # lines skipped
    rows = [row for row in rest if row and any(row) and not row[0].startswith("#")]
    if not rows:
        raise ParameterError(str(path), "has no header")
    header, body = [name.strip() for name in rows[0]], rows[1:]
    for k, row in enumerate(body):
        if len(row) != len(header):
            raise ParameterError(f"{path}: row {k + 1}", f"must have the header's {len(header)} "
                                                         f"values (got {len(row)})")  # fmt: skip
    if log_format is not None and facts.get("format") != log_format[0]:
        raise ParameterError(str(path), f"is not {log_format[1]} (format {log_format[0]!r}, "
                                        f"got {facts.get('format')!r})")  # fmt: skip
    missing = [name for name in required if name not in header]
    if missing:
        raise ParameterError(str(path), f"lacks the columns {', '.join(missing)}")
    columns: dict[str, np.ndarray | list[str]] = {}
    for j, name in enumerate(header):
        values = [row[j] for row in body]
        try:
            columns[name] = np.array([float(v) for v in values])
        except ValueError:
            columns[name] = values
    return columns, facts


def numbers(
    columns: Mapping[str, np.ndarray | list[str]], name: str, path: str | Path
) -> np.ndarray:
    """The column ``name`` of :func:`read_columns`'s ``columns`` as numbers.

    Raises
    ------
    ParameterError
        ``PATH: row K`` and ``column NAME must be a number`` for its first row that is not.

    Examples
    --------
    >>> numbers({"t_s": ["0", "0.1", "x"]}, "t_s", "log.csv")
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: log.csv: row 3: column t_s must be a number (got 'x')
    """
    values = columns[name]
    if isinstance(values, np.ndarray):
        return values
    for k, value in enumerate(values):
        try:
            float(value)
        except ValueError:
            raise ParameterError(f"{path}: row {k + 1}", f"column {name} must be a number "
                                                         f"(got {value!r})") from None  # fmt: skip
    return np.array([float(v) for v in values])
