"""Small file helpers shared by every reader and writer: the guarded opener for input files,
the guarded TOML loader, output-path checks and atomic output.

Every input path goes through :func:`check_readable` (or :func:`open_input`, which calls it):
regular files only (a FIFO is never opened for reading, so it cannot hang a run), path and
name lengths within the system's limits, and every ``OSError`` turned into one line naming the
path. Every output path goes through :func:`check_writable` before the work starts and is
written through :func:`atomic_output` (a temporary file named with the process id, moved into
place on success; stale temporaries of killed runs are removed).

Light on purpose (standard library only): the CLI imports it for its cheap checks before the
numerical stack is loaded.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import stat
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

from cableid.errors import (
    CableidError,
    InputFileNotFoundError,
    InputTooLargeError,
    OutputPathError,
)

PATH_MAX = 4096
"""Longest path (bytes, with the terminating NUL) the system accepts (Linux)."""
NAME_MAX = 255
"""Longest file name (one path component, bytes) the system accepts (Linux)."""
MAX_TOML_BYTES = 1 << 20
"""Largest robot file, topic map or pipeline file read (1 MiB; real ones are a few KB)."""
MAX_TOML_DEPTH = 32
"""Deepest nesting of tables and arrays in a TOML file (real ones nest 3 deep)."""
MAX_TOML_INT = 2**63 - 1
"""Largest integer magnitude in a TOML file (int64, as the TOML specification fixes)."""
MAX_TEXT_BYTES = 1 << 30
"""Largest text input (a CSV of samples) read into memory (1 GiB)."""


def _limit(name: str, default: int) -> int:
    try:
        value = os.pathconf("/", name)
    except (OSError, ValueError, AttributeError):
        return default
    return int(value) if value and value > 0 else default


_PATH_MAX = _limit("PC_PATH_MAX", PATH_MAX)
_NAME_MAX = _limit("PC_NAME_MAX", NAME_MAX)


def _kind(mode: int) -> str:
    """What a non-regular file is, for a message."""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _name_problem(p: Path) -> str:
    """What is wrong with the length of path ``p`` or of one of its names ('' when nothing)."""
    raw = os.fsencode(str(p))
    if len(raw) >= _PATH_MAX:
        return f"path longer than the system's limit ({len(raw)} bytes, {_PATH_MAX - 1} at most)"
    for part in raw.split(b"/"):
        if len(part) > _NAME_MAX:
            return (f"file name longer than the system's limit ({len(part)} bytes, "
                    f"{_NAME_MAX} at most)")
    return ""


def _short(p: Path) -> str:
    """``p`` for a message: a path longer than 200 characters shown by its ends."""
    s = str(p)
    return s if len(s) <= 200 else f"{s[:80]}...{s[-80:]}"


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def check_readable(path: str | os.PathLike[str], what: str = "file") -> Path:
    """Return ``path`` as a :class:`Path` after checking it is an existing, readable regular file.

    The file is looked at with ``stat`` and opened non-blocking, so a FIFO or a device given
    as an input is refused at once instead of hanging or feeding endless bytes.

    Parameters
    ----------
    path : path-like
    what : str
        What the file is, for the message (``"log"``, ``"robot file"`` ...).

    Raises
    ------
    InputFileNotFoundError
        If the path does not exist, is a directory, a FIFO, a device or a socket, is longer
        than the system allows, or cannot be opened for reading (the message names the path).
    """
    p = Path(path)
    problem = _name_problem(p)
    if problem:
        raise InputFileNotFoundError(f"{what} cannot be read: {_short(p)} ({problem})")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputFileNotFoundError(f"{what} not found: {p}") from None
    except OSError as err:
        if err.errno == errno.ENOTDIR:
            raise InputFileNotFoundError(
                f"{what} not found: {p} (a parent of it is a file, not a directory)") from None
        raise InputFileNotFoundError(f"{what} cannot be read: {p} ({_reason(err)})") from None
    except ValueError as err:  # a NUL byte in the path
        raise InputFileNotFoundError(f"{what} cannot be read: {p!r} ({err})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileNotFoundError(f"{what} is a directory, expected a file: {p}")
    if not stat.S_ISREG(st.st_mode):
        raise InputFileNotFoundError(
            f"{what} is {_kind(st.st_mode)}, expected a regular file: {p}")
    fd = _open_regular(p, what)
    os.close(fd)
    return p


def _open_regular(p: Path, what: str) -> int:
    """A read-only descriptor on regular file ``p`` (opened without blocking, checked again
    after opening, so a file swapped for a FIFO meanwhile is refused too)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(p, flags)
    except OSError as err:
        raise InputFileNotFoundError(f"{what} cannot be read: {p} ({_reason(err)})") from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError as err:
        os.close(fd)
        raise InputFileNotFoundError(f"{what} cannot be read: {p} ({_reason(err)})") from None
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise InputFileNotFoundError(f"{what} is {_kind(mode)}, expected a regular file: {p}")
    return fd


