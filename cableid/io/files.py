"""Small file helpers shared by every reader and writer: input and output checks, atomic output.

Light on purpose (standard library only): the CLI imports it for its cheap checks before the
numerical stack is loaded.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from cableid.errors import CableidError, InputFileNotFoundError, OutputPathError


def check_readable(path: str | os.PathLike[str], what: str = "file") -> Path:
    """Return ``path`` as a :class:`Path` after checking it is an existing, readable file.

    Parameters
    ----------
    path : path-like
    what : str
        What the file is, for the message (``"log"``, ``"robot file"`` ...).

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


def check_writable(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """Return ``path`` as a :class:`Path` after checking a file can be written there.

    Meant to be called before any work starts, so that a bad output path fails at once with
    one clean message. Missing parent directories are fine (:func:`atomic_output` creates
    them); the nearest existing one must be a writable directory.

    Parameters
    ----------
    path : path-like
        The output file (need not exist; an existing file will be replaced).
    what : str
        What the file is, for the message (``"output"``, ``"report"`` ...).

    Raises
    ------
    OutputPathError
        If ``path`` is a directory, a parent of it is a regular file (or another non-directory),
        or the directory it would be created in is not writable.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{what} is a directory, expected a file path: {p}")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputPathError(f"cannot write {what} {p}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {what} {p}: directory {parent} is not writable")
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], what: str = "output file") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only on success.

    On any exception the temporary file is removed and an existing ``path`` is left untouched,
    as the contract requires of every output file. Missing parent directories are created.

    Parameters
    ----------
    path : path-like
        The output file.
    what : str
        What the file is, for the message of an :class:`OutputPathError`.

    Raises
    ------
    OutputPathError
        If the file cannot be written (a directory in the way, no permission, disk full ...):
        any ``OSError`` while the temporary file is created, written or moved into place,
        naming ``path``. cableid's own errors raised by the caller's block pass unchanged.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part",
                                   dir=target.parent)
    except OSError as err:
        raise _output_error(target, what, err) from err
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        # mkstemp creates 0600; give the file the mode a plain open() would (0666 & ~umask)
        os.chmod(tmp_path, 0o666 & ~_umask())
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException as err:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(err, OSError) and not isinstance(err, CableidError):
            raise _output_error(target, what, err) from err
        raise


def _output_error(target: Path, what: str, err: OSError) -> OutputPathError:
    """The error for ``err`` while writing ``target``: what :func:`check_writable` finds wrong
    with the path, else the system's reason."""
    try:
        check_writable(target, what)
    except OutputPathError as found:
        return found
    return OutputPathError(f"cannot write {what} {target}: {err.strerror or err}")
