"""Flight data: one lateral maneuver in time, with its metadata, and its files.

Files (docs/interfaces.md):

- CSV, one row per sample, a header row with at least ``t, beta, p, r, phi, ay, dr, da``
  (s, rad, rad/s, rad/s, rad, g, rad, rad); further columns are kept in
  :attr:`FlightData.extra`. Leading comment lines ``# key: value`` are metadata.
- netCDF (xarray, h5netcdf): the same names as variables on a ``t`` dimension, each with a
  ``units`` attribute; metadata as global attributes.
- SIDPAC ``.mat`` files of the NASA Twin Otter (:func:`load_twin_otter`).

Every reader ends with :func:`validate`, so whatever comes in has passed the same checks.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from bayeslat.aircraft import FT, LBF, SLUG, Aircraft, parse_aircraft
from bayeslat.atomic import atomic_write
from bayeslat.errors import AircraftError, DataError

OUTPUT_NAMES = ("beta", "p", "r", "phi", "ay")
INPUT_NAMES = ("dr", "da")
UNITS = {"t": "s", "beta": "rad", "p": "rad/s", "r": "rad/s", "phi": "rad", "ay": "g",
         "dr": "rad", "da": "rad"}
#: Columns every flight-data file must have, in the order they are written.
REQUIRED_COLUMNS = ("t", *OUTPUT_NAMES, *INPUT_NAMES)

#: Shortest record accepted, in s.
MIN_DURATION_S = 2.0
#: Fewest samples accepted.
MIN_SAMPLES = 20
#: Every time step must lie within this fraction of the median step.
UNIFORM_TOLERANCE = 0.01

# column -> (largest plausible magnitude in UNITS, what a larger value suggests, the
# magnitude up to which that suggestion is believable).
_PLAUSIBLE = {
    "beta": (1.0, "degrees", 360.0),
    "phi": (math.pi, "degrees", 360.0),
    "p": (10.0, "deg/s", 3600.0),
    "r": (10.0, "deg/s", 3600.0),
    "ay": (10.0, "ft/s^2 or m/s^2", 330.0),
    "dr": (1.0, "degrees", 360.0),
    "da": (1.0, "degrees", 360.0),
}

_SUFFIXES = ".csv, .nc or .mat"


@dataclass(frozen=True)
class FlightData:
    """A lateral maneuver: time, outputs z = [beta, p, r, phi, ay], inputs u = [dr, da].

    Units: s, rad, rad/s, rad/s, rad, g, rad, rad. ``metadata`` holds key/value pairs
    (aircraft name, flight condition, seed...), ``extra`` any further channels kept from
    the file, ``source`` where the data came from (a path or a description).
    """

    t: np.ndarray
    outputs: np.ndarray
    inputs: np.ndarray
    metadata: Mapping[str, object] = field(default_factory=dict)
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)
    source: str = "<memory>"

    @classmethod
    def from_columns(cls, columns: Mapping[str, np.ndarray],
                     metadata: Mapping[str, object] | None = None,
                     source: str = "<memory>") -> "FlightData":
        """Build from named columns: the required ones and any extra channels.

        Parameters
        ----------
        columns : mapping of str to array
            At least ``t, beta, p, r, phi, ay, dr, da``; the others go to ``extra`` in
            their order.
        metadata : mapping, optional
            Key/value pairs kept with the data.
        source : str
            Where the data came from, used in error messages.

        Raises
        ------
        DataError
            If a required column is missing.
        """
        _require_columns(list(columns), source)

        def column(name: str) -> np.ndarray:
            return np.asarray(columns[name], dtype=float)

        return cls(
            t=column("t"),
            outputs=np.column_stack([column(n) for n in OUTPUT_NAMES]),
            inputs=np.column_stack([column(n) for n in INPUT_NAMES]),
            metadata=MappingProxyType(dict(metadata or {})),
            extra=MappingProxyType({n: column(n) for n in columns if n not in REQUIRED_COLUMNS}),
            source=source,
        )

    def columns(self) -> dict[str, np.ndarray]:
        """All channels by name: the required columns in file order, then ``extra``."""
        return {name: self.channel(name) for name in (*REQUIRED_COLUMNS, *self.extra)}

    @property
    def dt(self) -> float:
        """Sample interval in s."""
        return float(np.mean(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Record length T = t[-1] - t[0] in s."""
        return float(self.t[-1] - self.t[0])

    def channel(self, name: str) -> np.ndarray:
        """One channel by name (an output, an input, ``t`` or an extra column)."""
        if name == "t":
            return self.t
        if name in OUTPUT_NAMES:
            return self.outputs[:, OUTPUT_NAMES.index(name)]
        if name in INPUT_NAMES:
            return self.inputs[:, INPUT_NAMES.index(name)]
        return self.extra[name]