@contextlib.contextmanager
def open_input(path: str | os.PathLike[str], what: str = "file",
               max_bytes: int | None = None) -> Iterator[BinaryIO]:
    """Open an input file for binary reading through the guarded checks.

    Parameters
    ----------
    path : path-like
    what : str
        What the file is, for messages.
    max_bytes : int, optional
        Refuse a file larger than this.

    Yields
    ------
    file object
        Opened ``"rb"``; an ``OSError`` while it is read becomes an
        :class:`InputFileNotFoundError` naming the path.

    Raises
    ------
    InputFileNotFoundError
        As :func:`check_readable`, or on a read error.
    InputTooLargeError
        If the file is larger than ``max_bytes``.
    """
    p = Path(path)
    check_readable(p, what)
    fd = _open_regular(p, what)
    try:
        size = os.fstat(fd).st_size
    except OSError as err:
        os.close(fd)
        raise InputFileNotFoundError(f"{what} cannot be read: {p} ({_reason(err)})") from None
    if max_bytes is not None and size > max_bytes:
        os.close(fd)
        raise InputTooLargeError(f"{what} {p} is {size} bytes, more than a {what} can be "
                                 f"({max_bytes} at most)")
    fh = os.fdopen(fd, "rb")
    try:
        yield fh
    except OSError as err:
        if isinstance(err, CableidError):
            raise
        raise InputFileNotFoundError(f"{what} cannot be read: {p} ({_reason(err)})") from None
    finally:
        fh.close()


