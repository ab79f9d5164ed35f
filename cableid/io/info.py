"""``cableid log info``: what a log holds, how cableid reads it, and a topic map to start from.

:func:`describe_log` lists every topic (type, encoding, count, rate, time span, joint names,
child frames, array lengths) whether or not the topic map's streams are there, then describes
the streams cableid reads (samples, rate, gaps, damage) and collects what stops them from
being read as problems, instead of failing before anything is shown.
:func:`suggest_topic_map` guesses a topic map from the listing (see :mod:`cableid.io.suggest`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cableid.errors import CableidError, MissingStreamError
from cableid.io.align import gaps
from cableid.io.reader import Scan, TopicStats, scan
from cableid.io.robotfile import as_robot
from cableid.io.topics import STREAMS, TopicMap, as_topic_map

if TYPE_CHECKING:
    from cableid.model.robot import Robot

_DIMENSION_FROM = {
    "robot": "from the robot file",
    "attachment": "from the robot file attached to the log",
    "pose": "from the pose data",
    "default": "no pose stream, no robot file: spatial assumed",
}
_MAX_JOINTS_SHOWN = 24


@dataclass
class LogDescription:
    """What :func:`describe_log` found.

    Attributes
    ----------
    scan : Scan
        The pass over the log (streams read, per-topic facts).
    text : str
        The description (what ``cableid log info`` prints).
    problems : list of CableidError
        What stops a stream from being read (a missing topic the topic map names, cable names
        that do not match the robot, a missing field ...), in stream order. A default topic
        that is not in the log is not a problem when no topic map was given: it is said in
        ``text``.
    """

    scan: Scan
    text: str
    problems: list[CableidError] = field(default_factory=list)


def _fmt_rate(rate: float) -> str:
    return "-" if not np.isfinite(rate) else f"{rate:.1f} Hz"


def _topic_line(st: TopicStats, t0: int) -> list[str]:
    """The listing of one topic: type, encoding, count, rate, time span; its facts."""
    types = ", ".join(sorted(st.schemas)) or "no schema"
    span = ""
    if st.first_log_ns is not None and st.last_log_ns is not None:
        span = (f", {(st.first_log_ns - t0) * 1e-9:.3f} to {(st.last_log_ns - t0) * 1e-9:.3f} s")
    lines = [f"  {st.topic}: {types} [{', '.join(sorted(st.encodings))}]; {st.messages} "
             f"messages, {_fmt_rate(st.rate)}{span}"]
    if st.joint_sets:
        joints = st.joints
        shown = ", ".join(joints[:_MAX_JOINTS_SHOWN])
        more = f" ... ({len(joints)} in all)" if len(joints) > _MAX_JOINTS_SHOWN else ""
        lines.append(f"    joints: {shown}{more}")
        if len(st.joint_sets) > 1:
            sets = "; ".join(f"[{', '.join(names)}] in {k}"
                             for names, k in st.joint_sets.most_common(4))
            lines.append(f"    joint sets ({len(st.joint_sets)}, messages of different "
                         f"publishers?): {sets}")
        if st.fields:
            lines.append("    arrays: " + ", ".join(f"{name} in {st.fields[name]}"
                                                 for name in ("position", "velocity", "effort")
                                                 if st.fields.get(name)))
    if st.child_frames:
        lines.append("    child frames: " + ", ".join(f"{c or '(empty)'} ({k})"
                                                     for c, k in st.child_frames.most_common()))
    if st.array_lengths:
        lines.append("    elements: " + ", ".join(f"{n} in {k} messages"
                                                for n, k in sorted(st.array_lengths.items())))
    return lines


def _stream_lines(s: Scan, role: str, t0: int, problem: CableidError | None,
                  explicit: bool) -> list[str]:
    topic = s.topics.topic_of(role)
    if topic is None:  # tension from the cable state's effort
        return []
    d = s.streams.get(role)
    if d is None:
        dropped = s.report.streams_dropped.get(role)
        if dropped:
            return [f"{role}: {dropped}"]
        if problem is not None and not (isinstance(problem, MissingStreamError)
                                        and topic not in s.stats and not explicit):
            return [f"{role}: {topic}: cannot be read: {problem}"]
        if topic in s.stats:
            return [f"{role}: {topic} has no messages"]
        hint = ("" if role in ("command", "tension") or explicit else
                " (give its topic in a topic map: --topics MAP.toml; "
                "`cableid log info LOG --suggest-topics` proposes one"
                + ("; without a pose stream the log is self-calibrated)" if role == "pose"
                   else ")"))
        return [f"{role}: {topic} not in the log{hint}"]
    r = d.report
    t = (d.stamp_ns - t0) * 1e-9
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    rate = (t.size - 1) / span if span > 0 else float("nan")
    g, med = gaps(t)
    kind = ", ".join(r.types) if r.types else ""
    lines = [f"{role}: {topic} [{', '.join(r.encodings)}; {kind}]"
             + (f" child frame {r.child_frame}" if r.child_frame else "")]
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
        tension = ("own stream" if s.topics.tension is not None
                   else "yes" if d.effort is not None else "no")
        lines.append(f"  velocity: {'yes' if d.velocity is not None else 'no'}; "
                     f"tension: {tension}")
    if role == "pose" and r.axis_spread:
        lines.append("  motion (2-98 %): " + ", ".join(
            f"{a} {v:.3f} m" for a, v in zip("xyz", r.axis_spread, strict=False))
            + (" (z not used: planar robot)" if s.dimension == 2 else ""))
    if role == "pose":
        lines.append(f"  orientation: {'yes' if d.orientation is not None else 'no'}"
                     + (f"; latency {s.topics.pose_settings.latency * 1e3:g} ms taken out"
                        if s.topics.pose_settings.latency else ""))
    if r.ignored_joints:
        lines.append(f"  joints ignored (not cables): {', '.join(r.ignored_joints)}")
    if r.skipped:
        what = ("without the platform's transform" if role == "pose"
                else "without the cables' joints")
        lines.append(f"  skipped: {r.skipped} messages {what}")
    damage = [f"{r.nonfinite} NaN/inf dropped" if r.nonfinite else "",
              f"{r.stamp_outliers} stamps far from the rest dropped" if r.stamp_outliers
              else "",
              f"{r.reordered} out of order (sorted)" if r.reordered else "",
              f"{r.duplicates} repeated stamps dropped" if r.duplicates else "",
              f"{r.log_time_stamps} zero stamps (log time used)" if r.log_time_stamps else "",
              *(f"{name} not used" for name in r.fields_dropped),
              *(f"{name} masked" for name in r.columns_masked),
              f"orientation invalid in {r.orientation_invalid} samples"
              if r.orientation_invalid else ""]
    damage = [x for x in damage if x]
    lines.append(f"  damage: {'; '.join(damage) if damage else 'none'}")
    return lines


def describe_log(
    path: str | os.PathLike[str],
    topics: TopicMap | str | os.PathLike[str] | None = None,
    robot: Robot | str | os.PathLike[str] | None = None,
) -> LogDescription:
    """Describe a log: its topics, and the streams cableid reads from it.

    Parameters
    ----------
    path : path-like
        MCAP file or rosbag2 directory.
    topics : TopicMap or path of a topic map, optional
    robot : Robot or path of a robot file, optional
        When given, the cables are checked against it and it gives the dimension (else both
        are taken from the log, as :func:`cableid.io.read_run` does without a robot).

    Returns
    -------
    LogDescription
        ``text``: file facts, every topic (type, encoding, messages, rate, time span, joints,
        child frames, array lengths), one block per stream (topic, samples, rate, gaps,
        ignored joints, damage); ``problems``: what stops a stream from being read.

    Raises
    ------
    InputFileNotFoundError, NotMcapError, TopicMapError, RobotFileError
        A log, topic map or robot file that cannot be read at all.
    """
    rob = None if robot is None else as_robot(robot)
    tm = as_topic_map(topics)
    explicit = topics is not None
    s = scan(path, tm, None if rob is None else rob.cable_names,
             None if rob is None else rob.dimension, survey=True, keep_going=True)
    w = s.walk
    log_times = [st.first_log_ns for st in s.stats.values() if st.first_log_ns is not None]
    starts = [int(d.stamp_ns[0]) for d in s.streams.values()]
    ends = [int(d.stamp_ns[-1]) for d in s.streams.values()]
    t0 = min(starts) if starts else (min(log_times) if log_times else 0)
    src = s.source
    if src.bag:
        files = ", ".join(f.name for f in src.files)
        order = "start times in metadata.yaml" if src.order == "metadata" else "by name"
        plural = "s" if len(src.files) > 1 else ""
        what = (f"rosbag2 directory, {len(src.files)} file{plural} in time order ({order}): "
                f"{files}; ")
    else:
        what = ""
    lines = [
        f"log: {s.path} ({what}{w.size / 1e6:.2f} MB, {w.chunks} chunks"
        f"{', profile ' + w.profile if w.profile else ''})",
    ]
    if starts:
        lines.append(f"duration: {(max(ends) - t0) * 1e-9:.3f} s from {t0} ns (UNIX epoch)")
    elif log_times:
        last = max(st.last_log_ns for st in s.stats.values() if st.last_log_ns is not None)
        lines.append(f"duration: {(last - t0) * 1e-9:.3f} s of log time from {t0} ns "
                     "(UNIX epoch)")
    if s.cable_names:
        lines.append(f"cables: {', '.join(s.cable_names)}")
    lines.append(f"dimension: {s.dimension} ({_DIMENSION_FROM[s.dimension_from]})")
    lines.append(f"footer: {'yes' if w.footer else 'no'}"
                 + (f"; TRUNCATED at byte {w.truncated_at}: {w.truncated_reason}"
                    if w.truncated else ""))
    lines.append(f"topics ({len(s.stats)}):")
    for _topic, st in sorted(s.stats.items()):
        lines.extend(_topic_line(st, t0))
    problems: list[CableidError] = []
    for role in STREAMS:
        err = s.problems.get(role)
        lines.extend(_stream_lines(s, role, t0, err, explicit))
        if err is None:
            continue
        topic = s.topics.topic_of(role)
        missing_default = (isinstance(err, MissingStreamError) and topic not in s.stats
                           and not explicit)
        if not missing_default:
            problems.append(err)
    if w.attachments:
        lines.append(f"attachments: {', '.join(sorted(w.attachments))}")
    if w.metadata:
        lines.append(f"metadata: {', '.join(sorted(w.metadata))}")
    return LogDescription(s, "\n".join(lines), problems)


def log_info_text(
    path: str | os.PathLike[str],
    topics: TopicMap | str | os.PathLike[str] | None = None,
    robot: Robot | str | os.PathLike[str] | None = None,
) -> str:
    """:func:`describe_log`'s text; its first problem, if any, raised.

    Raises
    ------
    The errors of :func:`describe_log`, and the first of its ``problems``.
    """
    d = describe_log(path, topics, robot)
    if d.problems:
        raise d.problems[0]
    return d.text


def suggest_topic_map(
    path: str | os.PathLike[str],
    robot: Robot | str | os.PathLike[str] | None = None,
) -> str:
    """A topic map (TOML text with comments) guessed from what the log holds.

    See :func:`cableid.io.suggest.suggest` for how the streams are guessed; the comments say
    what was guessed and what to check.
    """
    from cableid.io.suggest import suggest

    rob = None if robot is None else as_robot(robot)
    s = scan(path, None, None, None if rob is None else rob.dimension, survey=True,
             keep_going=True)
    return suggest(s, rob)