# ---------------------------------------------------------------------------- validation

def validate(data: FlightData, source: str | None = None) -> None:
    """Check that ``data`` is a usable maneuver; raise :class:`DataError` otherwise.

    The checks, in order: array shapes agree; at least ``MIN_SAMPLES`` (20) samples;
    every value of the required columns finite (extra columns may hold NaN); no output
    channel constant (a dead or missing sensor, which the fit would otherwise try to
    explain as a response; a constant input is fine: that input was not used); time
    strictly increasing, without repeated stamps; at least ``MIN_DURATION_S`` (2.0 s) of
    data; uniform sampling, meaning every step within ``UNIFORM_TOLERANCE`` (1 %) of the
    median step; plausible magnitudes for the units (|beta|, |dr|, |da| <= 1 rad,
    |phi| <= pi, |p|, |r| <= 10 rad/s, |ay| <= 10 g), which catches degrees given for
    radians.

    Parameters
    ----------
    data : FlightData
        The maneuver to check.
    source : str, optional
        Name used in messages; ``data.source`` by default.

    Raises
    ------
    DataError
        On the first failed check, with a one-line message naming the source, the column
        and, where it applies, the 1-based data row and the value.
    """
    source = data.source if source is None else source
    _check_structure(data, source)
    n = data.t.size
    if n < MIN_SAMPLES:
        raise DataError(f"{source}: column 't': {n} samples; expected at least {MIN_SAMPLES}")
    for name in REQUIRED_COLUMNS:
        values = data.channel(name)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = bad[0]
            raise DataError(f"{source}: column '{name}' row {row + 1}: value {values[row]}; "
                            f"expected a finite number in {UNITS[name]}")
    for name in OUTPUT_NAMES:
        values = data.channel(name)
        if np.all(values == values[0]):
            raise DataError(f"{source}: column '{name}' is constant ({values[0]:g} {UNITS[name]} "
                            f"in all {n} rows); expected a measured response (a dead or "
                            "missing sensor?)")
    _check_time(data.t, source)
    for name, (limit, suggests, believable) in _PLAUSIBLE.items():
        values = data.channel(name)
        bad = np.flatnonzero(np.abs(values) > limit)
        if bad.size:
            row = bad[0]
            value = values[row]
            unit = UNITS[name]
            hint = (f"looks like {suggests}; expected {unit}" if abs(value) <= believable
                    else f"expected {unit}")
            raise DataError(f"{source}: column '{name}' row {row + 1}: value {value:.6g} > "
                            f"{limit:g} {unit} in magnitude ({hint})")


def _check_time(t: np.ndarray, source: str) -> None:
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = bad[0]
        if step[k] == 0:
            what = f"repeated time stamp {t[k + 1]:.6g} s (as at row {k + 1})"
        else:
            what = f"time goes backwards ({t[k + 1]:.6g} s after {t[k]:.6g} s at row {k + 1})"
        raise DataError(f"{source}: column 't' row {k + 2}: {what}; expected strictly increasing time")
    duration = t[-1] - t[0]
    if duration < MIN_DURATION_S * (1 - 1e-9):
        raise DataError(f"{source}: column 't': record is {duration:.6g} s long ({t.size} rows); "
                        f"expected at least {MIN_DURATION_S:g} s")
    median = np.median(step)
    off = np.abs(step - median) > UNIFORM_TOLERANCE * median
    if off.any():
        k = np.flatnonzero(off)[0]
        raise DataError(f"{source}: column 't' row {k + 2}: step {step[k]:.6g} s differs from the "
                        f"median step {median:.6g} s by {abs(step[k] / median - 1):.1%}; expected "
                        f"uniform sampling (every step within {UNIFORM_TOLERANCE:.0%} of the median)")


