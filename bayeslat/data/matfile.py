"""MAT-files of version 5 (MATLAB's ``-v6`` and ``-v7``, SIDPAC's) read with numpy and zlib.

:func:`read_mat` returns the variables of a file as
``scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)`` does (without its
``__header__``, ``__version__`` and ``__globals__``), without importing ``scipy.io``,
whose import alone costs many times the reading of a SIDPAC record.

The format: a 128-byte header (text, subsystem offset, version 0x0100, and ``IM`` written
as a 16-bit word in the file's byte order), then data elements: an 8-byte tag (type, byte
count) and the data padded to 8 bytes, or a small element whose count and type share the
tag's first word and whose up to 4 bytes of data fill the second. A variable is an
miMATRIX element (array flags with the class, dimensions, name, then the data by class,
column-major) or an miCOMPRESSED element holding one zlib-compressed miMATRIX.

Read here, nested as they come: numeric classes (double, single, int8..uint64) real and
complex, logical (as its stored uint8), char, cell and struct arrays. As scipy with those
options, numbers come in the type they are stored in (MATLAB stores an integer-valued
double in the smallest integer type holding it), a char array becomes its rows as strings,
a struct element a :class:`MatStruct`, a cell array an object array, and every array is
squeezed (1 x 1 to a Python scalar, empty to 1-D). Either byte order is read; arrays come
in native order (scipy's keep the file's). 16-bit characters are UTF-16 code units
(MATLAB's char); scipy keeps their low bytes, the same text wherever it is ASCII.

What this reader does not decode, MAT-files of version 4 and variables of class sparse,
object, function handle or opaque (classdef objects), goes to scipy's reader (imported
then), so that every file read as before still does and only such files pay its import.
A MATLAB 7.3 file (HDF5, which scipy does not read either), a truncated file or one that
is not a MAT-file raises a one-line :class:`~bayeslat.errors.DataError` naming the file
and what was found.
"""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np

from bayeslat.data.record import one_line, read_bytes
from bayeslat.errors import DataError

#: data types of numbers (miINT8 .. miUINT64) -> numpy's, without byte order
_NUMBERS = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 9: "f8",
            12: "i8", 13: "u8"}
_MATRIX, _COMPRESSED, _UTF8, _UTF16, _UTF32 = 14, 15, 16, 17, 18
_CELL, _STRUCT, _CHAR = 1, 2, 4
_NUMERIC_CLASSES = range(6, 16)  # double, single, int8, uint8, ..., int64, uint64
_HANDED_TO_SCIPY = {3: "object", 5: "sparse", 16: "function handle", 17: "opaque object"}
_HEADER = 128


class MatStruct:
    """One element of a MATLAB struct: its fields as attributes, their names in order in
    ``_fieldnames`` (as scipy's ``mat_struct``)."""

    def __init__(self, fields: dict[str, object]):
        self._fieldnames = list(fields)
        self.__dict__.update(fields)


class _Malformed(ValueError):
    """Not a MAT-file of version 5, or a truncated or corrupt one (the message says why)."""


class _ForScipy(Exception):
    """Content outside this reader's scope, which scipy's reader decodes."""


def read_mat(path: str | Path) -> dict[str, object]:
    """The variables of a MAT-file, by name, as described in the module docstring.

    Raises
    ------
    DataError
        If the file cannot be read, is truncated, is not a MAT-file, or is a MATLAB 7.3
        (HDF5) file: one line naming the file and what was found.
    """
    path = Path(path)
    raw = read_bytes(path)
    try:
        return _variables(raw)
    except _ForScipy:
        return _read_with_scipy(path)
    except (ValueError, zlib.error) as exc:  # _Malformed, or numpy's or zlib's refusal
        reason = str(exc) if isinstance(exc, _Malformed) else one_line(exc)
        raise DataError(f"{path}: not a readable MATLAB file ({reason}); expected a "
                        "MAT-file of version 5 (MATLAB save -v7 or -v6)") from None


def _read_with_scipy(path: Path) -> dict[str, object]:
    # scipy.io's import costs more than the rest of an estimate's reading: only the files
    # beyond this reader pay it
    import scipy.io

    try:
        mat = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... for bad files
        raise DataError(f"{path}: not a readable MATLAB file ({one_line(exc)}); expected "
                        "a MAT-file of version 4 or 5") from None
    return {name: value for name, value in mat.items() if not name.startswith("__")}


