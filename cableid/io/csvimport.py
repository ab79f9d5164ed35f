"""``cableid log import``: samples in a CSV file (firmware print-outs, spreadsheets) -> a
contract MCAP log.

Column layout (a header row, then one row per cable-state sample; ``#`` starts a comment
line; columns in any order; names are case-sensitive)::

    time                     sample time [s] (relative, or UNIX epoch seconds); optional:
                             without it, rows are samples 1 s apart
    <cable>.length           encoder cable length [m]        \\
    <cable>.length_mm        encoder cable length [mm]        | exactly one per cable: the
    <cable>.rad              motor rotation [rad]             | encoder reading (rad / deg /
    <cable>.deg              motor rotation [degrees]         | counts need the cable's spool
    <cable>.counts           encoder counts                   / in the robot file)
    <cable>.tension          measured tension [N]            (optional; for every cable or none)
    <cable>.command          commanded tension [N]           (optional; for every cable or none)
    x, y[, z]                platform position [m]           (optional; rows may leave it
                             empty: a few known poses, such as home, in a log otherwise
                             without poses are the known poses of a self-calibration)

A cable whose spool says ``encoder = "counts"`` takes ``.counts``, one with ``encoder = "rad"``
takes ``.rad`` or ``.deg``; a cable without a spool takes ``.length`` or ``.length_mm``. Rows
with an empty cell in a reading are dropped and counted (like NaN samples in a log). The log
written has the cable state (position, effort = tension), the command and, when the CSV has a
pose, the pose stream at the same stamps; without pose columns it is a self-calibration log.

Bad input (a missing file, no header, unknown or missing columns, a value that is not a
number, a cable the robot file lacks) raises :class:`~cableid.errors.CsvFormatError` naming
the column and the line; nothing is written.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cableid.errors import CsvFormatError
from cableid.io.files import read_input_text
from cableid.io.run import Run
from cableid.model.robot import Robot

READINGS = {"length": 1.0, "length_mm": 1e-3, "rad": 1.0, "deg": math.pi / 180.0, "counts": 1.0}
"""Per-cable reading columns and the factor to the log's unit (m, rad or counts)."""

PER_CABLE = (*READINGS, "tension", "command")
POSE_COLUMNS = ("x", "y", "z")
EPOCH_SECONDS = 1e8
"""Times above this [s] are UNIX epoch seconds (1973 on), else relative to the first row."""

T0_NS = 1_765_000_000_000_000_000
"""Epoch ns given to relative times."""


@dataclass(frozen=True)
class Imported:
    """A CSV file read into a run.

    Attributes
    ----------
    run : Run
    rows : int
        Data rows in the file.
    dropped : int
        Rows dropped for an empty reading.
    columns : dict of str to str
        Reading column used per cable.
    """

    run: Run
    rows: int
    dropped: int
    columns: dict[str, str]


def _split(header: list[str], path: Path) -> tuple[dict[str, dict[str, int]], dict[str, int]]:
    cables: dict[str, dict[str, int]] = {}
    other: dict[str, int] = {}
    for j, raw in enumerate(header):
        name = raw.strip()
        if name in other or any(name == f"{c}.{k}" for c, d in cables.items() for k in d):
            raise CsvFormatError(f"{path}: column {name!r} appears twice in the header")
        if name == "time" or name in POSE_COLUMNS:
            other[name] = j
            continue
        cable, dot, kind = name.rpartition(".")
        if not dot or not cable or kind not in PER_CABLE:
            raise CsvFormatError(
                f"{path}: unknown column {name!r}; expected time, <cable>.<kind> with kind one "
                f"of {', '.join(PER_CABLE)}, or pose columns {', '.join(POSE_COLUMNS)}")
        cables.setdefault(cable, {})[kind] = j
    return cables, other


def _number(cell: str, column: str, line: int, path: Path) -> float:
    text = cell.strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise CsvFormatError(f"{path}: line {line}, column {column!r}: {text!r} is not a "
                             "number") from None


def _check_unit(robot: Robot | None, cable: str, kind: str, path: Path) -> None:
    if robot is None:
        return
    spool = robot.cables[robot.cable_index(cable)].spool
    wanted = (("length", "length_mm") if spool is None else
              ("counts",) if spool.encoder == "counts" else ("rad", "deg"))
    if kind not in wanted:
        what = "no spool" if spool is None else f"a spool with encoder = {spool.encoder!r}"
        raise CsvFormatError(
            f"{path}: column {cable}.{kind}: cable {cable} has {what} in the robot file, so its "
            f"reading is {' or '.join(f'{cable}.{w}' for w in wanted)}")