def _check_structure(data: FlightData, source: str) -> None:
    n = np.shape(data.t)[0] if np.ndim(data.t) == 1 else -1
    if n < 0:
        raise DataError(f"{source}: column 't' has shape {np.shape(data.t)}; expected one dimension")
    for what, array, names in (("outputs", data.outputs, OUTPUT_NAMES), ("inputs", data.inputs, INPUT_NAMES)):
        if np.shape(array) != (n, len(names)):
            raise DataError(f"{source}: {what} have shape {np.shape(array)}; expected "
                            f"({n}, {len(names)}) for columns {', '.join(names)}")
    for name, values in data.extra.items():
        if not isinstance(name, str) or not name.strip() or name in REQUIRED_COLUMNS:
            raise DataError(f"{source}: extra column name {name!r}; expected a non-empty name "
                            f"other than {', '.join(REQUIRED_COLUMNS)}")
        if np.shape(values) != (n,):
            raise DataError(f"{source}: column '{name}' has shape {np.shape(values)}; expected ({n},)")


def _require_columns(names: list[str], source: str) -> None:
    for name in REQUIRED_COLUMNS:
        if name not in names:
            found = ", ".join(map(_shown, names[:12])) + (", ..." if len(names) > 12 else "")
            raise DataError(f"{source}: column '{name}' is missing; expected columns "
                            f"{', '.join(REQUIRED_COLUMNS)} (found: {found or 'none'})")


def _check_file(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path}: is a directory; expected a flight-data file ({_SUFFIXES})")
    if not path.exists():
        raise DataError(f"{path}: no such file; expected a flight-data file ({_SUFFIXES})")
    if not path.is_file():
        # a FIFO would block the read, a device might never end
        raise DataError(f"{path}: not a regular file (a FIFO, socket or device); expected a "
                        f"flight-data file ({_SUFFIXES})")
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({_one_line(exc)})") from None
    if size == 0:
        raise DataError(f"{path}: file is empty; expected a flight-data file with columns "
                        f"{', '.join(REQUIRED_COLUMNS)}")
    return path


def _shown(text: str) -> str:
    """``text`` as it may appear in a one-line message: control characters escaped."""
    return text if text.isprintable() else repr(text)[1:-1]


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# ------------------------------------------------------------------------------------ CSV

