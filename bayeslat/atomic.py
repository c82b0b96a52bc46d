"""Write output files all at once or not at all.

Every file bayeslat writes goes through :func:`atomic_write`: the content is written to a
temporary file in the destination folder and moved into place with :func:`os.replace`
only when the writer finished, so an interrupted run never leaves a half-written file
and never damages the file it was about to overwrite.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from bayeslat.errors import DataError, OutputExistsError


def check_writable(path: str | Path, force: bool = False) -> Path:
    """Check that ``path`` may be written; return it as a :class:`~pathlib.Path`.

    Parameters
    ----------
    path : str or Path
        The file to be written.
    force : bool
        Whether an existing file may be overwritten.

    Returns
    -------
    Path
        ``path`` as a Path.

    Raises
    ------
    DataError
        If ``path`` is a directory or its parent folder does not exist.
    OutputExistsError
        If ``path`` exists and ``force`` is false.
    """
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path}: is a directory; expected a file name to write")
    if not path.parent.is_dir():
        raise DataError(f"{path}: folder '{path.parent}' does not exist; expected an existing folder")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: exists; use --force to overwrite")
    return path


def atomic_write(path: str | Path, write_fn: Callable[[Path], object], *, force: bool = False) -> Path:
    """Write ``path`` through ``write_fn`` so that it appears complete or not at all.

    ``write_fn(tmp_path)`` writes the whole content to ``tmp_path``, a fresh empty file in
    the same folder whose name ends with the same suffix as ``path`` (so writers that look
    at the suffix still work). Only when it returns is the temporary moved onto ``path``
    with :func:`os.replace`. On any exception, including :class:`KeyboardInterrupt`, the
    temporary is removed, an existing ``path`` is left untouched and the exception
    propagates.

    Parameters
    ----------
    path : str or Path
        The file to write.
    write_fn : callable
        Called once with the temporary path; its return value is ignored.
    force : bool
        Whether an existing file may be overwritten.

    Returns
    -------
    Path
        ``path`` as a Path.

    Raises
    ------
    DataError, OutputExistsError
        As :func:`check_writable`.
    """
    path = check_writable(path, force)
    # os.urandom as secrets.token_hex does it: importing secrets (hashlib, hmac) would add
    # a few milliseconds to the start-up of every command that writes
    tmp = path.with_name(f".{path.stem}.{os.urandom(6).hex()}.tmp{path.suffix}")
    # O_EXCL: never reuse someone else's file; mode 0o666 lets the umask decide permissions.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        write_fn(tmp)
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
