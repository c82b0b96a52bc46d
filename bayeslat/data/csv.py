"""CSV flight-data files: one row per sample, read exactly as written.

A header row names at least ``t, beta, p, r, phi, ay, dr, da`` (s, rad, rad/s, rad/s, rad,
g, rad, rad), or other columns mapped to these channels; further columns are kept in
:attr:`~bayeslat.data.record.FlightData.extra`. Leading comment lines ``# key: value`` are
metadata; ``# units: beta=deg, p=deg/s`` declares units, converted on reading. The
delimiter is a comma, semicolon, tab or blanks, whichever splits the header and the first
row alike.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Mapping

import numpy as np

from bayeslat.atomic import atomic_write
from bayeslat.data.channels import parse_assignments, to_channels
from bayeslat.data.record import (MIN_SAMPLES, REQUIRED_COLUMNS, UNITS, FlightData, check_file,
                                  check_structure, one_line, printable, read_bytes,
                                  validate)
from bayeslat.errors import DataError

#: delimiters tried, in this order, before blanks; with their names for messages
_DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab"}


def read_csv(path: str | Path, *, columns: Mapping[str, str] | str | None = None,
             units: Mapping[str, str] | str | None = None) -> FlightData:
    """Read a CSV flight-data file and validate it.

    Leading lines ``# key: value`` become metadata: a value that parses as a number is a
    float, anything else a string (comment lines without a colon are ignored). Lines
    ``# units: CHANNEL=UNIT, ...`` declare the units of channels (several such lines add
    up); ``units`` overrides them channel by channel. Declared units are converted to the
    package's (see :mod:`bayeslat.data.channels`) and recorded as metadata
    ``source_units``; ``units`` leaves the metadata, so a written copy reads back
    unchanged. The header row names the columns; each channel is the column ``columns``
    maps it to, else the column of its name (ignoring case if no column has it exactly);
    the other columns go to ``extra`` and must hold numbers too.

    Parameters
    ----------
    path : str or Path
        The file.
    columns : mapping or str, optional
        Channel -> column, e.g. ``{"beta": "Beta_deg"}`` or ``"beta=Beta_deg, p=P_dps"``.
    units : mapping or str, optional
        Channel -> unit, e.g. ``"beta=deg, p=deg/s, ay=m/s2"``.

    Returns
    -------
    FlightData
        With ``source`` set to ``str(path)``.

    Raises
    ------
    DataError
        If the file is missing, a directory, unreadable, empty or not UTF-8, a row is
        ragged or truncated, a column is missing, duplicated or holds text, a unit or
        mapping is not understood, or :func:`validate` fails.
    """
    columns = parse_assignments(columns, "--columns")
    units = parse_assignments(units, "--units")
    path = check_file(path)
    source = str(path)
    raw = read_bytes(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"{source}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                        f"{exc.start}); expected a UTF-8 CSV file") from None
    nul = text.find("\0")
    if nul >= 0:
        raise DataError(f"{source}: NUL byte on line {text.count(chr(10), 0, nul) + 1}; expected a "
                        "UTF-8 text file (this looks binary, or UTF-16)")
    lines = text.splitlines()
    expected = ", ".join(REQUIRED_COLUMNS)
    if not text.strip():
        raise DataError(f"{source}: file is empty; expected a header row with columns {expected}")
    metadata, header = _parse_comments(lines)
    if header is None:
        raise DataError(f"{source}: only comment lines, no header row; expected a header row "
                        f"with columns {expected}")
    body = lines[header + 1:]
    while body and not body[-1].strip():
        body.pop()
    delimiter = _delimiter(lines[header], body[0] if body else "")
    names = [name.strip() for name in _csv_rows([lines[header]], source, header, delimiter)[0]]
    if len(names) == 1 and names[0].lower() != "t":
        raise DataError(f"{source}: column 't' is missing: the header is one column "
                        f"'{printable(names[0][:40])}' (found: no delimiter); expected columns "
                        f"{expected} separated by commas, semicolons, tabs or blanks")
    _check_names(names, source)
    if not body:
        raise DataError(f"{source}: header only, no data rows; expected at least {MIN_SAMPLES} "
                        f"rows of {expected}")
    rows = _csv_rows(body, source, header + 1, delimiter)
    for k, row in enumerate(rows):
        if len(row) != len(names):
            raise DataError(f"{source}: row {k + 1} (line {header + k + 2}): {len(row)} fields, "
                            f"expected {len(names)} ({', '.join(map(printable, names))}); truncated "
                            f"or ragged row (fields split by {_delimiter_name(delimiter)})")
    if not text.rstrip(" \t").endswith(("\n", "\r")):
        # a cut inside the last number would leave a plausible but wrong value
        raise DataError(f"{source}: row {len(rows)} (line {header + len(rows) + 1}) does not end "
                        "with a line break; the file looks truncated (expected every row, the "
                        "last one too, to end with a newline: add one if the file is complete)")
    table = _to_numbers(rows, names, source, delimiter)
    declared = "'# units:' line"
    file_units = parse_assignments(str(metadata.pop("units", "")), f"{source}: {declared}")
    if units:
        declared = "--units" if not file_units else f"{declared} and --units"
    channels, provenance = to_channels(names, [table[:, j] for j in range(len(names))], source,
                                       columns=columns, units={**file_units, **units},
                                       declared=declared)
    data = FlightData.from_columns(channels, {**metadata, **provenance}, source)
    validate(data, source)
    return data


def write_csv(data: FlightData, path: str | Path, *, force: bool = False) -> Path:
    """Write ``data`` as CSV: metadata comment lines, a header row, one row per sample.

    Numbers are written with ``repr`` so they read back exactly. Metadata values are
    written as text; on reading, those that parse as numbers come back as floats.

    Parameters
    ----------
    data : FlightData
        The maneuver.
    path : str or Path
        The file to write (atomically, see :func:`bayeslat.atomic.atomic_write`).
    force : bool
        Whether an existing file may be overwritten.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    DataError
        If a metadata key or value cannot be written as a ``# key: value`` line, or the
        arrays do not fit together.
    OutputExistsError
        If ``path`` exists and ``force`` is false.
    """
    check_structure(data, data.source)
    comments = [f"# {key}: {_format_metadata(key, value, path)}\n" for key, value in data.metadata.items()]
    columns = data.columns()
    table = np.column_stack(list(columns.values()))

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            handle.writelines(comments)
            csv.writer(handle, lineterminator="\n").writerow(columns)
            handle.writelines(",".join(map(repr, row)) + "\n" for row in table.tolist())

    return atomic_write(path, write, force=force)


def _parse_comments(lines: list[str]) -> tuple[dict[str, object], int | None]:
    """Metadata from the leading comment lines, and the index of the header line."""
    metadata: dict[str, object] = {}
    for index, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if not stripped.startswith("#"):
            return metadata, index
        key, colon, value = stripped[1:].partition(":")
        key = key.strip()
        if colon and key == "units" and key in metadata:
            metadata[key] = f"{metadata[key]}, {value.strip()}"
        elif colon and key:
            metadata[key] = _metadata_value(value.strip())
    return metadata, None


def _metadata_value(text: str) -> object:
    try:
        return float(text)
    except ValueError:
        return text


def _format_metadata(key: object, value: object, path: str | Path) -> str:
    if not isinstance(key, str) or not key.strip() or any(c in key for c in ":\r\n") or key != key.strip():
        raise DataError(f"{path}: metadata key {key!r} cannot be written; expected a name without "
                        "':', line breaks or surrounding spaces")
    if isinstance(value, (bool, np.bool_)):
        text = str(bool(value))
    elif isinstance(value, (int, np.integer)):
        text = str(int(value))
    elif isinstance(value, (float, np.floating)):
        text = repr(float(value))
    else:
        text = str(value)
    if "\n" in text or "\r" in text:
        raise DataError(f"{path}: metadata '{key}' value {text!r} has a line break; expected one line")
    return text


def _check_names(names: list[str], source: str) -> None:
    seen: dict[str, int] = {}
    for j, name in enumerate(names):
        if not name:
            raise DataError(f"{source}: header column {j + 1} has no name; expected a name such as "
                            f"{', '.join(REQUIRED_COLUMNS)}")
        if name in seen:
            raise DataError(f"{source}: column '{printable(name)}' appears twice in the header (columns "
                            f"{seen[name] + 1} and {j + 1}); expected unique column names")
        seen[name] = j


def _delimiter(header: str, first_row: str) -> str | None:
    """The first delimiter splitting the header into several fields and the first row into
    as many; else the first splitting the header; else blanks (None)."""
    splits = [d for d in _DELIMITERS if len(_fields(header, d)) > 1]
    for d in splits:
        if len(_fields(header, d)) == len(_fields(first_row, d)):
            return d
    if splits and (len(header.split()) <= 1 or len(header.split()) != len(first_row.split())):
        return splits[0]
    return None if len(header.split()) > 1 else ","


def _fields(line: str, delimiter: str) -> list[str]:
    try:
        return next(csv.reader([line], delimiter=delimiter), [])
    except csv.Error:
        return []


def _delimiter_name(delimiter: str | None) -> str:
    return "blanks" if delimiter is None else f"{_DELIMITERS[delimiter]}s"


def _csv_rows(lines: list[str], source: str, first_line: int,
              delimiter: str | None = ",") -> list[list[str]]:
    if delimiter is None:
        return [line.split() for line in lines]
    reader = csv.reader(lines, strict=True, delimiter=delimiter)
    try:
        return list(reader)
    except csv.Error as exc:
        raise DataError(f"{source}: line {first_line + reader.line_num}: {exc} (an unmatched "
                        f"quote?); expected plain numbers separated by "
                        f"{_delimiter_name(delimiter)}") from None


def _to_numbers(rows: list[list[str]], names: list[str], source: str,
                delimiter: str | None = ",") -> np.ndarray:
    # float() reads '1_000' as 1000: no CSV writer means that, so such a cell is refused
    if not any("_" in cell for row in rows for cell in row):
        try:
            return np.array(rows, dtype=float)
        except ValueError:
            pass
    # Slow path, only to say which cell is at fault.
    table = np.empty((len(rows), len(names)))
    for k, row in enumerate(rows):
        for j, cell in enumerate(row):
            try:
                if "_" in cell:
                    raise ValueError(cell)
                table[k, j] = float(cell)
            except ValueError:
                name = names[j]
                unit = f" in {UNITS[name]}" if name in UNITS else ""
                what = "empty value" if not cell.strip() else f"{cell.strip()[:40]!r} is not a number"
                comma = (" with '.' as the decimal point" if delimiter != "," and "," in cell
                         else "")
                raise DataError(f"{source}: column '{printable(name)}' row {k + 1}: {what}; "
                                f"expected a number{unit}{comma}") from None
    return table
