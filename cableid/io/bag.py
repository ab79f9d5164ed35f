"""What a LOG argument names: one MCAP file, or a rosbag2 directory of several, in time order.

A rosbag2 directory (``ros2 bag record -s mcap``) holds ``metadata.yaml`` beside one or more
``.mcap`` files (several when the recording was split by size or duration). Its files are
read as one run, in time order. :func:`log_source` resolves a path to its files;
:func:`log_name` gives the name of the run (the bag directory's name, or the file's stem) for
run names and reports; :func:`is_log` tells a log from other paths (for input globs).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cableid.errors import InputFileNotFoundError, InputTooLargeError, LogError
from cableid.io.files import check_readable, read_input_text

METADATA = "metadata.yaml"
"""The rosbag2 metadata file that makes a directory a bag."""
_MAX_METADATA_BYTES = 16 << 20


@dataclass(frozen=True)
class LogSource:
    """The files of one log.

    Attributes
    ----------
    path : Path
        As given: an MCAP file or a rosbag2 directory.
    files : tuple of Path
        The MCAP files, in time order (one for a plain file).
    bag : bool
        True for a rosbag2 directory.
    name : str
        :func:`log_name` of ``path``.
    order : str
        How the files were put in time order (``"metadata"``: the start times in
        ``metadata.yaml``; ``"name"``: the file names, numbers compared as numbers); empty for
        a plain file.
    """

    path: Path
    files: tuple[Path, ...]
    bag: bool
    name: str
    order: str = ""


def is_bag_dir(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is a directory holding a rosbag2 ``metadata.yaml``."""
    p = Path(path)
    try:
        return p.is_dir() and (p / METADATA).is_file()
    except (OSError, ValueError):
        return False


def is_log(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is something a LOG argument takes: a file or a rosbag2 directory.

    (Cheap: the file's content is not checked; :func:`cableid.io.read_run` does that.)
    """
    p = Path(path)
    return p.is_file() or is_bag_dir(p)


def log_name(path: str | os.PathLike[str]) -> str:
    """Name of the run a log holds: a rosbag2 directory's name, else the file name without
    ``.mcap``.

    A split file of a bag given on its own (``rec_0.mcap``) is named after itself.

    Examples
    --------
    >>> log_name("lab/2024-05-01_run3/")
    '2024-05-01_run3'
    >>> log_name("lab/excitation.mcap")
    'excitation'
    """
    p = Path(path)
    if p.name in ("", ".", ".."):
        p = p.resolve()
    if is_bag_dir(p):
        return p.name
    name = p.name
    return name[: -len(".mcap")] if name.endswith(".mcap") and len(name) > 5 else name


def _is_dir(p: Path) -> bool:
    """``p.is_dir()``, False for a path the system refuses (too long, a loop ...)."""
    try:
        return p.is_dir()
    except (OSError, ValueError):
        return False


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except (OSError, ValueError):
        return False


def _natural(path: Path) -> tuple[Any, ...]:
    """Sort key comparing the numbers in a file name as numbers (``rec_10`` after ``rec_9``)."""
    return tuple(int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name))


def _metadata(directory: Path) -> dict[str, Any]:
    meta = directory / METADATA
    try:
        text = read_input_text(meta, "rosbag2 metadata", _MAX_METADATA_BYTES, error=LogError)
    except InputTooLargeError as err:
        raise LogError(str(err)) from None
    import yaml

    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as err:
        reason = " ".join(str(err).split())
        raise LogError(f"{meta}: not valid YAML ({reason})") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise LogError(f"{meta}: no rosbag2_bagfile_information table; not a rosbag2 "
                       "metadata file")
    return info


def _start_times(info: dict[str, Any]) -> dict[str, int]:
    """Start time [epoch ns] of each file listed under ``files`` (where given)."""
    out: dict[str, int] = {}
    files = info.get("files")
    if not isinstance(files, list):
        return out
    for entry in files:
        if not isinstance(entry, dict):
            continue
        start = entry.get("starting_time")
        ns = start.get("nanoseconds_since_epoch") if isinstance(start, dict) else None
        if isinstance(entry.get("path"), str) and isinstance(ns, int) \
                and not isinstance(ns, bool):
            out[entry["path"]] = ns
    return out


def _bag(directory: Path) -> LogSource:
    info = _metadata(directory)
    storage = info.get("storage_identifier", "mcap")
    if storage != "mcap":
        hint = (" (convert it with `ros2 bag convert`, or record with `ros2 bag record -s "
                "mcap`)" if storage == "sqlite3" else "")
        raise LogError(f"{directory}: rosbag2 storage {storage!r}; cableid reads bags in mcap "
                       f"storage{hint}")
    mode = str(info.get("compression_mode") or "").lower()
    if mode == "file":
        raise LogError(f"{directory}: the bag's files are compressed whole "
                       f"({info.get('compression_format') or 'compressed'}); decompress them "
                       "first (`ros2 bag decompress`), or record with mcap's chunk compression")
    listed = info.get("relative_file_paths")
    if listed is None:
        listed = []
    if not isinstance(listed, list) or not all(isinstance(f, str) and f for f in listed):
        raise LogError(f"{directory / METADATA}: relative_file_paths must be a list of file "
                       f"names, got {listed!r}")
    files: list[Path] = []
    for rel in listed:
        f = Path(rel)
        f = f if f.is_absolute() else directory / f
        if not _exists(f) and _exists(directory / Path(rel).name):
            f = directory / Path(rel).name  # a bag moved with absolute paths in its metadata
        files.append(check_readable(f, f"bag file listed in {METADATA}"))
    if not files:  # metadata without a file list: the directory's MCAP files
        files = sorted((f for f in directory.glob("*.mcap") if f.is_file()), key=_natural)
        if not files:
            raise InputFileNotFoundError(f"log is a rosbag2 directory without .mcap files: "
                                         f"{directory}")
    starts = _start_times(info)
    known = [starts.get(rel) for rel in listed] if len(listed) == len(files) else []
    if known and all(s is not None for s in known) and len(files) > 1:
        files = [f for _, _, f in sorted(zip(known, map(_natural, files), files,
                                             strict=True))]
        order = "metadata"
    else:
        files = sorted(files, key=_natural)
        order = "name"
    if len(set(files)) != len(files):
        raise LogError(f"{directory / METADATA}: a file is listed more than once")
    return LogSource(directory, tuple(files), True, directory.name, order)


def log_source(path: str | os.PathLike[str]) -> LogSource:
    """The MCAP files of the log at ``path`` (a file, or a rosbag2 directory), in time order.

    Raises
    ------
    InputFileNotFoundError
        The path is missing or unreadable, a directory that is not a rosbag2 bag, or a file
        the bag's ``metadata.yaml`` lists is missing.
    LogError
        ``metadata.yaml`` is not valid, or the bag is not in mcap storage or is compressed
        file by file.
    """
    p = Path(path)
    if _is_dir(p):
        if not _exists(p / METADATA):
            raise InputFileNotFoundError(
                f"log is a directory without {METADATA}, expected an MCAP file or a rosbag2 "
                f"directory: {p}")
        return _bag(p)
    f = check_readable(p, "log")
    return LogSource(f, (f,), False, log_name(f))


def check_log(path: str | os.PathLike[str]) -> Path:
    """``path`` as a :class:`Path` after checking it is a readable log file or rosbag2 directory
    (the files it lists exist). The cheap check a command makes before its work starts.

    Raises
    ------
    InputFileNotFoundError, LogError
        As :func:`log_source`.
    """
    return log_source(path).path
