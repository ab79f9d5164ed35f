"""Files and MCAP logs: the only part of cableid that reads or writes them.

- :func:`read_run` — a log (an MCAP file or a rosbag2 directory; ROS 2 CDR and/or JSON
  channels) as a :class:`Run` of numpy arrays, with or without a robot; ``Run.to_pandas()``
  for DataFrames
- :func:`log_name`, :func:`is_log`, :func:`check_log`, :func:`log_source` — what a LOG
  argument names (a file or a rosbag2 directory), the run's name
- :func:`write_run` — a :class:`Run` as an MCAP log (``ros2`` or ``json`` encoding);
  :func:`write_series` — time series (estimate histories ...) as an MCAP file
- :func:`describe_log` / :func:`log_info_text` — topics, types, rates, joints, and the streams'
  samples, gaps and damage; :func:`suggest_topic_map` — a topic map guessed from a log;
  :func:`log_duration` — a log's duration from its summary, without reading it
- :class:`TopicMap`, :class:`PoseSettings`, :func:`load_topic_map` — how to read a lab's log
  (topics, joint names, array order, units, mocap frame, latency)
- :func:`load_robot`, :func:`save_robot`, :func:`dumps_robot`, :func:`robot_from_dict`,
  :func:`robot_to_dict`, :func:`robots_equal` — robot files (TOML)
- :func:`check_readable`, :func:`check_writable`, :func:`atomic_output` — input and output files
- :mod:`cableid.io.align` — streams of different rates onto common sample times

The names are loaded on first use (PEP 562), so that importing a light module such as
:mod:`cableid.io.files` or :mod:`cableid.io.robotfile` does not load the MCAP readers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cableid.io.align import interpolate
    from cableid.io.bag import check_log, is_log, log_name, log_source
    from cableid.io.files import atomic_output, check_readable, check_writable
    from cableid.io.info import describe_log, log_info_text, suggest_topic_map
    from cableid.io.reader import log_duration, read_run
    from cableid.io.robotfile import (
        dumps_robot,
        load_robot,
        robot_from_dict,
        robot_to_dict,
        robots_equal,
        save_robot,
    )
    from cableid.io.run import DamageReport, Run, StreamReport
    from cableid.io.topics import STREAMS, PoseSettings, TopicMap, load_topic_map
    from cableid.io.writer import write_run, write_series

_HOME = {
    "interpolate": "align",
    "check_log": "bag",
    "is_log": "bag",
    "log_name": "bag",
    "log_source": "bag",
    "atomic_output": "files",
    "check_readable": "files",
    "check_writable": "files",
    "describe_log": "info",
    "log_info_text": "info",
    "suggest_topic_map": "info",
    "log_duration": "reader",
    "read_run": "reader",
    "dumps_robot": "robotfile",
    "load_robot": "robotfile",
    "robot_from_dict": "robotfile",
    "robot_to_dict": "robotfile",
    "robots_equal": "robotfile",
    "save_robot": "robotfile",
    "DamageReport": "run",
    "Run": "run",
    "StreamReport": "run",
    "STREAMS": "topics",
    "PoseSettings": "topics",
    "TopicMap": "topics",
    "load_topic_map": "topics",
    "write_run": "writer",
    "write_series": "writer",
}

__all__ = [
    "DamageReport",
    "PoseSettings",
    "Run",
    "STREAMS",
    "StreamReport",
    "TopicMap",
    "atomic_output",
    "check_log",
    "check_readable",
    "check_writable",
    "describe_log",
    "dumps_robot",
    "interpolate",
    "is_log",
    "load_robot",
    "load_topic_map",
    "log_duration",
    "log_info_text",
    "log_name",
    "log_source",
    "read_run",
    "robot_from_dict",
    "robot_to_dict",
    "robots_equal",
    "save_robot",
    "suggest_topic_map",
    "write_run",
    "write_series",
]


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOME])