def read_csv(path: str | Path) -> FlightData:
    """Read a CSV flight-data file and validate it.

    Leading lines ``# key: value`` become metadata: a value that parses as a number is a
    float, anything else a string (comment lines without a colon are ignored). The header
    row names the columns; columns beyond the required ones go to ``extra`` and must hold
    numbers too.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    FlightData
        With ``source`` set to ``str(path)``.

    Raises
    ------
    DataError
        If the file is missing, a directory, unreadable, empty or not UTF-8, a row is
        ragged or truncated, a column is missing, duplicated or holds text, or
        :func:`validate` fails.
    """
    path = _check_file(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DataError(f"{source}: cannot read ({_one_line(exc)})") from None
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
    names = [name.strip() for name in _csv_rows([lines[header]], source, header)[0]]
    _check_names(names, source)
    body = lines[header + 1:]
    while body and not body[-1].strip():
        body.pop()
    if not body:
        raise DataError(f"{source}: header only, no data rows; expected at least {MIN_SAMPLES} "
                        f"rows of {expected}")
    rows = _csv_rows(body, source, header + 1)
    for k, row in enumerate(rows):
        if len(row) != len(names):
            raise DataError(f"{source}: row {k + 1} (line {header + k + 2}): {len(row)} fields, "
                            f"expected {len(names)} ({', '.join(map(_shown, names))}); truncated "
                            "or ragged row")
    if not text.rstrip(" \t").endswith(("\n", "\r")):
        # a cut inside the last number would leave a plausible but wrong value
        raise DataError(f"{source}: row {len(rows)} (line {header + len(rows) + 1}) does not end "
                        "with a line break; the file looks truncated (expected every row, the "
                        "last one too, to end with a newline: add one if the file is complete)")
    table = _to_numbers(rows, names, source)
    data = FlightData.from_columns({name: table[:, j] for j, name in enumerate(names)},
                                   metadata, source)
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
    _check_structure(data, data.source)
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
        if colon and key.strip():
            metadata[key.strip()] = _metadata_value(value.strip())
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
            raise DataError(f"{source}: column '{_shown(name)}' appears twice in the header (columns "
                            f"{seen[name] + 1} and {j + 1}); expected unique column names")
        seen[name] = j
    _require_columns(names, source)


def _csv_rows(lines: list[str], source: str, first_line: int) -> list[list[str]]:
    reader = csv.reader(lines, strict=True)
    try:
        return list(reader)
    except csv.Error as exc:
        raise DataError(f"{source}: line {first_line + reader.line_num}: {exc} (an unmatched "
                        "quote?); expected plain comma-separated numbers") from None


def _to_numbers(rows: list[list[str]], names: list[str], source: str) -> np.ndarray:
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
                raise DataError(f"{source}: column '{_shown(name)}' row {k + 1}: {what}; "
                                f"expected a number{unit}") from None
    return table


# --------------------------------------------------------------------------------- netCDF

def read_netcdf(path: str | Path) -> FlightData:
    """Read a netCDF flight-data file (xarray, h5netcdf engine) and validate it.

    Variables on the ``t`` dimension are the columns; a required column whose ``units``
    attribute disagrees with :data:`UNITS` is refused. Global attributes are the metadata
    (numbers as floats, text as strings).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    FlightData
        With ``source`` set to ``str(path)``.

    Raises
    ------
    DataError
        If the file is missing, a directory, empty or not netCDF, a column is missing,
        not numeric or in other units, or :func:`validate` fails.
    """
    import xarray as xr

    path = _check_file(path)
    source = str(path)
    try:
        with xr.open_dataset(path, engine="h5netcdf", decode_times=False,
                             decode_timedelta=False) as dataset:
            dataset.load()
    except Exception as exc:  # h5py/h5netcdf/xarray raise a variety of types for bad files
        raise DataError(f"{source}: not a readable netCDF file ({_one_line(exc)}); expected "
                        "a netCDF file written by bayeslat") from None
    for name in REQUIRED_COLUMNS:
        if name in dataset.variables and dataset[name].dims != ("t",):
            raise DataError(f"{source}: column '{name}' has dimensions {dataset[name].dims}; "
                            "expected ('t',)")
    names = [str(name) for name in dataset.variables if dataset[name].dims == ("t",)]
    _require_columns(names, source)
    columns = {}
    for name in names:
        variable = dataset[name]
        if not (np.issubdtype(variable.dtype, np.integer)
                or np.issubdtype(variable.dtype, np.floating)):
            raise DataError(f"{source}: column '{_shown(name)}' holds {variable.dtype}; expected "
                            "real numbers")
        units = variable.attrs.get("units")
        if name in UNITS and units is not None and not (isinstance(units, str)
                                                        and units == UNITS[name]):
            shown = _shown(units) if isinstance(units, str) else repr(units)
            raise DataError(f"{source}: column '{name}': units '{shown}'; expected '{UNITS[name]}'")
        columns[name] = np.asarray(variable.values, dtype=float)
    metadata = {str(key): _attribute_value(value) for key, value in dataset.attrs.items()}
    data = FlightData.from_columns(columns, metadata, source)
    validate(data, source)
    return data


def write_netcdf(data: FlightData, path: str | Path, *, force: bool = False) -> Path:
    """Write ``data`` as netCDF (xarray Dataset, h5netcdf engine).

    Each column is a variable on the ``t`` dimension, the required ones with a ``units``
    attribute; metadata become global attributes (booleans and other objects as text).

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
        If the arrays do not fit together.
    OutputExistsError
        If ``path`` exists and ``force`` is false.
    """
    import xarray as xr

    _check_structure(data, data.source)
    variables = {name: ("t", values, {"units": UNITS[name]} if name in UNITS else {})
                 for name, values in data.columns().items() if name != "t"}
    dataset = xr.Dataset(variables, coords={"t": ("t", data.t, {"units": UNITS["t"]})},
                         attrs={str(k): _attribute_for_file(v) for k, v in data.metadata.items()})
    return atomic_write(path, lambda tmp: dataset.to_netcdf(tmp, engine="h5netcdf"), force=force)


def _attribute_for_file(value: object) -> object:
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, float, np.integer, np.floating, str)):
        return value
    return str(value)


