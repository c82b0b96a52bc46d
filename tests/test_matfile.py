"""The MAT-file reader against scipy's: files written by scipy.io.savemat, the shipped
Twin Otter records, files built here byte by byte (both byte orders), and files it must
refuse or hand on to scipy.

The reference is ``scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)``, an
independent implementation; the byte-built files are checked against the arrays they were
built from.
"""

import struct
import zlib

import numpy as np
import pytest
import scipy.io
import scipy.sparse

from bayeslat.data.matfile import MatStruct, read_mat
from bayeslat.datasets.twin_otter import data_folder
from bayeslat.errors import DataError

NUMERIC = [np.float64, np.float32, np.int8, np.uint8, np.int16, np.uint16, np.int32,
           np.uint32, np.int64, np.uint64]


def _scipy(path):
    mat = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    return {name: value for name, value in mat.items() if not name.startswith("__")}


def _assert_same(ours, theirs, where="value"):
    """Equal type, dtype (ours in native byte order), shape and values, recursively
    through cells and structs."""
    if isinstance(theirs, scipy.io.matlab.mat_struct):
        assert isinstance(ours, MatStruct), where
        assert ours._fieldnames == theirs._fieldnames, where
        for name in theirs._fieldnames:
            _assert_same(getattr(ours, name), getattr(theirs, name), f"{where}.{name}")
    elif isinstance(theirs, np.ndarray):
        assert isinstance(ours, np.ndarray), (where, type(ours))
        assert ours.dtype == theirs.dtype.newbyteorder("=") and ours.shape == theirs.shape, where
        if theirs.dtype == object:
            for i, (a, b) in enumerate(zip(ours.ravel(), theirs.ravel())):
                _assert_same(a, b, f"{where}[{i}]")
        else:
            np.testing.assert_array_equal(ours, theirs, err_msg=where)
    else:
        assert type(ours) is type(theirs) and ours == theirs, (where, ours, theirs)


def _assert_reads_as_scipy(path):
    ours, theirs = read_mat(path), _scipy(path)
    assert list(ours) == list(theirs)
    for name in theirs:
        _assert_same(ours[name], theirs[name], name)


def _variables():
    rng = np.random.default_rng(7)
    out = {f"x_{np.dtype(t).name}": (rng.standard_normal((3, 4)) * 50).astype(t)
           for t in NUMERIC}
    out.update({
        "c128": rng.standard_normal((2, 5)) + 1j * rng.standard_normal((2, 5)),
        "c64": (rng.standard_normal(6) + 1j * rng.standard_normal(6)).astype(np.complex64),
        "flags": np.array([[True, False, True]]),
        "vector": rng.standard_normal(7), "cube": rng.standard_normal((2, 3, 4)),
        "scalar": 2.5, "integer": np.int16(-3), "big": np.uint64(2**63 + 5),
        "empty": np.zeros((0, 3)), "empty_row": np.array([[]]),
        "name": "Twin Otter", "blank": "", "greek": "\u03b2 (deg)",
        "label_matrix": np.array(["  time ", "  V ", "  beta "]),
        "outputs": np.array(["beta", "p", "r", "phi", "ay"], dtype=object),
        "inputs": np.array(["ail", "rdr"], dtype=object),
        "mixed_cells": np.array([1.5, "rdr", np.arange(3.0)], dtype=object),
        "fds": {"varlab": np.array(["  time ", "  V "], dtype=object), "aircraft": "Twin Otter",
                "maneuver": 17, "smoo": {"lag": np.arange(4.0)}},
        "people": np.array([{"name": "a", "n": 1}, {"name": "bc", "n": 2}], dtype=object),
    })
    return out


@pytest.mark.parametrize("oned_as", ["row", "column"])
@pytest.mark.parametrize("compressed", [False, True], ids=["plain", "zlib"])
def test_files_written_by_scipy_read_as_scipy_reads_them(tmp_path, compressed, oned_as):
    path = tmp_path / "all.mat"
    scipy.io.savemat(path, _variables(), format="5", do_compression=compressed,
                     oned_as=oned_as)
    _assert_reads_as_scipy(path)


def test_a_cellstr_name_list_reads_as_strings(tmp_path):
    path = tmp_path / "names.mat"
    scipy.io.savemat(path, {"outputs": np.array(["beta", "p"], dtype=object),
                            "inputs": np.array(["ail ", "rdr"])})
    mat = read_mat(path)
    assert mat["outputs"].tolist() == ["beta", "p"]
    assert mat["inputs"].tolist() == ["ail ", "rdr "]  # a char matrix, blank-padded


@pytest.mark.parametrize("name", ["totter_f1_014_data.mat", "totter_f1_017_data.mat"])
def test_twin_otter_records_read_as_scipy_reads_them(name):
    path = data_folder() / name
    if not path.is_file():
        pytest.skip(f"{path} not available")
    _assert_reads_as_scipy(path)


# ---------------------------------------------------------------- files built byte by byte
def _element(order, kind, payload, small_ok=True):
    if small_ok and len(payload) <= 4:  # small element: count and type in one word
        return struct.pack(order + "I", len(payload) << 16 | kind) + payload.ljust(4, b"\0")
    return struct.pack(order + "II", kind, len(payload)) + payload + b"\0" * (-len(payload) % 8)


