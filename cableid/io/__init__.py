"""MCAP log I/O: read the pose, cable-state and command streams, write simulated runs.

- :func:`read_run` — a log (ROS 2 CDR and/or JSON channels) as a :class:`Run` of numpy arrays
- :func:`write_run` — a :class:`Run` as an MCAP log (``ros2`` or ``json`` encoding)
- :func:`log_info_text` — streams, rates, duration, gaps and damage of a log
- :mod:`cableid.io.align` — streams of different rates onto common sample times
"""

from cableid.io.align import interpolate
from cableid.io.info import log_info_text
from cableid.io.reader import read_run, scan
from cableid.io.run import DamageReport, Run, StreamReport
from cableid.io.topics import STREAMS, TopicMap, load_topic_map
from cableid.io.writer import write_run

__all__ = [
    "STREAMS",
    "DamageReport",
    "Run",
    "StreamReport",
    "TopicMap",
    "interpolate",
    "load_topic_map",
    "log_info_text",
    "read_run",
    "scan",
    "write_run",
]