def _attribute_value(value: object) -> object:
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


# ------------------------------------------------------------------------------- dispatch

def read_flight_data(path: str | Path) -> FlightData:
    """Read a flight-data file, choosing the reader by suffix (.csv, .nc, .mat).

    ``.mat`` files are SIDPAC Twin Otter records (:func:`load_twin_otter`); their
    metadata carry the flight condition (see :func:`aircraft_from_flight_data`).

    Raises
    ------
    DataError
        If the file is missing, a directory, of unknown type, or its reader refuses it.
    """
    path = _check_file(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path)
    if suffix == ".nc":
        return read_netcdf(path)
    if suffix == ".mat":
        return load_twin_otter(path)[0]
    raise DataError(f"{path}: unknown file type '{suffix}'; expected {_SUFFIXES}")


def write_flight_data(data: FlightData, path: str | Path, force: bool = False) -> Path:
    """Write ``data`` as CSV or netCDF, choosing by the suffix of ``path`` (.csv, .nc).

    Raises
    ------
    DataError
        If the suffix is neither, or the writer refuses the data or path.
    OutputExistsError
        If ``path`` exists and ``force`` is false.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return write_csv(data, path, force=force)
    if suffix == ".nc":
        return write_netcdf(data, path, force=force)
    raise DataError(f"{path}: cannot write file type '{suffix}'; expected .csv or .nc")


# ----------------------------------------------------------------------------- Twin Otter

PSF = LBF / FT**2
_DEG = math.pi / 180.0

# metadata key -> (aircraft section, aircraft key, SI unit, SIDPAC column (1-based),
#                  channel, factor from the file's unit to SI)
_CONDITION = {
    "V_m_s": ("flight", "U", "m/s", 2, "airspeed", FT),
    "qbar_Pa": ("flight", "qbar", "Pa", 27, "dynamic pressure", PSF),
    "alpha0_rad": ("flight", "alpha0", "rad", 4, "alpha", _DEG),
    "theta0_rad": ("flight", "theta0", "rad", 9, "theta", _DEG),
    "mass_kg": ("mass", "mass", "kg", 48, "mass", SLUG),
    "Ixx_kg_m2": ("mass", "Ix", "kg*m^2", 49, "Ixx", SLUG * FT**2),
    "Izz_kg_m2": ("mass", "Iz", "kg*m^2", 51, "Izz", SLUG * FT**2),
    "Ixz_kg_m2": ("mass", "Ixz", "kg*m^2", 52, "Ixz", SLUG * FT**2),
    "S_m2": ("wing", "S", "m^2", 77, "S", FT**2),
    "b_m": ("wing", "b", "m", 78, "b", FT),
    "cbar_m": ("wing", "cbar", "m", 79, "cbar", FT),
}

# column (1-based) -> (SIDPAC label, SIDPAC unit) of every column read, checked on load.
_SIDPAC_LAYOUT = {
    1: ("time", "(sec)"), 2: ("V", "(fps)"), 3: ("beta", "(deg)"), 4: ("alpha", "(deg)"),
    5: ("p", "(dps)"), 7: ("r", "(dps)"), 8: ("phi", "(deg)"), 9: ("the", "(deg)"),
    12: ("ay", "(g)"), 15: ("ail", "(deg)"), 16: ("rdr", "(deg)"), 27: ("qbar", "(psf)"),
    48: ("mass", "(slug)"), 49: ("Ixx", "(slug-ft2)"), 51: ("Izz", "(slug-ft2)"),
    52: ("Ixz", "(slug-ft2)"), 62: ("CY", ""), 64: ("Cl", ""), 66: ("Cn", ""),
    71: ("phat", ""), 73: ("rhat", ""), 77: ("sarea", "(ft2)"), 78: ("bspan", "(ft)"),
    79: ("cbar", "(ft)"),
}


#: how the Twin Otter loader treats SIDPAC's aileron sign (metadata ``aileron_sign``)
AILERON_SIGN_NOTE = "bayeslat (SIDPAC aileron channel negated on load)"


def load_twin_otter(path: str | Path) -> tuple[FlightData, Aircraft]:
    """Load a SIDPAC Twin Otter ``.mat`` record and the airplane at its flight condition.

    Angles deg -> rad and rates deg/s -> rad/s; a_y stays in g; time starts at 0 (the
    clock time of the first sample is metadata ``t0_s``). The aileron channel is NEGATED on
    load: SIDPAC's positive aileron gives a negative rolling moment (its Clda = -0.233),
    bayeslat's gives a positive one (spec section 1, package-wide), so estimates of Clda,
    Cnda (and Cyda) come out with the opposite sign of SIDPAC's; metadata
    ``aileron_sign`` records it. ``extra`` holds ``airspeed_m_s``, ``qbar_Pa``,
    ``alpha_rad``, ``theta_rad``, the force/moment coefficients ``CY``, ``Cl``, ``Cn`` and
    the non-dimensional rates ``pb_2V``, ``rb_2V``. The flight condition (means over the
    record, SI) is in the metadata under the keys of ``_CONDITION`` (``V_m_s``,
    ``qbar_Pa``, ``alpha0_rad``, ...).

    Parameters
    ----------
    path : str or Path
        A SIDPAC flight-data file (``fdata`` samples x 90, column map in the data README).

    Returns
    -------
    FlightData, Aircraft
        The validated record, and the Twin Otter built by :func:`aircraft_from_flight_data`
        (derivatives not given; Cyp and Cyda fixed, as in the reference model).

    Raises
    ------
    DataError
        If the file is missing or not a SIDPAC record of this layout, or the data fail
        :func:`validate`.
    """
    import scipy.io

    path = _check_file(path)
    source = str(path)
    try:
        mat = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... for bad files
        raise DataError(f"{source}: not a readable MATLAB file ({_one_line(exc)}); expected a "
                        "SIDPAC flight-data .mat file") from None
    fdata = mat.get("fdata")
    if not isinstance(fdata, np.ndarray) or fdata.ndim != 2 or fdata.shape[1] < max(_SIDPAC_LAYOUT):
        raise DataError(f"{source}: no 'fdata' array of at least {max(_SIDPAC_LAYOUT)} columns; "
                        "expected a SIDPAC flight-data .mat file")
    if not (np.issubdtype(fdata.dtype, np.integer) or np.issubdtype(fdata.dtype, np.floating)):
        raise DataError(f"{source}: 'fdata' holds {fdata.dtype} values; expected a real "
                        "numeric matrix (SIDPAC flight-data .mat file)")
    fds = mat.get("fds")
    _check_sidpac_layout(fds, source)

    def col(number: int) -> np.ndarray:
        return np.asarray(fdata[:, number - 1], dtype=float)

    clock = col(1)
    columns = {
        "t": clock - clock[0],
        "beta": col(3) * _DEG, "p": col(5) * _DEG, "r": col(7) * _DEG, "phi": col(8) * _DEG,
        "ay": col(12), "dr": col(16) * _DEG, "da": -col(15) * _DEG,
        "airspeed_m_s": col(2) * FT, "qbar_Pa": col(27) * PSF,
        "alpha_rad": col(4) * _DEG, "theta_rad": col(9) * _DEG,
        "CY": col(62), "Cl": col(64), "Cn": col(66), "pb_2V": col(71), "rb_2V": col(73),
    }
    metadata: dict[str, object] = {
        "aircraft": "twin-otter",
        "aircraft_description": "NASA Glenn DHC-6 Twin Otter (SIDPAC v2.0 data), flight "
                                "condition = means over the record",
        "condition_source": path.name,
        "maneuver": str(getattr(fds, "description", "")).strip(),
        "t0_s": float(clock[0]),
        "aileron_sign": AILERON_SIGN_NOTE,
        "fixed_derivatives": "Cyp, Cyda",
    }
    for key, (*_, column, _channel, factor) in _CONDITION.items():
        metadata[key] = float(np.mean(col(column))) * factor
    data = FlightData.from_columns(columns, metadata, source)
    validate(data, source)
    return data, aircraft_from_flight_data(data)


def _check_sidpac_layout(fds: object, source: str) -> None:
    labels, units = getattr(fds, "varlab", None), getattr(fds, "varunits", None)
    if labels is None or units is None:
        return  # nothing to check against; the README's column map is trusted
    for number, (label, unit) in _SIDPAC_LAYOUT.items():
        try:
            found = (str(labels[number - 1]).strip(), str(units[number - 1]).strip())
        except (TypeError, IndexError, KeyError):
            raise DataError(f"{source}: fds.varlab/fds.varunits do not label fdata column "
                            f"{number}; expected SIDPAC's 90 labels and units") from None
        if found != (label, unit):
            raise DataError(f"{source}: fdata column {number} is '{_shown(found[0])}' "
                            f"{_shown(found[1])}; expected "
                            f"'{label}' {unit} (SIDPAC Twin Otter layout)")


def aircraft_from_flight_data(data: FlightData) -> Aircraft:
    """Rebuild the airplane at its flight condition from the metadata of ``data``.

    Works for any record whose metadata carry the flight condition as written by
    :func:`load_twin_otter` (``V_m_s``, ``qbar_Pa``, ``alpha0_rad``, ``theta0_rad``,
    ``mass_kg``, ``Ixx_kg_m2``, ``Izz_kg_m2``, ``Ixz_kg_m2``, ``S_m2``, ``b_m``,
    ``cbar_m``), also after a CSV or netCDF round trip. The name is metadata
    ``aircraft``; ``fixed_derivatives`` (comma-separated) are held fixed in estimation;
    the derivatives themselves are not given (zeros).

    Raises
    ------
    DataError
        Naming the first missing or non-numeric key, or the value the aircraft refuses.
    """
    meta = data.metadata
    origin = meta.get("condition_source")
    doc: dict[str, dict] = {"flight": {}, "mass": {}, "wing": {}}
    for key, (section, name, unit, column, channel, _factor) in _CONDITION.items():
        if key not in meta:
            raise DataError(f"{data.source}: metadata lacks '{key}' (flight condition); expected "
                            f"keys {', '.join(_CONDITION)}")
        value = meta[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DataError(f"{data.source}: metadata '{key}' = {value!r}; expected a number in {unit}")
        where = f"mean of {origin} column {column} ({channel}); " if origin else ""
        doc[section][name] = {"value": float(value), "unit": unit,
                              "source": f"{where}metadata '{key}' of {data.source}"}
    fixed = [name.strip() for name in str(meta.get("fixed_derivatives", "")).split(",") if name.strip()]
    doc["meta"] = {"name": str(meta.get("aircraft", Path(data.source).stem)),
                   "description": str(meta.get("aircraft_description", ""))}
    doc["estimation"] = {"fixed": fixed}
    try:
        return parse_aircraft(doc, f"{data.source} (flight condition in metadata)")
    except AircraftError as exc:
        raise DataError(str(exc)) from None
