"""Numeric CSV tables with per-row checks, shared by every dataset reader.

Why one module: all three datasets keep their IMU and ground truth in plain
numeric CSVs, and every reader must treat a bad row the same way: name the
file and line, say what is wrong (wrong column count, not a number, NaN,
time going backwards), skip only that row in lenient mode and stop in strict
mode. Stamps stay Python integers until the reader converts them, because
nanosecond stamps do not fit a float64 exactly.

Writing uses ``repr`` of each float: the shortest text that reads back to the
same double, so the writers' CSVs round-trip bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from .base import DatasetError, InputReport


@dataclass(frozen=True)
class CsvRows:
    """The good rows of a numeric CSV table."""

    lines: NDArray[np.int64]  # 1-based line number of each kept row in the file
    ints: NDArray[np.int64]  # (n, len(int_columns)): the exact integer columns
    values: NDArray[np.float64]  # (n, n_columns): every column as float

    def __len__(self) -> int:
        return int(self.lines.shape[0])


def read_rows(
    path: Path,
    columns: Sequence[str],
    report: InputReport,
    *,
    header: bool,
    int_columns: Sequence[int] = (),
    time_column: int | None = 0,
    delimiter: str | None = ",",
) -> CsvRows:
    """Parse a comma-separated numeric table.

    ``columns`` names the expected columns (their number is checked on every
    row; with ``header`` the first line must list exactly these names).
    ``int_columns`` are parsed as exact integers (stamps). ``time_column``
    must strictly increase from one kept row to the next. ``delimiter`` None
    splits on white space (Oxford's ``radar.timestamps``).

    A file that is missing, unreadable, has a wrong header or no good row
    raises :class:`DatasetError`; a bad row goes to ``report`` (which raises
    in strict mode) and is skipped.
    """
    text = _read_text(path)
    lines = text.splitlines()
    first = 0
    if header:
        if not lines:
            raise DatasetError(f"{path}: empty file (expected a header line {','.join(columns)})")
        names = [name.strip() for name in lines[0].split(delimiter)]
        if names != list(columns):
            raise DatasetError(f"{path}: line 1: unexpected header {lines[0].strip()!r}, expected {','.join(columns)!r}")
        first = 1
    clean = _clean_table(lines[first:], first, columns, int_columns, time_column, delimiter)
    if clean is not None:
        return clean
    kept_lines: list[int] = []
    kept_ints: list[list[int]] = []
    kept_values: list[list[float]] = []
    last_time: float | int | None = None
    for index in range(first, len(lines)):
        line = lines[index].strip()
        if not line:
            continue
        number = index + 1
        parsed = _parse_row(path, number, line.split(delimiter), columns, int_columns, report)
        if parsed is None:
            continue
        ints, values = parsed
        if time_column is not None:
            now = ints[list(int_columns).index(time_column)] if time_column in int_columns else values[time_column]
            if last_time is not None and now <= last_time:
                report.problem(f"{path}: line {number}: {columns[time_column]} {now} does not come after the previous row's {last_time}")
                continue
            last_time = now
        kept_lines.append(number)
        kept_ints.append(ints)
        kept_values.append(values)
    if not kept_lines:
        raise DatasetError(f"{path}: no valid data rows")
    return CsvRows(
        np.asarray(kept_lines, np.int64),
        np.asarray(kept_ints, np.int64).reshape(len(kept_lines), len(int_columns)),
        np.asarray(kept_values, np.float64),
    )


def _clean_table(
    body: list[str],
    first: int,
    columns: Sequence[str],
    int_columns: Sequence[int],
    time_column: int | None,
    delimiter: str | None,
) -> CsvRows | None:
    """The whole table at numpy speed when every row is good (the usual case);
    ``None`` sends the file through the row-by-row checks, which name the bad line."""
    if not body or any(not line.strip() for line in body):
        return None
    try:
        values = np.loadtxt(body, delimiter=delimiter, dtype=np.float64, ndmin=2, comments=None)
        ints = (
            np.loadtxt(body, delimiter=delimiter, dtype=np.int64, ndmin=2, comments=None, usecols=tuple(int_columns))
            if int_columns
            else np.zeros((len(body), 0), np.int64)
        )
    except ValueError:
        return None
    if values.shape != (len(body), len(columns)) or not np.all(np.isfinite(values)):
        return None
    if time_column is not None:
        times = ints[:, list(int_columns).index(time_column)] if time_column in int_columns else values[:, time_column]
        if np.any(np.diff(times) <= 0):
            return None
    return CsvRows(np.arange(first + 1, first + 1 + len(body), dtype=np.int64), ints, values)


def read_rows_or_report(
    path: Path,
    columns: Sequence[str],
    report: InputReport,
    *,
    header: bool,
    int_columns: Sequence[int] = (),
    time_column: int | None = 0,
    delimiter: str | None = ",",
) -> CsvRows | None:
    """:func:`read_rows` for an optional stream: a file-level problem is
    reported (raised in strict mode) and gives ``None`` instead of an error."""
    try:
        return read_rows(path, columns, report, header=header, int_columns=int_columns, time_column=time_column, delimiter=delimiter)
    except DatasetError as err:
        report.problem(str(err))
        return None


def count_columns(path: Path) -> int:
    """Number of comma-separated fields on the first non-empty line (to tell
    file generations apart, e.g. MulRan's 8- and 17-column IMU files)."""
    for line in _read_text(path).splitlines():
        if line.strip():
            return len(line.split(","))
    raise DatasetError(f"{path}: empty file")


def format_row(values: Iterable[object]) -> str:
    """One CSV line; floats as ``repr`` (exact round trip), ints as digits."""
    return ",".join(repr(float(v)) if isinstance(v, (float, np.floating)) else str(int(v)) for v in values)  # type: ignore[call-overload]


def write_rows(path: Path, rows: Iterable[Iterable[object]], header: Sequence[str] | None = None) -> None:
    """Write a numeric table (creating the folder)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    out = [",".join(header)] if header is not None else []
    out.extend(format_row(row) for row in rows)
    path.write_text("\n".join(out) + "\n")


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except FileNotFoundError:
        raise DatasetError(f"{path}: file not found") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a text file") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read ({err.strerror})") from None


def _parse_row(
    path: Path, number: int, fields: list[str], columns: Sequence[str], int_columns: Sequence[int], report: InputReport
) -> tuple[list[int], list[float]] | None:
    if len(fields) != len(columns):
        report.problem(f"{path}: line {number}: expected {len(columns)} columns, got {len(fields)}")
        return None
    values: list[float] = []
    for name, field in zip(columns, fields):
        try:
            value = float(field)
        except ValueError:
            report.problem(f"{path}: line {number}: column {name} is not a number ({field.strip()!r})")
            return None
        if not np.isfinite(value):
            report.problem(f"{path}: line {number}: column {name} is {field.strip()}")
            return None
        values.append(value)
    ints: list[int] = []
    for column in int_columns:
        try:
            ints.append(int(fields[column]))
        except ValueError:
            report.problem(f"{path}: line {number}: column {columns[column]} is not an integer stamp ({fields[column].strip()!r})")
            return None
    return ints, values
