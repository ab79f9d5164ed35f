"""Small file helpers shared by every writer: atomic output and readable-input checks."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from cableid.errors import InputFileNotFoundError, OutputPathError


def check_readable(path: str | os.PathLike[str], what: str = "file") -> Path:
    """Return ``path`` as a :class:`Path` after checking it is an existing, readable file.

    Raises
    ------
    InputFileNotFoundError
        If the path does not exist, is a directory, or cannot be opened for reading.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileNotFoundError(f"{what} not found: {p}")
    if p.is_dir():
        raise InputFileNotFoundError(f"{what} is a directory, expected a file: {p}")
    try:
        with p.open("rb"):
            pass
    except OSError as err:
        raise InputFileNotFoundError(f"{what} cannot be read: {p} ({err.strerror})") from err
    return p


def check_writable(path: str | os.PathLike[str], what: str = "output") -> Path:
    """Return ``path`` as a :class:`Path` after checking a file can be written there (minimal
    version: the path is not a directory and its parent, where it exists, is one).

    Raises
    ------
    OutputPathError
        If the path is a directory or its parent is a regular file.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{what} is a directory, expected a file path: {p}")
    parent = p.parent
    if parent.exists() and not parent.is_dir():
        raise OutputPathError(f"{what} cannot be written: {parent} is a file, not a directory")
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only on success.

    On any exception the temporary file is removed and an existing ``path`` is left untouched,
    as the contract requires of every output file.
    """
    del mode  # the caller writes the temporary path itself
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates 0600; give the file the mode a plain open() would (0666 & ~umask)
    os.chmod(tmp_path, 0o666 & ~_umask())
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise
