"""Gains files of ``cableid simulate --gains FILE.toml``: read the TOML, nothing else.

The keys and their meaning are :class:`cableid.simulation.controllers.Gains`' (checked by
:func:`cableid.simulation.controllers.gains_from_mapping`); this module only owns the file.
"""

from __future__ import annotations

import os
import tomllib
from typing import Any

from cableid.errors import ControllerError
from cableid.io.files import check_readable


def read_gains_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The top-level table of a gains file (a ``[gains]`` table is accepted too).

    Raises
    ------
    InputFileNotFoundError
        If the file is missing or unreadable.
    ControllerError
        If it is not valid TOML; the message starts with the file name.
    """
    p = check_readable(path, "gains file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ControllerError(f"{p}: not a valid TOML gains file ({err})") from None
    if set(data) == {"gains"} and isinstance(data["gains"], dict):
        data = data["gains"]
    return dict(data)


__all__ = ["read_gains_file"]