def _variables(raw: bytes) -> dict[str, object]:
    if len(raw) >= 4 and 0 in raw[:4]:
        raise _ForScipy("version 4")  # a version-4 header starts with a small int32
    if len(raw) < _HEADER:
        raise _Malformed(f"{len(raw)} bytes, fewer than the {_HEADER}-byte header of a "
                         "MAT-file")
    order = {b"IM": "<", b"MI": ">"}.get(raw[126:128])
    if order is None:
        raise _Malformed(f"no MAT-file header: bytes 126-127 are {raw[126:128]!r}, not "
                         "'IM' or 'MI'")
    version = struct.unpack(order + "H", raw[124:126])[0]
    if version == 0x0200:
        raise _Malformed("a MATLAB 7.3 file (HDF5), which neither this reader nor scipy "
                         "reads; save it with -v7")
    if version != 0x0100:
        raise _Malformed(f"MAT-file version 0x{version:04x}; expected 0x0100")
    top = _Elements(memoryview(raw), order, _HEADER, padded=False)
    variables = {}
    while top.left() > 0:
        at = top.pos
        kind, data = top.next()
        if kind == _COMPRESSED:
            inner = _Elements(memoryview(zlib.decompress(data)), order)
            kind, data = inner.next()
        if kind != _MATRIX:
            raise _Malformed(f"data type {kind} at byte {at}; expected a variable (miMATRIX)")
        name, value = _matrix(data, order)
        if not name:
            raise _ForScipy("a function workspace")
        variables[name] = value
    return variables