def _matrix(order, mclass, dims, name, data, compress):
    """One variable: array flags (class), dimensions, name, then the ``data`` elements."""
    body = (_element(order, 6, struct.pack(order + "II", mclass, 0))
            + _element(order, 5, struct.pack(order + f"{len(dims)}i", *dims))
            + _element(order, 1, name.encode()) + data)
    matrix = struct.pack(order + "II", 14, len(body)) + body
    if not compress:
        return matrix
    packed = zlib.compress(matrix)
    return struct.pack(order + "II", 15, len(packed)) + packed


def _double_matrix(order, name, array, compress):
    data = _element(order, 9, array.astype(order + "f8").tobytes(order="F"))
    return _matrix(order, 6, array.shape, name, data, compress)


def _char_matrix(order, name, rows, compress):
    """Rows of equal length as MATLAB -v6 writes char: miUINT16 code units, column-major."""
    codes = np.array([[ord(c) for c in row] for row in rows], dtype=order + "u2")
    data = _element(order, 4, codes.tobytes(order="F"))
    return _matrix(order, 4, codes.shape, name, data, compress)


def _built_file(order, variables, compress=False, chars=None):
    header = b"MATLAB 5.0 MAT-file, built by a test".ljust(116) + b"\0" * 8
    header += struct.pack(order + "H", 0x0100) + (b"IM" if order == "<" else b"MI")
    return (header + b"".join(_double_matrix(order, n, a, compress) for n, a in variables.items())
            + b"".join(_char_matrix(order, n, r, compress) for n, r in (chars or {}).items()))


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zlib"])
@pytest.mark.parametrize("order", ["<", ">"], ids=["little-endian", "big-endian"])
def test_byte_built_files_of_either_byte_order(tmp_path, order, compress):
    x = np.arange(6.0).reshape(2, 3) - 2.5
    cube = np.arange(24.0).reshape(2, 3, 4)
    path = tmp_path / "built.mat"
    chars = {"varlab": ["  time ", "  beta ", "  p    "], "name": ["Twin Otter"]}
    path.write_bytes(_built_file(order, {"x": x, "dt": np.array([[0.02]]), "cube": cube},
                                 compress, chars))
    mat = read_mat(path)
    np.testing.assert_array_equal(mat["x"], x)
    np.testing.assert_array_equal(mat["cube"], cube)
    assert mat["dt"] == 0.02 and isinstance(mat["dt"], float)
    assert mat["x"].dtype == np.float64 and mat["x"].dtype.isnative
    assert mat["varlab"].tolist() == chars["varlab"] and mat["name"] == "Twin Otter"
    _assert_reads_as_scipy(path)


def test_sixteen_bit_characters_are_utf16_code_units(tmp_path):
    """MATLAB's char is UTF-16; scipy keeps only the low byte of each, so the reference here
    is the text itself."""
    path = tmp_path / "greek.mat"
    path.write_bytes(_built_file("<", {}, chars={"label": ["\u03b2 (\u00b0)"],
                                                 "rows": ["\u03b1\u03b2", "p\u00b2"]}))
    mat = read_mat(path)
    assert mat["label"] == "\u03b2 (\u00b0)"
    assert mat["rows"].tolist() == ["\u03b1\u03b2", "p\u00b2"]


# ------------------------------------------------------------------- refused or handed on
def _one_line_error(path, *words):
    with pytest.raises(DataError) as caught:
        read_mat(path)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message, message
    for word in words:
        assert word in message, message


def test_a_truncated_file_is_refused_in_one_line(tmp_path):
    whole = (data_folder() / "totter_f1_017_data.mat").read_bytes() if (
        data_folder() / "totter_f1_017_data.mat").is_file() else _built_file(
        "<", {"x": np.ones((50, 40))})
    for keep in (60, 130, len(whole) // 2, len(whole) - 3):
        path = tmp_path / f"cut{keep}.mat"
        path.write_bytes(whole[:keep])
        _one_line_error(path, "MATLAB")


def test_a_truncated_compressed_file_is_refused_in_one_line(tmp_path):
    path = tmp_path / "z.mat"
    scipy.io.savemat(path, {"z": np.random.default_rng(1).standard_normal((40, 30))},
                     do_compression=True)
    whole = path.read_bytes()
    path.write_bytes(whole[:-100])
    _one_line_error(path, "MATLAB", "truncated")


@pytest.mark.parametrize("content", [b"t,beta,p\n0,1,2\n" * 20, b"\xff" * 300, b"MATL"],
                         ids=["csv text", "bytes", "short"])
def test_a_file_that_is_not_a_mat_file_is_refused_in_one_line(tmp_path, content):
    path = tmp_path / "not.mat"
    path.write_bytes(content)
    _one_line_error(path, "MATLAB")


def test_a_matlab_73_file_is_refused_naming_hdf5(tmp_path):
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116)
    path = tmp_path / "v73.mat"
    path.write_bytes(header + b"\0" * 8 + struct.pack("<H", 0x0200) + b"IM" + b"\x89HDF" * 64)
    _one_line_error(path, "7.3", "HDF5")


def test_content_beyond_this_reader_is_read_by_scipy(tmp_path):
    sparse = tmp_path / "sparse.mat"
    scipy.io.savemat(sparse, {"s": scipy.sparse.csc_array(np.eye(3)), "x": np.arange(3.0)})
    mat = read_mat(sparse)
    np.testing.assert_array_equal(mat["s"].toarray(), np.eye(3))
    np.testing.assert_array_equal(mat["x"], np.arange(3.0))
    version4 = tmp_path / "v4.mat"
    scipy.io.savemat(version4, {"x": np.arange(6.0).reshape(2, 3)}, format="4")
    np.testing.assert_array_equal(read_mat(version4)["x"], np.arange(6.0).reshape(2, 3))
