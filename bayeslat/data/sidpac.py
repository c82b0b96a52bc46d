"""SIDPAC ``.mat`` flight-data files, and the NASA Twin Otter records among them.

A SIDPAC record is a matrix ``fdata`` (samples x 90 channels, in SIDPAC's units) with the
labels and units of its columns in ``fds.varlab`` and ``fds.varunits``; every column read
is checked against the expected layout before use.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.io

from bayeslat.aircraft import FT, Aircraft
from bayeslat.data.condition import CONDITION, DEG, PSF, aircraft_from_flight_data
from bayeslat.data.record import FlightData, check_file, one_line, printable, validate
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


#: how the Twin Otter loader treats SIDPAC's aileron sign (metadata ``aileron_sign``)
AILERON_SIGN_NOTE = "bayeslat (SIDPAC aileron channel negated on load)"


def load_twin_otter(path: str | Path) -> tuple[FlightData, Aircraft]:
    """Load a SIDPAC Twin Otter ``.mat`` record and the airplane at its flight condition.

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

    Parameters
    ----------
    path : str or Path
        A SIDPAC flight-data file (``fdata``: samples x 90 channels in SIDPAC's column
        order; the labels and units in ``fds``, where present, are checked).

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
    path = check_file(path)
    source = str(path)
    try:
        mat = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... for bad files
        raise DataError(f"{source}: not a readable MATLAB file ({one_line(exc)}); expected a "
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
        "beta": col(3) * DEG, "p": col(5) * DEG, "r": col(7) * DEG, "phi": col(8) * DEG,
        "ay": col(12), "dr": col(16) * DEG, "da": -col(15) * DEG,
        "airspeed_m_s": col(2) * FT, "qbar_Pa": col(27) * PSF,
        "alpha_rad": col(4) * DEG, "theta_rad": col(9) * DEG,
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
    for key, (*_, column, _channel, factor) in CONDITION.items():
        metadata[key] = float(np.mean(col(column))) * factor
    data = FlightData.from_columns(columns, metadata, source)
    validate(data, source)
    return data, aircraft_from_flight_data(data)


def _check_sidpac_layout(fds: object, source: str) -> None:
    labels, units = getattr(fds, "varlab", None), getattr(fds, "varunits", None)
    if labels is None or units is None:
        return  # no labels to check against: SIDPAC's column order is assumed
    for number, (label, unit) in _SIDPAC_LAYOUT.items():
        try:
            found = (str(labels[number - 1]).strip(), str(units[number - 1]).strip())
        except (TypeError, IndexError, KeyError):
            raise DataError(f"{source}: fds.varlab/fds.varunits do not label fdata column "
                            f"{number}; expected SIDPAC's 90 labels and units") from None
        if found != (label, unit):
            raise DataError(f"{source}: fdata column {number} is '{printable(found[0])}' "
                            f"{printable(found[1])}; expected "
                            f"'{label}' {unit} (SIDPAC Twin Otter layout)")