class _Elements:
    """A cursor over data elements in a buffer of the file's byte ``order``."""

    def __init__(self, buffer: memoryview, order: str, pos: int = 0, padded: bool = True):
        self.buffer, self.order, self.pos, self.padded = buffer, order, pos, padded

    def left(self) -> int:
        return len(self.buffer) - self.pos

    def next(self) -> tuple[int, memoryview]:
        """(data type, data) of the next element; the cursor moves past it."""
        start = self.pos
        if self.left() < 8:
            raise _Malformed(f"truncated: a data element at byte {start} has "
                             f"{self.left()} of its 8 tag bytes")
        word, count = struct.unpack_from(self.order + "II", self.buffer, start)
        if word >> 16:  # a small element: byte count in the upper half of the first word
            small = word >> 16
            if small > 4:
                raise _Malformed(f"a small data element at byte {start} claims {small} bytes "
                                 "(at most 4)")
            self.pos = start + 8
            return word & 0xFFFF, self.buffer[start + 4:start + 4 + small]
        end = start + 8 + count
        if end > len(self.buffer):
            raise _Malformed(f"truncated: the data element at byte {start} needs {count} "
                             f"bytes, {self.left() - 8} are left")
        self.pos = start + 8 + (-(-count // 8) * 8 if self.padded else count)
        return word, self.buffer[start + 8:end]

    def numbers(self, name: str, size: int) -> np.ndarray:
        """The next element as a 1-D array of its ``size`` numbers, in native byte order."""
        kind, data = self.next()
        if kind not in _NUMBERS:
            raise _Malformed(f"data type {kind} for the values of '{name}'; expected numbers")
        dtype = np.dtype(self.order + _NUMBERS[kind])
        if len(data) != size * dtype.itemsize:
            raise _Malformed(f"'{name}' holds {len(data)} bytes for {size} values of "
                             f"{dtype.itemsize} bytes")
        return np.frombuffer(data, dtype).astype(dtype.newbyteorder("="))

    def integers(self, what: str) -> tuple[int, ...]:
        """The next element of 32-bit integers (array flags, dimensions) as Python ints."""
        kind, data = self.next()
        if kind not in (5, 6) or len(data) % 4:
            raise _Malformed(f"data type {kind} of {len(data)} bytes for {what}; expected "
                             "32-bit integers")
        return struct.unpack(f"{self.order}{len(data) // 4}{'i' if kind == 5 else 'I'}", data)

    def text(self, what: str) -> str:
        """The next element as text (names: ASCII, in miINT8 or, in some files, miUTF8)."""
        kind, data = self.next()
        if kind not in (1, 2, _UTF8):
            raise _Malformed(f"data type {kind} for {what}; expected characters")
        return bytes(data).decode("latin-1")


def _matrix(data: memoryview, order: str) -> tuple[str, object]:
    """(name, value) of the miMATRIX element whose data are ``data``."""
    if not len(data):
        return "", np.array([])  # an empty matrix, as a cell or a field may hold
    elements = _Elements(data, order)
    flags = elements.integers("the array flags")
    if len(flags) != 2:
        raise _Malformed(f"{len(flags)} words of array flags; expected 2")
    mclass, complex_ = flags[0] & 0xFF, bool(flags[0] >> 11 & 1)
    if mclass in _HANDED_TO_SCIPY:
        raise _ForScipy(_HANDED_TO_SCIPY[mclass])
    dims = elements.integers("the dimensions")
    if len(dims) < 2 or min(dims) < 0:
        raise _Malformed(f"dimensions {dims}; expected two or more sizes >= 0")
    name = elements.text("the name of an array")
    size = math.prod(dims)
    if mclass in _NUMERIC_CLASSES:
        value = elements.numbers(name, size)
        if complex_:
            imaginary = elements.numbers(name, size)
            value = value.astype("c8" if value.itemsize == 4 else "c16")  # as scipy's
            value.imag = imaginary
        return name, _squeeze(value.reshape(dims, order="F"))
    if mclass == _CHAR:
        return name, _strings(elements, dims, size, name)
    if mclass == _CELL:
        if 8 * size > elements.left():  # each cell is an element of 8 bytes or more
            raise _Malformed(f"'{name}' claims {size} cells in {elements.left()} bytes")
        cells = np.empty(size, dtype=object)
        for i in range(size):
            cells[i] = _member(elements, name)
        return name, _squeeze(cells.reshape(dims, order="F"))
    if mclass == _STRUCT:
        width = elements.integers("the field-name length")
        if len(width) != 1 or width[0] <= 0:
            raise _Malformed(f"field-name length {list(width)} of '{name}'")
        names = elements.text(f"the field names of '{name}'")
        fields = [names[i:i + width[0]].split("\0")[0] for i in range(0, len(names), width[0])]
        if 8 * size * len(fields) > elements.left():
            raise _Malformed(f"'{name}' claims {size} x {len(fields)} fields in "
                             f"{elements.left()} bytes")
        items = np.empty(size, dtype=object)
        for i in range(size):
            items[i] = MatStruct({field: _member(elements, name) for field in fields})
        return name, _squeeze(items.reshape(dims, order="F"))
    raise _Malformed(f"array class {mclass} of '{name}'")


def _member(elements: _Elements, parent: str) -> object:
    """The value of the next miMATRIX element, a cell or a field of ``parent``."""
    kind, data = elements.next()
    if kind != _MATRIX:
        raise _Malformed(f"data type {kind} in '{parent}'; expected an array (miMATRIX)")
    return _matrix(data, elements.order)[1]


def _strings(elements: _Elements, dims: tuple[int, ...], size: int, name: str) -> object:
    """A char array as scipy gives it: strings along its last dimension (trailing NULs
    dropped, as numpy drops them), squeezed; a single row is one ``str``."""
    kind, data = elements.next()
    endian = "le" if elements.order == "<" else "be"
    if not size:
        return np.empty(0, dtype="U1")  # scipy's too, but for a 0 x N array's 'UN'
    if not len(data):
        raise _ForScipy("characters without data")  # scipy takes them for blanks
    if kind == 4:  # miUINT16: UTF-16 code units, a character each
        codes = np.frombuffer(data, elements.order + "u2").astype(np.uint32)
        text = "".join(codes.view("U1").tolist())
    elif kind in (1, 2, _UTF8, _UTF16, _UTF32):
        codec = {1: "ascii", 2: "ascii", _UTF8: "utf-8", _UTF16: f"utf-16-{endian}",
                 _UTF32: f"utf-32-{endian}"}[kind]
        text = bytes(data).decode(codec, "replace")
    else:
        raise _Malformed(f"data type {kind} for the characters of '{name}'")
    if len(text) != size:
        raise _Malformed(f"'{name}' holds {len(text)} characters for {size} elements")
    if size == dims[-1]:  # one row
        return text.rstrip("\0")
    chars = np.array(list(text), dtype="U1").reshape(dims, order="F")
    return _squeeze(np.ascontiguousarray(chars).view(f"U{dims[-1]}").reshape(dims[:-1]))


def _squeeze(array: np.ndarray) -> object:
    """As scipy's ``squeeze_me``: an empty array 1-D, a single element its Python scalar
    (or the object it holds), every other array without its length-1 dimensions."""
    if not array.size:
        return np.array([], dtype=array.dtype)
    array = array.squeeze()
    return array.item() if array.ndim == 0 else array
