"""SIDPAC ``.mat`` flight-data files, in SIDPAC's two layouts.

The standard layout: a matrix ``fdata`` (samples x 90 channels, in SIDPAC's units; any
variable named ``fdata...``, e.g. ``fdata_f18``) with the labels and units of its columns
in ``fds.varlab`` and ``fds.varunits``, checked against SIDPAC's standard channel list
before use; the NASA Twin Otter records are in it. The modelling layout: arrays ``t``
(or ``dt``), ``z`` (outputs) and ``u`` (inputs), one row per sample, with the names of
their columns in ``outputs`` and ``inputs`` (cell arrays or char matrices). SIDPAC's
aileron sign is the opposite of the package's; both layouts negate the aileron on load.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

import numpy as np

from bayeslat.aircraft import FT, Aircraft
from bayeslat.data.channels import (CHANNELS, SPEED, UNIT_FACTORS, parse_assignments,
                                    to_channels, unit_key)
from bayeslat.data.condition import CONDITION, DEG, PSF, aircraft_from_flight_data
from bayeslat.data.matfile import read_mat
from bayeslat.data.record import FlightData, check_file, printable, validate
from bayeslat.errors import DataError

#: column (1-based) -> (SIDPAC label, SIDPAC unit) of every column read, checked on load
_SIDPAC_LAYOUT = {
    1: ("time", "(sec)"), 2: ("V", "(fps)"), 3: ("beta", "(deg)"), 4: ("alpha", "(deg)"),
    5: ("p", "(dps)"), 7: ("r", "(dps)"), 8: ("phi", "(deg)"), 9: ("the", "(deg)"),
    12: ("ay", "(g)"), 15: ("ail", "(deg)"), 16: ("rdr", "(deg)"), 27: ("qbar", "(psf)"),
    48: ("mass", "(slug)"), 49: ("Ixx", "(slug-ft2)"), 51: ("Izz", "(slug-ft2)"),
    52: ("Ixz", "(slug-ft2)"), 62: ("CY", ""), 64: ("Cl", ""), 66: ("Cn", ""),
    71: ("phat", ""), 73: ("rhat", ""), 77: ("sarea", "(ft2)"), 78: ("bspan", "(ft)"),
    79: ("cbar", "(ft)"),
}

#: how both layouts treat SIDPAC's aileron sign (metadata ``aileron_sign``, in FIT.json)
AILERON_SIGN_NOTE = "bayeslat (SIDPAC aileron channel negated on load)"

#: the unit a t/z/u channel is assumed in when its name carries none: SIDPAC's
TZU_UNITS = {"t": "s", "beta": "deg", "phi": "deg", "dr": "deg", "da": "deg", "p": "deg/s",
             "r": "deg/s", "ay": "g", SPEED: "ft/s"}
#: SIDPAC's names of the aileron and rudder, taken for da and dr when those are absent
_SIDPAC_NAMES = {"da": "ail", "dr": "rdr"}
_KNOWN_UNITS = {unit for factors in UNIT_FACTORS.values() for unit in factors}


def read_sidpac(path: str | Path, *, columns: Mapping[str, str] | str | None = None,
                units: Mapping[str, str] | str | None = None) -> FlightData:
    """Read a SIDPAC ``.mat`` file in either layout (module docstring) and validate it.

    ``fdata`` files: :func:`load_twin_otter`; their channels and units are fixed by the
    layout, so ``columns`` and ``units`` are refused. t/z/u files:
    :func:`read_sidpac_tzu`.

    Raises
    ------
    DataError
        If the file is missing, not MATLAB, holds neither layout, or its reader refuses it.
    """
    path = check_file(path)
    mat = read_mat(path)
    if _fdata_name(mat, str(path)) is not None:
        if columns or units:
            raise DataError(f"{path}: --columns/--units do not apply to a SIDPAC fdata file "
                            "(its channels and units are SIDPAC's standard list); expected "
                            "them only for CSV or SIDPAC t/z/u files")
        return _from_fdata(path, mat)[0]
    if "z" in mat or "u" in mat:
        return read_sidpac_tzu(path, columns=columns, units=units, mat=mat)
    raise DataError(f"{path}: no 'fdata' array (or fdata_NAME) and no 't', 'z', 'u' arrays; "
                    "expected a SIDPAC flight-data .mat file")


def load_twin_otter(path: str | Path) -> tuple[FlightData, Aircraft]:
    """Load a SIDPAC ``fdata`` record (a Twin Otter one, or any airplane's in SIDPAC's
    standard channel list) and the airplane at its flight condition.

    Angles deg -> rad and rates deg/s -> rad/s; a_y stays in g; time starts at 0 (the
    clock time of the first sample is metadata ``t0_s``). The aileron channel is NEGATED on
    load: SIDPAC's positive aileron gives a negative rolling moment (its Clda = -0.233),
    bayeslat's a positive one (positive delta_a is the left aileron trailing edge down,
    rolling the right wing down, throughout the package), so estimates of Clda,
    Cnda (and Cyda) come out with the opposite sign of SIDPAC's; metadata
    ``aileron_sign`` records it. ``extra`` holds ``airspeed_m_s``, ``qbar_Pa``,
    ``alpha_rad``, ``theta_rad``, the force/moment coefficients ``CY``, ``Cl``, ``Cn`` and
    the non-dimensional rates ``pb_2V``, ``rb_2V``. The flight condition (means over the
    record, SI) is in the metadata under the keys of
    :data:`~bayeslat.data.condition.CONDITION` (``V_m_s``, ``qbar_Pa``, ``alpha0_rad``, ...).
    The airplane's name is ``fds.aircraft`` (``'Twin Otter'`` -> ``twin-otter``), else the
    variable's suffix (``fdata_f18`` -> ``f18``), else ``twin-otter``.

    Parameters
    ----------
    path : str or Path
        A SIDPAC flight-data file: one variable ``fdata`` or ``fdata_NAME`` (samples x 90
        channels in SIDPAC's column order); the labels and units in ``fds`` (or
        ``fds_NAME``), where present, are checked.

    Returns
    -------
    FlightData, Aircraft
        The validated record, and the airplane built by :func:`aircraft_from_flight_data`
        (derivatives not given; Cyp and Cyda fixed, as in SIDPAC's Twin Otter model).

    Raises
    ------
    DataError
        If the file is missing or not a SIDPAC record of this layout, or the data fail
        :func:`validate`.
    """
    path = check_file(path)
    return _from_fdata(path, read_mat(path))


def read_sidpac_tzu(path: str | Path, *, columns: Mapping[str, str] | str | None = None,
                    units: Mapping[str, str] | str | None = None,
                    mat: dict | None = None) -> FlightData:
    """Read a SIDPAC t/z/u file: ``t`` (s; or ``dt``), ``z`` and ``u`` (one row per sample;
    one column per sample is taken too), ``outputs`` and ``inputs`` naming their columns.

    Names are matched to the channels ignoring case; ``ail`` and ``rdr`` (SIDPAC's) stand
    for ``da`` and ``dr`` when those are absent; ``columns`` maps others. A name may carry
    its unit, ``'beta (deg)'``, ``'p [rad/s]'`` or ``'p_dps'``; a channel whose name carries
    none is in SIDPAC's units (:data:`TZU_UNITS`: deg, deg/s, g, ft/s), and ``units``
    overrides both. The aileron is negated on load (SIDPAC's sign, see
    :func:`load_twin_otter`; metadata ``aileron_sign``). Further columns are kept in
    ``extra`` under their names; a char variable ``aircraft`` becomes metadata
    ``aircraft``; time starts at 0 (metadata ``t0_s``).

    Raises
    ------
    DataError
        One line naming the file and the variable, name, channel or unit at fault.
    """
    columns = parse_assignments(columns, "--columns")
    units = parse_assignments(units, "--units")
    path = check_file(path)
    source = str(path)
    mat = read_mat(path) if mat is None else mat
    labels, values = [], []
    n = None
    for array, names in (("z", "outputs"), ("u", "inputs")):
        table = _numeric(mat, array, source)
        if n is None:
            n = table.shape[0]
        if table.shape[0] != n and table.shape[1] == n:
            table = table.T
        if table.shape[0] != n:
            raise DataError(f"{source}: '{array}' has {table.shape[0]} rows and 'z' {n}; "
                            "expected one row per sample in both")
        found = _names(mat, names, array, table.shape[1], source)
        labels += found
        values += [table[:, j] for j in range(table.shape[1])]
    clock = _time(mat, n, source)
    names, name_units = zip(*map(_split_unit, labels))
    names = list(names)
    taken = {name.lower() for name in names}
    for channel, sidpac in _SIDPAC_NAMES.items():
        if channel not in columns and channel not in taken and sidpac in taken:
            columns[channel] = next(name for name in names if name.lower() == sidpac)
    file_units = {}
    for name, unit in zip(names, name_units):
        channel = next((c for c, column in columns.items() if column == name),
                       next((c for c in CHANNELS if c.lower() == name.lower()), None))
        if unit is not None and channel is not None:
            file_units[channel] = unit
    if len(set(names)) != len(names):
        twice = next(name for name in names if names.count(name) > 1)
        raise DataError(f"{source}: '{printable(twice)}' names two columns of z/u; expected "
                        "unique names in 'outputs' and 'inputs'")
    present = {c for c in CHANNELS if c in columns or c.lower() in taken}
    assumed = {c: u for c, u in TZU_UNITS.items() if c in present and c != "t"}
    declared = "units (SIDPAC's, those in the names, --units)"
    channels, provenance = to_channels(["t", *names], [clock - clock[0], *values], source,
                                       columns=columns, units={**assumed, **file_units, **units},
                                       declared=declared)
    channels["da"] = -channels["da"]
    metadata: dict[str, object] = {"layout": "SIDPAC t/z/u", "t0_s": float(clock[0]),
                                   "aileron_sign": AILERON_SIGN_NOTE, **provenance}
    aircraft = mat.get("aircraft")
    if isinstance(aircraft, str) and aircraft.strip():
        metadata["aircraft"] = aircraft.strip()
    data = FlightData.from_columns(channels, metadata, source)
    validate(data, source)
    return data


def _fdata_name(mat: dict, source: str) -> str | None:
    """``fdata`` if present, else the one variable named ``fdata...``; None if none."""
    names = [key for key in mat if key.lower().startswith("fdata")]
    if "fdata" in names or not names:
        return "fdata" if names else None
    if len(names) > 1:
        raise DataError(f"{source}: several fdata arrays ({', '.join(names)}); expected one "
                        "per file")
    return names[0]


def _from_fdata(path: Path, mat: dict) -> tuple[FlightData, Aircraft]:
    source = str(path)
    name = _fdata_name(mat, source) or "fdata"
    fdata = mat.get(name)
    if not isinstance(fdata, np.ndarray) or fdata.ndim != 2 or fdata.shape[1] < max(_SIDPAC_LAYOUT):
        raise DataError(f"{source}: no '{name}' array of at least {max(_SIDPAC_LAYOUT)} columns; "
                        "expected a SIDPAC flight-data .mat file")
    if not (np.issubdtype(fdata.dtype, np.integer) or np.issubdtype(fdata.dtype, np.floating)):
        raise DataError(f"{source}: '{name}' holds {fdata.dtype} values; expected a real "
                        "numeric matrix (SIDPAC flight-data .mat file)")
    suffix = name[len("fdata"):].lstrip("_")
    fds = mat.get(f"fds_{suffix}" if suffix else "fds", mat.get("fds"))
    _check_sidpac_layout(fds, source, name)

    def col(number: int) -> np.ndarray:
        return np.asarray(fdata[:, number - 1], dtype=float)

    clock = col(1)
    columns = {
        "t": clock - clock[0],
        "beta": col(3) * DEG, "p": col(5) * DEG, "r": col(7) * DEG, "phi": col(8) * DEG,
        "ay": col(12), "dr": col(16) * DEG, "da": -col(15) * DEG,
        "airspeed_m_s": col(2) * FT, "qbar_Pa": col(27) * PSF,
        "alpha_rad": col(4) * DEG, "theta_rad": col(9) * DEG,
        "CY": col(62), "Cl": col(64), "Cn": col(66), "pb_2V": col(71), "rb_2V": col(73),
    }
    label = str(getattr(fds, "aircraft", "") or "").strip()
    airplane = re.sub(r"[^a-z0-9]+", "-", (label or suffix).lower()).strip("-") or "twin-otter"
    description = ("NASA Glenn DHC-6 Twin Otter (SIDPAC v2.0 data)" if airplane == "twin-otter"
                   else f"{label or airplane} (SIDPAC fdata)")
    metadata: dict[str, object] = {
        "aircraft": airplane,
        "aircraft_description": f"{description}, flight condition = means over the record",
        "condition_source": path.name,
        "maneuver": str(getattr(fds, "description", "")).strip(),
        "t0_s": float(clock[0]),
        "aileron_sign": AILERON_SIGN_NOTE,
        "fixed_derivatives": "Cyp, Cyda",
    }
    for key, (*_, column, _channel, factor) in CONDITION.items():
        metadata[key] = float(np.mean(col(column))) * factor
    data = FlightData.from_columns(columns, metadata, source)
    validate(data, source)
    return data, aircraft_from_flight_data(data)


def _numeric(mat: dict, name: str, source: str) -> np.ndarray:
    value = mat.get(name)
    if value is None:
        raise DataError(f"{source}: no '{name}' array; expected t, z (outputs) and u (inputs) "
                        "of a SIDPAC t/z/u file, or an 'fdata' array")
    array = np.asarray(value)
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise DataError(f"{source}: '{name}' holds {array.dtype} values; expected a real "
                        "numeric matrix")
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2:
        raise DataError(f"{source}: '{name}' has shape {array.shape}; expected samples x channels")
    return array.astype(float)


def _names(mat: dict, variable: str, array: str, count: int, source: str) -> list[str]:
    value = mat.get(variable)
    if value is None:
        raise DataError(f"{source}: no '{variable}' naming the {count} columns of '{array}'; "
                        "expected a cell array or char matrix of names such as 'beta', 'p'")
    names = [value] if isinstance(value, str) else np.atleast_1d(value).ravel().tolist()
    if not all(isinstance(name, str) for name in names):
        raise DataError(f"{source}: '{variable}' holds {type(names[0]).__name__} values; "
                        "expected names (a cell array or char matrix)")
    names = [name.strip() for name in names]
    if len(names) != count:
        raise DataError(f"{source}: '{variable}' has {len(names)} names ({', '.join(names)}) "
                        f"for {count} columns of '{array}'; expected one name per column")
    return names


def _time(mat: dict, n: int, source: str) -> np.ndarray:
    if mat.get("t") is None:
        dt = mat.get("dt")
        if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0:
            return np.arange(n) * float(dt)
        raise DataError(f"{source}: no 't' (s) and no positive 'dt'; expected the sample times")
    t = _numeric(mat, "t", source).ravel()
    if t.size != n:
        raise DataError(f"{source}: 't' has {t.size} samples and 'z' {n}; expected one time "
                        "per row")
    return t


def _split_unit(label: str) -> tuple[str, str | None]:
    """A name and the unit it carries: 'beta (deg)', 'p [rad/s]', 'p_dps' -> ('p', 'dps');
    a name without a known unit as it is, with None."""
    match = (re.fullmatch(r"(\w+?)\s*[(\[]\s*([^)\]]*?)\s*[)\]]", label)
             or re.fullmatch(r"([A-Za-z][A-Za-z0-9]*)[_\s,]+(\S+)", label))
    if not match or unit_key(match.group(2)) not in _KNOWN_UNITS:
        return label, None
    return match.group(1), match.group(2)


def _check_sidpac_layout(fds: object, source: str, name: str) -> None:
    labels, units = getattr(fds, "varlab", None), getattr(fds, "varunits", None)
    if labels is None or units is None:
        return  # no labels to check against: SIDPAC's column order is assumed
    for number, (label, unit) in _SIDPAC_LAYOUT.items():
        try:
            found = (str(labels[number - 1]).strip(), str(units[number - 1]).strip())
        except (TypeError, IndexError, KeyError):
            raise DataError(f"{source}: fds.varlab/fds.varunits do not label {name} column "
                            f"{number}; expected SIDPAC's 90 labels and units") from None
        if found != (label, unit):
            raise DataError(f"{source}: {name} column {number} is '{printable(found[0])}' "
                            f"{printable(found[1])}; expected "
                            f"'{label}' {unit} (SIDPAC's standard fdata channel list)")
