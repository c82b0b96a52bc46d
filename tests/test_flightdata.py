"""Flight-data files: round trips, validation messages, the Twin Otter loader."""

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from bayeslat.datasets.twin_otter import data_folder
from bayeslat.errors import DataError, OutputExistsError
from bayeslat.data.condition import aircraft_from_flight_data
from bayeslat.data.csv import read_csv, write_csv
from bayeslat.data.io import read_flight_data, write_flight_data
from bayeslat.data.netcdf import read_netcdf, write_netcdf
from bayeslat.data.record import FlightData, validate
from bayeslat.data.sidpac import load_twin_otter

COLUMNS = ["t", "beta", "p", "r", "phi", "ay", "dr", "da"]
TWIN_OTTER = data_folder()
needs_twin_otter = pytest.mark.skipif(not (TWIN_OTTER / "totter_f1_017_data.mat").exists(),
                                      reason="Twin Otter data not available")

# Unit conversions typed in independently of the package (the English units of
# bayeslat/datasets/twin_otter/README.md).
M_PER_FT = 0.3048
KG_PER_SLUG = 14.5939
PA_PER_PSF = 47.8803


def _table(n=200, dt=0.02, seed=0):
    """Plausible lateral signals in SI/rad/g, as a name -> column dict (plus one extra)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    table = {"t": t}
    for name, scale in zip(COLUMNS[1:], (0.05, 0.3, 0.2, 0.2, 0.1, 0.05, 0.05)):
        table[name] = scale * rng.standard_normal(n)
    table["alpha_rad"] = 0.01 * rng.standard_normal(n)
    return table


def _csv_text(table, comments=("# aircraft: navion", "# V: 53.6")):
    """CSV text written with the csv module, independent of write_csv."""
    out = io.StringIO()
    out.write("".join(c + "\n" for c in comments))
    writer = csv.writer(out, lineterminator="\n")
    names = list(table)
    writer.writerow(names)
    for k in range(len(table["t"])):
        writer.writerow([table[name][k] if isinstance(table[name][k], str) else repr(float(table[name][k]))
                         for name in names])
    return out.getvalue()


def _flight_data(seed=1):
    table = _table(seed=seed)
    table["CY"] = np.random.default_rng(seed + 100).standard_normal(table["t"].size)
    metadata = {"aircraft": "navion-sweep30", "V": 53.6, "seed": 42, "note": "a: b, c"}
    return FlightData.from_columns(table, metadata, "test")


def _assert_same(a: FlightData, b: FlightData):
    np.testing.assert_allclose(b.t, a.t, rtol=1e-12)
    np.testing.assert_allclose(b.outputs, a.outputs, rtol=1e-12)
    np.testing.assert_allclose(b.inputs, a.inputs, rtol=1e-12)
    assert list(b.extra) == list(a.extra)
    for name in a.extra:
        np.testing.assert_allclose(b.extra[name], a.extra[name], rtol=1e-12)
    assert dict(b.metadata) == dict(a.metadata)


# ------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("suffix", [".csv", ".nc"])
def test_round_trip_keeps_values_metadata_and_extra_columns(tmp_path, suffix):
    data = _flight_data()
    path = tmp_path / f"flight{suffix}"
    write_flight_data(data, path)
    back = read_flight_data(path)
    _assert_same(data, back)
    assert back.source == str(path)
    assert isinstance(back.metadata["seed"], float) and back.metadata["note"] == "a: b, c"


def test_csv_reader_reads_handwritten_file_with_metadata(tmp_path):
    table = _table()
    path = tmp_path / "flight.csv"
    path.write_text(_csv_text(table, ("# aircraft: navion", "# plain comment", "# V: 53.6")),
                    encoding="utf-8")
    data = read_csv(path)
    assert dict(data.metadata) == {"aircraft": "navion", "V": 53.6}
    np.testing.assert_array_equal(data.channel("beta"), table["beta"])
    np.testing.assert_array_equal(data.extra["alpha_rad"], table["alpha_rad"])


def test_netcdf_layout_is_variables_on_t_with_units(tmp_path):
    import xarray as xr

    path = tmp_path / "flight.nc"
    write_netcdf(_flight_data(), path)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds["beta"].dims == ("t",) and ds["beta"].attrs["units"] == "rad"
        assert ds["ay"].attrs["units"] == "g" and ds["t"].attrs["units"] == "s"
        assert ds.attrs["aircraft"] == "navion-sweep30"
        assert "CY" in ds and "alpha_rad" in ds


@pytest.mark.parametrize("writer", [write_csv, write_netcdf])
def test_writers_refuse_to_overwrite_without_force(tmp_path, writer):
    path = tmp_path / ("flight.csv" if writer is write_csv else "flight.nc")
    data = _flight_data()
    writer(data, path)
    with pytest.raises(OutputExistsError, match="use --force"):
        writer(data, path)
    writer(_flight_data(seed=5), path, force=True)
    _assert_same(_flight_data(seed=5), read_flight_data(path))


def test_write_refuses_metadata_that_would_not_read_back(tmp_path):
    data = FlightData.from_columns(_table(), {"bad": "two\nlines"}, "test")
    with pytest.raises(DataError, match="line break"):
        write_csv(data, tmp_path / "flight.csv")
    assert not (tmp_path / "flight.csv").exists()


def test_unknown_suffixes_are_refused(tmp_path):
    path = tmp_path / "flight.txt"
    path.write_text("t,beta\n", encoding="utf-8")
    with pytest.raises(DataError, match="unknown file type '.txt'"):
        read_flight_data(path)
    with pytest.raises(DataError, match="cannot write file type '.mat'"):
        write_flight_data(_flight_data(), tmp_path / "flight.mat")


# -------------------------------------------------------------------------- validation

def _replace(name, row, value):
    def change(table):
        table[name] = [repr(float(v)) for v in table[name]]
        table[name][row - 1] = value
        return _csv_text(table)
    return change


def _scaled(name, factor):
    def change(table):
        table[name] = table[name] * factor
        return _csv_text(table)
    return change


def _first_row_above(name, factor, limit):
    values = _table()[name] * factor
    return f"row {np.flatnonzero(np.abs(values) > limit)[0] + 1}"


def _time(change_t):
    def change(table):
        table["t"] = change_t(table["t"].copy())
        return _csv_text(table)
    return change


def _drop(name):
    def change(table):
        del table[name]
        return _csv_text(table)
    return change


def _duplicate(name):
    def change(table):
        text = _csv_text(table)
        lines = text.splitlines(keepends=True)
        header = next(i for i, line in enumerate(lines) if line.startswith("t,"))
        lines[header] = lines[header].replace("alpha_rad", name)
        return "".join(lines)
    return change


def _lines(edit):
    def change(table):
        lines = _csv_text(table).splitlines(keepends=True)
        return "".join(edit(lines))
    return change


def _shorten(n):
    def change(table):
        return _csv_text({k: v[:n] for k, v in table.items()})
    return change


def _set_t(index, value_from):
    def change_t(t):
        t[index] = value_from(t)
        return t
    return change_t


def _swap(i, j):
    def change_t(t):
        t[[i, j]] = t[[j, i]]
        return t
    return change_t


def _shift_from(index, by):
    def change_t(t):
        t[index:] += by
        return t
    return change_t


# Two comment lines precede the header, so data row k is line k + 3.
CSV_FAILURES = {
    "missing column": (_drop("da"), ["'da'", "missing"]),
    "duplicated column": (_duplicate("beta"), ["'beta'", "twice"]),
    "nan": (_replace("beta", 17, "nan"), ["'beta'", "row 17", "nan"]),
    "inf": (_replace("p", 5, "inf"), ["'p'", "row 5", "inf", "finite"]),
    "text in numeric column": (_replace("r", 9, "abc"), ["'r'", "row 9", "'abc'", "number"]),
    "text in extra column": (_replace("alpha_rad", 3, "n/a"), ["'alpha_rad'", "row 3", "'n/a'"]),
    "empty cell": (_replace("ay", 3, ""), ["'ay'", "row 3", "empty"]),
    "empty file": (lambda table: "", ["empty", "beta"]),
    "blank file": (lambda table: "\n  \n", ["empty", "beta"]),
    "comments only": (lambda table: "# a: 1\n", ["no header", "beta"]),
    "header only": (_shorten(0), ["no data rows", "beta"]),
    "ragged row": (_lines(lambda lines: lines[:14] + [lines[14].rsplit(",", 1)[0] + "\n"] + lines[15:]),
                   ["row 12", "line 15", "8 fields, expected 9", "ragged"]),
    "truncated last row": (_lines(lambda lines: lines[:-1] + [lines[-1][:12]]),
                           ["row 200", "truncated"]),
    "too short": (_shorten(50), ["'t'", "0.98 s", "at least 2 s"]),
    "too few samples": (lambda table: _csv_text({k: (v[:10] if k != "t" else np.arange(10) * 0.5)
                                                 for k, v in table.items()}),
                        ["'t'", "10 samples", "at least 20"]),
    "non-monotonic time": (_time(_swap(29, 30)), ["'t'", "row 31", "backwards", "strictly increasing"]),
    "repeated time": (_time(_set_t(40, lambda t: t[39])), ["'t'", "row 41", "repeated", "strictly increasing"]),
    "non-uniform time": (_time(_shift_from(100, 0.005)), ["'t'", "row 101", "0.025", "within 1%"]),
    "beta in degrees": (_scaled("beta", 180 / np.pi),
                        ["'beta'", _first_row_above("beta", 180 / np.pi, 1.0), "looks like degrees; expected rad"]),
    "phi in degrees": (_scaled("phi", 180 / np.pi),
                       ["'phi'", _first_row_above("phi", 180 / np.pi, np.pi), "looks like degrees; expected rad"]),
    "p in deg/s": (_scaled("p", 180 / np.pi),
                   ["'p'", _first_row_above("p", 180 / np.pi, 10.0), "looks like deg/s; expected rad/s"]),
    "dr in degrees": (_scaled("dr", 180 / np.pi),
                      ["'dr'", _first_row_above("dr", 180 / np.pi, 1.0), "looks like degrees"]),
    "ay in ft/s^2": (_scaled("ay", 3000.0), ["'ay'", "> 10 g"]),
}


@pytest.mark.parametrize("case", list(CSV_FAILURES))
def test_bad_csv_raises_one_line_error_naming_file_column_row(tmp_path, case):
    make_text, expected = CSV_FAILURES[case]
    path = tmp_path / "flight.csv"
    path.write_text(make_text(_table()), encoding="utf-8")
    with pytest.raises(DataError) as info:
        read_csv(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    for text in expected:
        assert text in message, f"{text!r} not in {message!r}"


def test_value_in_the_message_is_the_bad_one(tmp_path):
    table = _table()
    table["beta"][16] = 12.5
    path = tmp_path / "flight.csv"
    path.write_text(_csv_text(table), encoding="utf-8")
    with pytest.raises(DataError) as info:
        read_csv(path)
    assert str(info.value) == (f"{path}: column 'beta' row 17: value 12.5 > 1 rad in magnitude "
                               "(looks like degrees; expected rad)")


def test_valid_csv_at_the_limits_passes(tmp_path):
    table = _table(n=101, dt=0.02)  # exactly 2.0 s
    table["t"][50] += 0.0099 * 0.02  # both neighbouring steps just within 1 %
    table["beta"][3] = -1.0
    table["phi"][4] = np.pi
    path = tmp_path / "flight.csv"
    path.write_text(_csv_text(table), encoding="utf-8")
    assert read_csv(path).t.size == 101


def test_not_utf8(tmp_path):
    path = tmp_path / "flight.csv"
    path.write_bytes(_csv_text(_table()).encode("utf-8").replace(b"navion", b"nav\xffon"))
    with pytest.raises(DataError, match=r"flight\.csv: not UTF-8 text \(byte 0xff"):
        read_csv(path)


@pytest.mark.parametrize("reader", [read_csv, read_netcdf, read_flight_data, load_twin_otter])
def test_directory_and_missing_file(tmp_path, reader):
    folder = tmp_path / "flight.csv"
    folder.mkdir()
    with pytest.raises(DataError, match=r"flight\.csv: is a directory"):
        reader(folder)
    with pytest.raises(DataError, match=r"absent\.csv: no such file"):
        reader(tmp_path / "absent.csv")


def test_unreadable_file(tmp_path, monkeypatch):
    path = tmp_path / "flight.csv"
    path.write_text(_csv_text(_table()), encoding="utf-8")

    def refuse(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "read_bytes", refuse)
    with pytest.raises(DataError, match=r"flight\.csv: cannot read \(PermissionError"):
        read_csv(path)


def _netcdf_with(tmp_path, change):
    import xarray as xr

    table = _table()
    variables = {n: ("t", table[n], {"units": u}) for n, u in
                 zip(COLUMNS[1:], ("rad", "rad/s", "rad/s", "rad", "g", "rad", "rad"))}
    ds = xr.Dataset(variables, coords={"t": ("t", table["t"], {"units": "s"})})
    ds = change(ds)
    path = tmp_path / "flight.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    return path


def _nan_at(name, index):
    def change(ds):
        values = ds[name].values.copy()
        values[index] = np.nan
        return ds.assign({name: ("t", values, ds[name].attrs)})
    return change


NETCDF_FAILURES = {
    "missing variable": (lambda ds: ds.drop_vars("phi"), ["'phi'", "missing"]),
    "degrees units": (lambda ds: ds.assign({"beta": ("t", ds["beta"].values, {"units": "deg"})}),
                      ["'beta'", "'deg'", "expected 'rad'"]),
    "nan": (_nan_at("r", 7), ["'r'", "row 8", "nan"]),
    "text variable": (lambda ds: ds.assign(dr=("t", np.array(["x"] * ds.sizes["t"]))), ["'dr'", "numbers"]),
}


@pytest.mark.parametrize("case", list(NETCDF_FAILURES))
def test_bad_netcdf_raises_error_naming_file_and_column(tmp_path, case):
    change, expected = NETCDF_FAILURES[case]
    path = _netcdf_with(tmp_path, change)
    with pytest.raises(DataError) as info:
        read_netcdf(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    for text in expected:
        assert text in message, f"{text!r} not in {message!r}"


def test_garbage_netcdf_and_mat_are_data_errors(tmp_path):
    for name in ("flight.nc", "flight.mat"):
        path = tmp_path / name
        path.write_text("t,beta\n1,2\n", encoding="utf-8")
        with pytest.raises(DataError, match=f"{name}: not a readable"):
            read_flight_data(path)


def test_validate_checks_in_memory_data():
    table = _table()
    table["r"][19] = 20.0
    with pytest.raises(DataError, match=r"^sim: column 'r' row 20: value 20 > 10 rad/s"):
        validate(FlightData.from_columns(table, source="sim"))
    validate(FlightData.from_columns(_table(), source="sim"))


# -------------------------------------------------------------------------- Twin Otter

@pytest.fixture(scope="module")
def twin_otter_017():
    return load_twin_otter(TWIN_OTTER / "totter_f1_017_data.mat")


@needs_twin_otter
def test_twin_otter_017_record(twin_otter_017):
    data, _ = twin_otter_017
    assert data.t.size == 1001 and data.t[0] == 0.0
    np.testing.assert_allclose(np.diff(data.t), 0.02, atol=1e-8)
    raw = scipy.io.loadmat(TWIN_OTTER / "totter_f1_017_data.mat", squeeze_me=True,
                           struct_as_record=False)["fdata"]
    # README columns (1-based): beta 3, p 5, r 7, phi 8 in deg or deg/s; ay 12 in g;
    # aileron 15, rudder 16 in deg. The aileron is negated (bayeslat's sign convention).
    deg = np.pi / 180
    for name, column, factor in (("beta", 3, deg), ("p", 5, deg), ("r", 7, deg), ("phi", 8, deg),
                                 ("ay", 12, 1.0), ("da", 15, -deg), ("dr", 16, deg)):
        np.testing.assert_allclose(data.channel(name), raw[:, column - 1] * factor, rtol=1e-12)
    assert 0.05 < np.max(np.abs(data.channel("beta"))) < 0.2  # ~ 6.8 deg peak sideslip
    assert data.metadata["aileron_sign"].startswith("bayeslat")
    assert data.metadata["aircraft"] == "twin-otter"
    for name in ("alpha_rad", "theta_rad", "airspeed_m_s", "CY", "Cl", "Cn", "pb_2V", "rb_2V"):
        assert data.extra[name].shape == (1001,)


@needs_twin_otter
def test_twin_otter_017_flight_condition_matches_readme(twin_otter_017):
    data, aircraft = twin_otter_017
    readme = {  # README values, converted here with the test's own factors
        "U": (237 * M_PER_FT, 2e-3), "qbar": (56.3 * PA_PER_PSF, 2e-3),
        "mass": (339.3 * KG_PER_SLUG, 1e-3), "Ix": (20902 * KG_PER_SLUG * M_PER_FT**2, 1e-4),
        "Iz": (38463 * KG_PER_SLUG * M_PER_FT**2, 1e-4), "Ixz": (1127 * KG_PER_SLUG * M_PER_FT**2, 1e-4),
        "S": (422.5 * M_PER_FT**2, 1e-3), "b": (65.0 * M_PER_FT, 1e-3),
    }
    for key, (expected, rtol) in readme.items():
        assert getattr(aircraft, key) == pytest.approx(expected, rel=rtol), key
    assert np.degrees(aircraft.alpha0) == pytest.approx(0.23, abs=0.005)
    assert np.degrees(aircraft.theta0) == pytest.approx(1.64, abs=0.005)
    assert aircraft.name == "twin-otter"
    assert aircraft.fixed == ("Cyp", "Cyda")
    assert all(v == 0.0 for v in aircraft.derivatives.values())
    assert "totter_f1_017_data.mat column 2" in aircraft.values["U"].source
    assert data.metadata["V_m_s"] == pytest.approx(aircraft.U)


@needs_twin_otter
def test_twin_otter_aileron_sign_is_bayeslat(twin_otter_017):
    """Equation error on the measured Cl: Clda > 0 in bayeslat's sign, -(SIDPAC's value)."""
    data, _ = twin_otter_017
    reference = json.loads((TWIN_OTTER / "reference.json").read_text(encoding="utf-8"))
    e = data.extra
    regressors = np.column_stack([data.channel("beta"), e["pb_2V"], e["rb_2V"], data.channel("da"),
                                  data.channel("dr"), np.ones(data.t.size)])
    clda = np.linalg.lstsq(regressors, e["Cl"], rcond=None)[0][3]
    reference_clda = reference["frequency_domain_output_error"]["estimate"]["Clda"]
    assert reference_clda < 0 < clda
    assert clda == pytest.approx(-reference_clda, rel=0.2)


@needs_twin_otter
def test_twin_otter_014_loads_and_dispatches():
    data = read_flight_data(TWIN_OTTER / "totter_f1_014_data.mat")
    assert data.t.size == 998
    assert aircraft_from_flight_data(data).U == pytest.approx(data.metadata["V_m_s"])


@needs_twin_otter
@pytest.mark.parametrize("suffix", [".csv", ".nc"])
def test_twin_otter_file_carries_its_airplane(tmp_path, twin_otter_017, suffix):
    data, aircraft = twin_otter_017
    path = tmp_path / f"f1_017{suffix}"
    write_flight_data(data, path)
    back = read_flight_data(path)
    _assert_same(data, back)
    rebuilt = aircraft_from_flight_data(back)
    assert rebuilt.name == aircraft.name and rebuilt.fixed == aircraft.fixed
    assert {k: q.value for k, q in rebuilt.values.items()} == pytest.approx(
        {k: q.value for k, q in aircraft.values.items()}, rel=1e-12)


def test_aircraft_from_metadata_names_missing_key():
    data = FlightData.from_columns(_table(), {"aircraft": "twin-otter", "V_m_s": 72.2}, "flight.csv")
    with pytest.raises(DataError, match=r"^flight\.csv: metadata lacks 'qbar_Pa'"):
        aircraft_from_flight_data(data)