def read_csv(path: str | os.PathLike[str], robot: Robot | None = None) -> Imported:
    """Read a CSV file of samples (module docstring) into a :class:`Run`.

    Parameters
    ----------
    path : path-like
    robot : Robot, optional
        Gives the cables (all must have a reading column, no other cable may), their order,
        the dimension and the reading unit of each cable (its spool). Without it the cables
        are those of the columns, in their order, and the dimension 3 unless the pose columns
        are x, y only.

    Raises
    ------
    InputFileNotFoundError
        Missing or unreadable file.
    CsvFormatError
        See the module docstring.
    """
    p = Path(path)
    text = read_input_text(p, "CSV file", encoding="utf-8-sig", error=CsvFormatError)
    lines = [(k + 1, ln) for k, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise CsvFormatError(f"{p}: no header row (the file is empty)")
    try:
        rows = list(csv.reader([ln for _, ln in lines]))
    except csv.Error as err:
        raise CsvFormatError(f"{p}: not a CSV file ({err})") from None
    header, body = rows[0], rows[1:]
    cables, other = _split(header, p)
    if not cables:
        raise CsvFormatError(f"{p}: no cable reading column (<cable>.length, .rad, .counts ...) "
                             f"in the header {header}")
    if robot is not None:
        extra = [c for c in cables if c not in robot.cable_names]
        missing = [c for c in robot.cable_names if c not in cables]
        if extra or missing:
            parts = ([f"cable(s) {', '.join(extra)} not in the robot file"] if extra else []) + (
                [f"no column for cable(s) {', '.join(missing)}"] if missing else [])
            raise CsvFormatError(f"{p}: {'; '.join(parts)}")
        names = robot.cable_names
    else:
        names = tuple(cables)
    if not body:
        raise CsvFormatError(f"{p}: a header but no data rows")
    columns: dict[str, str] = {}
    for c in names:
        kinds = [k for k in cables[c] if k in READINGS]
        if len(kinds) != 1:
            raise CsvFormatError(f"{p}: cable {c} needs exactly one reading column "
                                 f"({', '.join(f'{c}.{k}' for k in READINGS)}), got "
                                 f"{len(kinds)}")
        _check_unit(robot, c, kinds[0], p)
        columns[c] = kinds[0]
    for kind in ("tension", "command"):
        have = [c for c in names if kind in cables[c]]
        if have and len(have) != len(names):
            raise CsvFormatError(f"{p}: {kind} columns for {', '.join(have)} but not for "
                                 f"{', '.join(c for c in names if c not in have)}")
    width = len(header)
    data = np.full((len(body), width), np.nan)
    for r, row in enumerate(body):
        line = lines[r + 1][0]
        if len(row) != width:
            raise CsvFormatError(f"{p}: line {line} has {len(row)} fields, the header {width}")
        for j, cell in enumerate(row):
            data[r, j] = _number(cell, header[j].strip(), line, p)
    reading = np.stack([data[:, cables[c][columns[c]]] * READINGS[columns[c]] for c in names],
                       axis=1)
    pose_cols = [c for c in ("x", "y", "z") if c in other]
    if pose_cols and pose_cols not in (["x", "y"], ["x", "y", "z"]):
        raise CsvFormatError(f"{p}: pose columns must be x, y or x, y, z; got "
                             f"{', '.join(pose_cols)}")
    d = robot.dimension if robot is not None else (2 if pose_cols == ["x", "y"] else 3)
    if pose_cols and robot is not None and len(pose_cols) < d:
        raise CsvFormatError(f"{p}: the robot is {d}-D but the pose columns are "
                             f"{', '.join(pose_cols)}")
    ok = np.all(np.isfinite(reading), axis=1)
    t = data[:, other["time"]] if "time" in other else np.arange(len(body), dtype=float)
    if not np.all(np.isfinite(t)):
        bad = lines[int(np.flatnonzero(~np.isfinite(t))[0]) + 1][0]
        raise CsvFormatError(f"{p}: line {bad}: the time is empty")
    if "time" in other and t[ok].size and np.any(np.diff(t[ok]) <= 0):
        k = int(np.flatnonzero(np.diff(t[ok]) <= 0)[0])
        raise CsvFormatError(f"{p}: times must increase; row {k + 2} of the kept rows is at "
                             f"{t[ok][k + 1]!r} s after {t[ok][k]!r} s")
    if not np.any(ok):
        raise CsvFormatError(f"{p}: every row has an empty reading")
    t, reading = t[ok], reading[ok]
    if t[0] > EPOCH_SECONDS:
        t0_ns = int(round(t[0] * 1e9))
        t = t - t[0]
    else:
        t0_ns = T0_NS
    tension = (np.stack([data[ok, cables[c]["tension"]] for c in names], axis=1)
               if "tension" in cables[names[0]] else None)
    command = (np.stack([data[ok, cables[c]["command"]] for c in names], axis=1)
               if "command" in cables[names[0]] else None)
    pose = (np.stack([data[ok, other[c]] for c in pose_cols[:d]], axis=1) if pose_cols
            else np.empty((0, d)))
    has_pose = np.all(np.isfinite(pose), axis=1)  # rows may leave the pose empty
    run = Run(t0_ns=t0_ns, cable_names=names, dimension=d,
              pose_t=t[has_pose].copy() if pose_cols else np.empty(0), pose=pose[has_pose],
              cable_t=t,
              length=reading, tension=tension,
              command_t=None if command is None else t.copy(), command=command)
    return Imported(run=run, rows=len(body), dropped=int((~ok).sum()), columns=columns)


def import_csv(path: str | os.PathLike[str], output: str | os.PathLike[str],
               robot: Robot | None = None, *, encoding: str = "ros2") -> Imported:
    """Read a CSV file of samples and write it as a contract MCAP log (atomically).

    Raises
    ------
    CsvFormatError, InputFileNotFoundError
        See :func:`read_csv`.
    OutputPathError
        The log cannot be written.
    """
    from cableid.io.writer import write_run

    imported = read_csv(path, robot)
    write_run(output, imported.run, robot, encoding=encoding,
              metadata={"imported_from": Path(path).name})
    return imported


__all__ = ["POSE_COLUMNS", "READINGS", "Imported", "import_csv", "read_csv"]
