"""``cableid log info``: streams found, rates, duration, gaps and damage of a log."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from cableid.io.align import gaps
from cableid.io.reader import scan
from cableid.io.robotfile import as_robot
from cableid.io.topics import STREAMS, TopicMap

if TYPE_CHECKING:
    from cableid.model.robot import Robot

_DIMENSION_FROM = {
    "robot": "from the robot file",
    "attachment": "from the robot file attached to the log",
    "pose": "from the pose data",
    "default": "no pose stream, no robot file: spatial assumed",
}


def log_info_text(
    path: str | os.PathLike[str],
    topics: TopicMap | str | os.PathLike[str] | None = None,
    robot: Robot | str | os.PathLike[str] | None = None,
) -> str:
    """A human-readable description of a log.

    Parameters
    ----------
    path : path-like
        MCAP log.
    topics : TopicMap or path of a topic map, optional
    robot : Robot or path of a robot file, optional
        When given, cable names are checked against it and it gives the dimension (else both
        are taken from the log, as :func:`cableid.io.read_run` does without a robot).

    Returns
    -------
    str
        Several lines: file facts, one block per stream (topic, encoding, samples, rate,
        duration, gaps, damage) and the other topics of the log.

    Raises
    ------
    The errors of :func:`cableid.io.read_run`: a log that cableid cannot use is reported
    as an error, not described.
    """
    rob = None if robot is None else as_robot(robot)
    s = scan(path, topics, None if rob is None else rob.cable_names,
             None if rob is None else rob.dimension)
    w = s.walk
    starts = [int(d.stamp_ns[0]) for d in s.streams.values()]
    ends = [int(d.stamp_ns[-1]) for d in s.streams.values()]
    t0 = min(starts)
    lines = [
        f"log: {s.path} ({w.size / 1e6:.2f} MB, {w.chunks} chunks"
        f"{', profile ' + w.profile if w.profile else ''})",
        f"duration: {(max(ends) - t0) * 1e-9:.3f} s from {t0} ns (UNIX epoch)",
        f"cables: {', '.join(s.cable_names)}",
        f"dimension: {s.dimension} ({_DIMENSION_FROM[s.dimension_from]})",
        f"footer: {'yes' if w.footer else 'no'}"
        + (f"; TRUNCATED at byte {w.truncated_at}: {w.truncated_reason}" if w.truncated else ""),
    ]
    for role in STREAMS:
        topic = getattr(s.topics, role)
        d = s.streams.get(role)
        if d is None:
            lines.append(f"{role}: {topic} not in the log")
            continue
        r = d.report
        t = (d.stamp_ns - t0) * 1e-9
        span = float(t[-1] - t[0]) if t.size > 1 else 0.0
        rate = (t.size - 1) / span if span > 0 else float("nan")
        g, med = gaps(t)
        st = s.stats.get(topic)
        schema = ", ".join(sorted(st.schemas)) if st else ""
        lines.append(f"{role}: {topic} [{', '.join(r.encodings)}; {schema}]")
        lines.append(f"  samples: {r.kept} kept of {r.messages} messages; "
                     f"rate {rate:.1f} Hz; from {t[0]:.3f} to {t[-1]:.3f} s")
        if g.size:
            longest = float(np.max(np.diff(t)[g]))
            lines.append(f"  gaps: {g.size} longer than 3x the median period "
                         f"({med * 1e3:.2f} ms); longest {longest * 1e3:.1f} ms "
                         f"at t = {t[g[np.argmax(np.diff(t)[g])]]:.3f} s")
        else:
            lines.append("  gaps: none")
        if role == "cable_state":
            lines.append(f"  velocity: {'yes' if d.velocity is not None else 'no'}; "
                         f"tension: {'yes' if d.effort is not None else 'no'}")
        damage = [f"{r.nonfinite} NaN/inf dropped" if r.nonfinite else "",
                  f"{r.reordered} out of order (sorted)" if r.reordered else "",
                  f"{r.duplicates} repeated stamps dropped" if r.duplicates else "",
                  f"{r.log_time_stamps} zero stamps (log time used)" if r.log_time_stamps
                  else ""]
        damage = [x for x in damage if x]
        lines.append(f"  damage: {'; '.join(damage) if damage else 'none'}")
    used = {getattr(s.topics, r) for r in STREAMS}
    others = [st for topic, st in sorted(s.stats.items()) if topic not in used]
    for st in others:
        lines.append(f"other topic: {st.topic} ({st.messages} messages, "
                     f"{', '.join(sorted(st.encodings))})")
    if w.attachments:
        lines.append(f"attachments: {', '.join(sorted(w.attachments))}")
    if w.metadata:
        lines.append(f"metadata: {', '.join(sorted(w.metadata))}")
    return "\n".join(lines)
