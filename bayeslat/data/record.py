"""A flight record: one lateral maneuver in time with its metadata, and the checks it passes.

:class:`FlightData` holds time, the outputs z = [beta, p, r, phi, ay] and the inputs
u = [dr, da] (s, rad, rad/s, rad/s, rad, g, rad, rad), metadata and further channels.
:func:`validate` is the one set of checks every reader ends with, so whatever comes in
has passed the same checks; :func:`check_file`, :func:`check_structure` and
:func:`require_columns` are the parts the readers and writers also use on their own, and
:func:`printable` and :func:`one_line` keep their messages on one readable line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from bayeslat.names import INPUT_NAMES, OUTPUT_NAMES
from bayeslat.errors import DataError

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
#: A step longer than this many median steps is a gap between two segments of a record
#: (two maneuvers spliced into one file), not a sampling error: each segment is a maneuver.
GAP_STEPS = 3.0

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

#: the flight-data files the readers take, for messages
FILE_TYPES = ".csv, .nc or .mat"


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
        require_columns(list(columns), source)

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
    radians. A step longer than ``GAP_STEPS`` (3) median steps is a gap between segments
    (see :func:`split_at_gaps`): the sampling and length checks then hold per segment.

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
    check_structure(data, source)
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
    median_step = median(step)
    gap = step > GAP_STEPS * median_step
    edges = np.concatenate([[0], np.flatnonzero(gap) + 1, [t.size]])
    for first, end in zip(edges[:-1], edges[1:]):
        _check_segment(t, first, end, source, segmented=bool(gap.any()))
    off = (np.abs(step - median_step) > UNIFORM_TOLERANCE * median_step) & ~gap
    if off.any():
        k = np.flatnonzero(off)[0]
        raise DataError(f"{source}: column 't' row {k + 2}: step {step[k]:.6g} s differs from the "
                        f"median step {median_step:.6g} s by "
                        f"{abs(step[k] / median_step - 1):.1%}; expected uniform sampling "
                        f"(every step within {UNIFORM_TOLERANCE:.0%} of the median)")


def _check_segment(t: np.ndarray, first: int, end: int, source: str, segmented: bool) -> None:
    """Length checks of rows ``first:end`` (the whole record, or one segment of it)."""
    where = (f"segment of rows {first + 1}-{end} (t = {t[first]:.6g}-{t[end - 1]:.6g} s, "
             "between time gaps): " if segmented else "")
    n = end - first
    if segmented and n < MIN_SAMPLES:
        raise DataError(f"{source}: column 't': {where}{n} samples; expected at least "
                        f"{MIN_SAMPLES}")
    duration = t[end - 1] - t[first]
    if duration < MIN_DURATION_S * (1 - 1e-9):
        raise DataError(f"{source}: column 't': {where}record is {duration:.6g} s long "
                        f"({n} rows); expected at least {MIN_DURATION_S:g} s")


def gap_rows(t: np.ndarray) -> np.ndarray:
    """Indices k whose step t[k] -> t[k+1] is a gap (longer than ``GAP_STEPS`` median steps)."""
    step = np.diff(np.asarray(t, float))
    return np.flatnonzero(step > GAP_STEPS * median(step)) if step.size else np.zeros(0, int)


def split_at_gaps(data: FlightData) -> list[FlightData]:
    """The segments of a record between its time gaps (``[data]`` itself if it has none).

    Each segment keeps the record's metadata and its own rows of every channel; its
    ``source`` names the record and the segment's rows and times.
    """
    gaps = gap_rows(data.t)
    if not gaps.size:
        return [data]
    edges = np.concatenate([[0], gaps + 1, [data.t.size]])
    segments = []
    for i, (first, end) in enumerate(zip(edges[:-1], edges[1:]), start=1):
        rows = slice(first, end)
        segments.append(FlightData(
            t=data.t[rows], outputs=data.outputs[rows], inputs=data.inputs[rows],
            metadata=data.metadata,
            extra=MappingProxyType({n: v[rows] for n, v in data.extra.items()}),
            source=f"{data.source} [segment {i}: rows {first + 1}-{end}, "
                   f"t = {data.t[first]:.6g}-{data.t[end - 1]:.6g} s]"))
    return segments


def gap_note(data: FlightData) -> str | None:
    """One line saying where a record with time gaps is split (None without gaps)."""
    gaps = gap_rows(data.t)
    if not gaps.size:
        return None
    where = ", ".join(f"{data.t[k + 1] - data.t[k]:.6g} s after t = {data.t[k]:.6g} s"
                      for k in gaps)
    return (f"note: {data.source}: time gap(s) of {where}: fitted as {gaps.size + 1} "
            "segments (maneuvers) with shared derivatives")


def check_structure(data: FlightData, source: str) -> None:
    """Check that the arrays of ``data`` fit together and the extra columns are well named."""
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


def require_columns(names: list[str], source: str) -> None:
    """Check that ``names`` include every required column."""
    for name in REQUIRED_COLUMNS:
        if name not in names:
            found = ", ".join(map(printable, names[:12])) + (", ..." if len(names) > 12 else "")
            raise DataError(f"{source}: column '{name}' is missing; expected columns "
                            f"{', '.join(REQUIRED_COLUMNS)} (found: {found or 'none'})")


def check_file(path: str | Path) -> Path:
    """``path`` as a Path if it is a readable, non-empty regular file; DataError otherwise."""
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path}: is a directory; expected a flight-data file ({FILE_TYPES})")
    if not path.exists():
        raise DataError(f"{path}: no such file; expected a flight-data file ({FILE_TYPES})")
    if not path.is_file():
        # a FIFO would block the read, a device might never end
        raise DataError(f"{path}: not a regular file (a FIFO, socket or device); expected a "
                        f"flight-data file ({FILE_TYPES})")
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({one_line(exc)})") from None
    if size == 0:
        raise DataError(f"{path}: file is empty; expected a flight-data file with columns "
                        f"{', '.join(REQUIRED_COLUMNS)}")
    return path


def median(values: np.ndarray) -> float:
    """The median of finite ``values``, equal to ``np.median``'s: the middle value, or the
    mean of the two middle values. ``np.median`` imports numpy.ma for its NaN check, a
    tenth of numpy's own import on the start-up of every command that reads data."""
    values = np.asarray(values, dtype=float).ravel()
    low, high = (values.size - 1) // 2, values.size // 2
    middle = np.partition(values, [low, high])
    return float((middle[low] + middle[high]) / 2)


def printable(text: str) -> str:
    """``text`` as it may appear in a one-line message: control characters escaped."""
    return text if text.isprintable() else repr(text)[1:-1]


def read_bytes(path: Path) -> bytes:
    """The file's bytes; a file that cannot be read is a DataError naming it and why."""
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({one_line(exc)})") from None


def one_line(exc: BaseException) -> str:
    """An exception as ``Type: message`` on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
