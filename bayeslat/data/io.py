"""Flight-data files by suffix: CSV (.csv), netCDF (.nc), SIDPAC Twin Otter (.mat, read only)."""

from __future__ import annotations

from pathlib import Path

from bayeslat.data.csv import read_csv, write_csv
from bayeslat.data.netcdf import read_netcdf, write_netcdf
from bayeslat.data.record import FILE_TYPES, FlightData, check_file
from bayeslat.data.sidpac import load_twin_otter
from bayeslat.errors import DataError


def read_flight_data(path: str | Path) -> FlightData:
    """Read a flight-data file, choosing the reader by suffix (.csv, .nc, .mat).

    ``.mat`` files are SIDPAC Twin Otter records
    (:func:`~bayeslat.data.sidpac.load_twin_otter`); their metadata carry the flight
    condition (see :func:`~bayeslat.data.condition.aircraft_from_flight_data`).

    Raises
    ------
    DataError
        If the file is missing, a directory, of unknown type, or its reader refuses it.
    """
    path = check_file(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path)
    if suffix == ".nc":
        return read_netcdf(path)
    if suffix == ".mat":
        return load_twin_otter(path)[0]
    raise DataError(f"{path}: unknown file type '{suffix}'; expected {FILE_TYPES}")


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