def read_input_bytes(path: str | os.PathLike[str], what: str = "file",
                     max_bytes: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of an input file (at most ``max_bytes``), through :func:`open_input`."""
    with open_input(path, what, max_bytes) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:  # grew while read
        raise InputTooLargeError(f"{what} {path} is more than {max_bytes} bytes")
    return data


def read_input_text(path: str | os.PathLike[str], what: str = "file",
                    max_bytes: int = MAX_TEXT_BYTES, encoding: str = "utf-8",
                    error: type[CableidError] = InputFileNotFoundError) -> str:
    """The text of an input file (UTF-8 by default); not text raises ``error`` naming it."""
    data = read_input_bytes(path, what, max_bytes)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise error(f"{path}: not a text (UTF-8) {what} ({err.reason} at byte "
                    f"{err.start})") from None


def load_toml(path: str | os.PathLike[str], what: str,
              error: type[CableidError]) -> dict[str, Any]:
    """Read a TOML file through the guarded opener, with limits on what it may hold.

    At most :data:`MAX_TOML_BYTES` bytes, tables and arrays nested at most
    :data:`MAX_TOML_DEPTH` deep, integers within int64.

    Raises
    ------
    InputFileNotFoundError
        As :func:`check_readable`.
    InputTooLargeError
        If the file is larger than the limit.
    error
        (The caller's error class) if the file is not UTF-8 TOML or breaks a limit; the message
        starts with the path and says ``not a valid TOML {what}``.
    """
    p = Path(path)
    data = read_input_bytes(p, what, MAX_TOML_BYTES)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"{p}: not a valid TOML {what} (not UTF-8 text: {err.reason} at byte "
                    f"{err.start})") from None
    return loads_toml(text, f"{p}", what, error)


def loads_toml(text: str, where: str, what: str,
               error: type[CableidError]) -> dict[str, Any]:
    """Parse TOML ``text`` with the limits of :func:`load_toml` (``where`` starts messages)."""
    if len(text) > MAX_TOML_BYTES:
        raise error(f"{where}: {len(text)} characters, more than a {what} can be "
                    f"({MAX_TOML_BYTES} at most)")
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError, ValueError, MemoryError) as err:
        reason = ("nested too deep" if isinstance(err, RecursionError)
                  else f"{err}" if not isinstance(err, MemoryError) else "too large")
        raise error(f"{where}: not a valid TOML {what} ({reason})") from None
    problem = _toml_problem(data)
    if problem:
        raise error(f"{where}: not a valid TOML {what} ({problem})")
    return data


def _toml_problem(data: dict[str, Any]) -> str:
    """What breaks the limits in parsed TOML (iteratively: no recursion on hostile input)."""
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        value, depth, key = stack.pop()
        if depth > MAX_TOML_DEPTH:
            return f"tables and arrays nested more than {MAX_TOML_DEPTH} deep"
        if isinstance(value, dict):
            stack.extend((v, depth + 1, f"{key}.{k}" if key else str(k))
                         for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, depth + 1, key) for v in value)
        elif isinstance(value, int) and not isinstance(value, bool):
            if abs(value) > MAX_TOML_INT:
                return f"integer out of range at {key or 'top level'} (int64 at most)"
    return ""


def _output_problem(p: Path, what: str) -> str:
    """What stops a file being written at ``p`` ('' when nothing is found)."""
    problem = _name_problem(p)
    if problem:
        return f"cannot write {what} {_short(p)}: {problem}"
    try:
        st: os.stat_result | None = os.stat(p)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        st = None  # a parent is a file: found below
    except (OSError, ValueError) as err:
        reason = _reason(err) if isinstance(err, OSError) else str(err)
        return f"cannot write {what} {p}: {reason}"
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            return f"{what} is a directory, expected a file path: {p}"
        if not stat.S_ISREG(st.st_mode):
            return f"cannot write {what} {p}: it is {_kind(st.st_mode)}, not a regular file"
    parent = p.parent
    while True:
        try:
            pst = os.stat(parent)
            break
        except (FileNotFoundError, NotADirectoryError):
            if parent == parent.parent:
                return f"cannot write {what} {p}: no existing directory above it"
            parent = parent.parent
        except OSError as err:
            return f"cannot write {what} {p}: {parent}: {_reason(err)}"
    if not stat.S_ISDIR(pst.st_mode):
        return f"cannot write {what} {p}: {parent} is a file, not a directory"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot write {what} {p}: directory {parent} is not writable"
    try:
        if os.statvfs(parent).f_flag & getattr(os, "ST_RDONLY", 1):
            return f"cannot write {what} {p}: {parent} is on a read-only file system"
    except OSError:
        pass
    return ""


def check_writable(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """Return ``path`` as a :class:`Path` after checking a file can be written there.

    Meant to be called before any work starts, so that a bad output path fails at once with
    one clean message. Missing parent directories are fine (:func:`atomic_output` creates
    them); the nearest existing one must be a writable directory.

    Parameters
    ----------
    path : path-like
        The output file (need not exist; an existing regular file will be replaced).
    what : str
        What the file is, for the message (``"output"``, ``"report"`` ...).

    Raises
    ------
    OutputPathError
        If ``path`` is a directory, a FIFO or a device, a parent of it is a regular file (or
        another non-directory), a name in it is longer than the system allows, or the
        directory it would be created in is not writable (permissions, read-only file system).
    """
    p = Path(path)
    problem = _output_problem(p, what)
    if problem:
        raise OutputPathError(problem)
    return p


def check_output_dir(path: str | os.PathLike[str], what: str = "output directory") -> Path:
    """Return ``path`` after checking it is, or can be made, a writable directory.

    Raises
    ------
    OutputPathError
        If ``path`` exists and is not a directory, or the nearest existing directory is not
        writable, or a name is too long.
    """
    p = Path(path)
    problem = _name_problem(p)
    if problem:
        raise OutputPathError(f"cannot write {what} {_short(p)}: {problem}")
    try:
        st = os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        # not there yet: its parent must take it (a file named like it is what it would be)
        probe = _output_problem(p, what)
        if probe:
            raise OutputPathError(probe) from None
        return p
    except OSError as err:
        raise OutputPathError(f"cannot write {what} {p}: {_reason(err)}") from None
    if not stat.S_ISDIR(st.st_mode):
        kind = "a file" if stat.S_ISREG(st.st_mode) else _kind(st.st_mode)
        raise OutputPathError(f"{what} {p} is not a directory (it is {kind}); expected a "
                              "directory")
    problem = _output_problem(p / "x", what)
    if problem:
        raise OutputPathError(problem.replace(f" {p / 'x'}", f" {p}"))
    return p


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_TMP_RE = re.compile(r"\.(\d+)\.[^.]+\.part$")


def _tmp_prefix(name: str) -> str:
    """Prefix of the temporary files for output ``name`` (short enough for NAME_MAX)."""
    raw = os.fsencode(name)[:NAME_MAX - 40]
    return f".{os.fsdecode(raw)}."


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


def remove_stale_temporaries(target: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporaries a killed run left beside ``target``; return what was removed.

    A temporary is ``.{name}.{pid}.{random}.part``; it is stale when process ``pid`` no longer
    exists.
    """
    t = Path(target)
    prefix = _tmp_prefix(t.name)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(t.parent))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        m = _TMP_RE.search(entry.name[len(prefix) - 1:])
        if m is None or _alive(int(m.group(1))):
            continue
        with contextlib.suppress(OSError):
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], what: str = "output file") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` only on success.

    On any exception the temporary file is removed and an existing ``path`` is left untouched,
    as the contract requires of every output file. Missing parent directories are created.
    The temporary is named ``.{name}.{pid}.{random}.part``; temporaries of the same output
    left by a killed run (their process is gone) are removed first.

    Parameters
    ----------
    path : path-like
        The output file.
    what : str
        What the file is, for the message of an :class:`OutputPathError`.

    Raises
    ------
    OutputPathError
        If the file cannot be written (a directory in the way, no permission, disk full, file
        size limit ...): any ``OSError`` while the temporary file is created, written or moved
        into place, naming ``path``. cableid's own errors raised by the caller's block pass
        unchanged.
    """
    target = Path(path)
    problem = _output_problem(target, what)
    if problem:
        raise OutputPathError(problem)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(target)
        fd, tmp = tempfile.mkstemp(prefix=f"{_tmp_prefix(target.name)}{os.getpid()}.",
                                   suffix=".part", dir=target.parent)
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
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        if isinstance(err, OSError) and not isinstance(err, CableidError):
            raise _output_error(target, what, err) from err
        raise


def _output_error(target: Path, what: str, err: OSError) -> OutputPathError:
    """The error for ``err`` while writing ``target``: what :func:`check_writable` finds wrong
    with the path, else the system's reason."""
    problem = _output_problem(target, what)
    if problem:
        return OutputPathError(problem)
    if err.errno == errno.ENOSPC:
        return OutputPathError(f"cannot write {what} {target}: No space left on device "
                               "(nothing written)")
    if err.errno == errno.EFBIG:
        return OutputPathError(f"cannot write {what} {target}: File too large (the "
                               "file-size limit, ulimit -f, was reached; nothing written)")
    return OutputPathError(f"cannot write {what} {target}: {_reason(err)}")
