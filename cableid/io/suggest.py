"""Guessing a topic map from what a log holds (``cableid log info LOG --suggest-topics``).

The guesses use only the listing of a survey (:func:`cableid.io.reader.scan` with
``survey=True``): message types, rates, joint names, child frames, array lengths and topic
names. They are a start for the user to check, so every guess is written with a comment that
says why, and the alternatives that were found.

- **pose**: a topic of a pose type (PoseStamped, TransformStamped, Odometry,
  PoseWithCovarianceStamped, PoseInFrame) or a child frame of a TFMessage / FrameTransform(s)
  topic, ranked by names that suggest a platform or motion capture (``platform``, ``mocap``,
  ``vicon`` ...) and a motion-capture rate (30 Hz to 1 kHz), then by message count.
- **cable state**: a JointState topic with positions; with a robot file, the one whose joint
  names hold the robot's cable names, else the one with at least as many joints as cables
  (``[cables]`` then maps the cables to the joints that look like winches, in order).
- **command / tension**: a Float64/Float32MultiArray topic, or a JointState topic with effort
  and no positions, ranked by names (``command``, ``cmd``, ``forward`` / ``tension``,
  ``load``, ``force``, ``cell``) and element count; the cable state's own effort is the
  tension when it has one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cableid.io import cdr, jsonfmt
from cableid.io.reader import Scan, TopicStats

if TYPE_CHECKING:
    from cableid.model.robot import Robot

_POSE_HINTS = ("platform", "mocap", "vicon", "optitrack", "qualisys", "motion", "pose",
               "rigid", "body", "effector", "ee", "payload", "object")
_POSE_PENALTY = ("camera", "base_link", "map", "odom", "world", "static", "imu", "laser")
_JOINT_HINTS = ("winch", "cable", "motor", "drum", "spool", "axis", "wire", "tether")
_COMMAND_HINTS = ("command", "cmd", "forward", "setpoint", "target", "controller", "effort")
_TENSION_HINTS = ("tension", "load", "force", "cell", "wrench", "measured")
_TF_TYPES = (cdr.TF_MESSAGE, jsonfmt.FRAME_TRANSFORMS)
_ONE_CHILD = (cdr.TRANSFORM_STAMPED, cdr.ODOMETRY, jsonfmt.FRAME_TRANSFORM)


@dataclass
class _Candidate:
    topic: str
    score: float
    messages: int
    why: str
    child: str = ""
    kind: str = ""

    @property
    def label(self) -> str:
        return f"{self.topic}" + (f" (child frame {self.child})" if self.child else "")


def _words(text: str) -> list[str]:
    return [w for w in re.split(r"[^a-z0-9]+", text.lower()) if w]


def _hits(text: str, hints: tuple[str, ...]) -> list[str]:
    words = _words(text)
    return [h for h in hints if any(w == h or (len(h) > 3 and h in w) for w in words)]


def _rank(cands: list[_Candidate]) -> list[_Candidate]:
    return sorted(cands, key=lambda c: (-c.score, -c.messages, c.topic, c.child))


def _pose_candidates(s: Scan) -> list[_Candidate]:
    out = []
    for topic, st in s.stats.items():
        types = st.schemas
        kinds = types & set(cdr.POSE_TYPES + jsonfmt.POSE_TYPES)
        if not kinds and "json" in st.encodings and not types:
            continue
        if not kinds:
            continue
        kind = sorted(kinds)[0]
        children = ([(c, k) for c, k in st.child_frames.items()]
                    if kind in _TF_TYPES or kind in _ONE_CHILD else [("", st.messages)])
        if kind in _TF_TYPES and not children:
            continue
        for child, count in children:
            name = f"{topic} {child}"
            hits = _hits(name, _POSE_HINTS)
            bad = _hits(name, _POSE_PENALTY)
            rate = st.rate * (count / st.messages if st.messages else 0.0)
            score = 2.0 * len(hits) - 1.5 * len(bad) + (1.0 if 30 <= rate <= 1000 else 0.0)
            if topic == "/platform/pose":
                score += 5.0
            why = [f"{kind}", f"{rate:.0f} Hz" if np.isfinite(rate) else "one message"]
            if hits:
                why.append(f"name: {', '.join(hits)}")
            out.append(_Candidate(topic, score, count, "; ".join(why),
                                  child if kind in _TF_TYPES or child else "", kind))
    return _rank(out)


def _joint_topics(s: Scan) -> list[TopicStats]:
    return [st for st in s.stats.values()
            if st.joint_sets and (cdr.JOINT_STATE in st.schemas
                                  or jsonfmt.JOINT_STATE in st.schemas or not st.schemas)]


def _cable_candidates(s: Scan, robot: Robot | None) -> list[tuple[_Candidate, dict[str, str]]]:
    """JointState topics with positions, and the [cables] map each would need."""
    out = []
    cables = robot.cable_names if robot is not None else None
    for st in _joint_topics(s):
        if not st.fields.get("position"):
            continue
        joints = st.joints
        hits = [j for j in joints if _hits(j, _JOINT_HINTS)]
        mapping: dict[str, str] = {}
        score = 1.0 + (1.0 if st.fields.get("position") == st.messages else 0.0)
        why = [f"JointState, {len(joints)} joints with positions, {st.rate:.0f} Hz"]
        if cables is not None:
            present = [c for c in cables if c in joints]
            if len(present) == len(cables):
                score += 10.0
                why.append("holds every cable of the robot file")
            elif len(joints) >= len(cables):
                pool = hits if len(hits) >= len(cables) else list(joints)
                mapping = dict(zip(cables, pool[: len(cables)], strict=True))
                score += 3.0 + (1.0 if len(hits) >= len(cables) else 0.0)
                why.append(f"{len(joints)} joints for {len(cables)} cables")
            else:
                score -= 5.0
                why.append(f"only {len(joints)} joints for {len(cables)} cables")
        else:
            score += 0.5 * min(len(hits), 4)
        if _hits(st.topic, ("joint", "states", "winch", "cable", "encoder")):
            score += 1.0
        if st.topic == "/cables/state":
            score += 5.0
        out.append((_Candidate(st.topic, score, st.messages, "; ".join(why)), mapping))
    out.sort(key=lambda cm: (-cm[0].score, -cm[0].messages, cm[0].topic))
    return out


def _force_candidates(s: Scan, n: int | None, hints: tuple[str, ...], other: tuple[str, ...],
                      default: str, exclude: set[str]) -> list[_Candidate]:
    """MultiArray topics and JointState topics with effort and no positions."""
    out = []
    for topic, st in s.stats.items():
        if topic in exclude:
            continue
        if st.schemas & set(cdr.ARRAY_TYPES):
            counts = set(st.array_lengths)
            kind = sorted(st.schemas & set(cdr.ARRAY_TYPES))[0]
            fits = n is None or any(k >= n for k in counts)
            why = [kind, f"{', '.join(map(str, sorted(counts)))} elements"]
        elif st.joint_sets and st.fields.get("effort") and not st.fields.get("position"):
            kind = cdr.JOINT_STATE
            fits = n is None or any(len(names) >= n for names in st.joint_sets)
            why = ["JointState with effort only"]
        else:
            continue
        hit = _hits(topic, hints)
        miss = _hits(topic, other)
        score = 2.0 * len(hit) - 2.0 * len(miss) + (1.0 if fits else -5.0)
        if topic == default:
            score += 5.0
        if hit:
            why.append(f"name: {', '.join(hit)}")
        why.append(f"{st.rate:.0f} Hz")
        out.append(_Candidate(topic, score, st.messages, "; ".join(why), kind=kind))
    return _rank(out)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def suggest(s: Scan, robot: Robot | None = None) -> str:
    """The suggested topic map (TOML with comments) for the surveyed log ``s``."""
    lines = [f"# Topic map suggested by `cableid log info --suggest-topics` for {s.path}.",
             "# Every entry is a guess: check it against your set-up before you identify.",
             "# (docs/contract.md, 'Topic map', says what each key means.)", ""]
    poses = _pose_candidates(s)
    cables = _cable_candidates(s, robot)
    n = robot.n_cables if robot is not None else None
    cable_topic = cables[0][0].topic if cables else None
    exclude = {cable_topic} if cable_topic else set()
    commands = _force_candidates(s, n, _COMMAND_HINTS, _TENSION_HINTS, "/cables/command",
                                 exclude)
    command = commands[0] if commands and commands[0].score > 0 else None
    if command is not None:
        exclude.add(command.topic)
    tensions = _force_candidates(s, n, _TENSION_HINTS, _COMMAND_HINTS, "", exclude)
    tension = tensions[0] if tensions and tensions[0].score > 1 else None
    cable_st = s.stats.get(cable_topic) if cable_topic else None
    state_effort = bool(cable_st and cable_st.fields.get("effort"))

    lines.append("[topics]")
    if poses:
        p = poses[0]
        lines.append(f"pose = {_toml_str(p.topic)}  # {p.why}")
        for alt in poses[1:4]:
            lines.append(f"# or pose = {_toml_str(alt.topic)}"
                         + (f" with child_frame = {_toml_str(alt.child)}" if alt.child else "")
                         + f"  ({alt.why})")
    else:
        lines.append("# pose: no topic of a pose type found (PoseStamped, TransformStamped, "
                     "TFMessage, Odometry, PoseWithCovarianceStamped, PoseInFrame, "
                     "FrameTransform(s))")
    if cables:
        c, _ = cables[0]
        lines.append(f"cable_state = {_toml_str(c.topic)}  # {c.why}")
        for alt, _m in cables[1:3]:
            lines.append(f"# or cable_state = {_toml_str(alt.topic)}  ({alt.why})")
    else:
        lines.append("# cable_state: no JointState topic with positions found")
    if command is not None:
        lines.append(f"command = {_toml_str(command.topic)}  # {command.why}")
    else:
        lines.append("# command: no command stream found (only needed to identify friction)")
    if tension is not None:
        lines.append(f"tension = {_toml_str(tension.topic)}  # {tension.why}; replaces the "
                     "cable state's effort")
    elif state_effort:
        lines.append("# tension: the cable state's effort (measured tensions) is used")
    else:
        lines.append("# tension: no load-cell stream found")

    if cables and robot is None:
        c, mapping = cables[0]
        joints = s.stats[c.topic].joints
        counts = {k for cand in (command, tension) if cand is not None
                  and cand.kind in cdr.ARRAY_TYPES for k in s.stats[cand.topic].array_lengths}
        if len(counts) == 1 and (k := counts.pop()) < len(joints):
            hits = [j for j in joints if _hits(j, _JOINT_HINTS)]
            pool = hits if len(hits) == k else list(joints[:k])
            cables[0] = (c, {j: j for j in pool})
    if cables:
        c, mapping = cables[0]
        st = s.stats[c.topic]
        if mapping:
            lines += ["", "[cables]  # robot cable = joint name in the log: CHECK the order; "
                      f"joints on {c.topic}: {', '.join(st.joints)}"]
            for cable, joint in mapping.items():
                lines.append(f"{cable} = {_toml_str(joint)}")
        elif robot is None:
            lines += ["", f"# [cables]: joints on {c.topic}: {', '.join(st.joints)}; with "
                      "--robot the cables are matched to them (map names with [cables] "
                      "cable = \"joint\")"]
    arrays = [(role, cand) for role, cand in (("command", command), ("tension", tension))
              if cand is not None and cand.kind in cdr.ARRAY_TYPES]
    if arrays:
        order = list(robot.cable_names) if robot is not None else None
        lines += ["", "[arrays]  # cable of each array element, in element order: CHECK"]
        for role, cand in arrays:
            lens = sorted(s.stats[cand.topic].array_lengths)
            if order is not None:
                lines.append(f"{role} = [{', '.join(map(_toml_str, order))}]  # "
                             f"{', '.join(map(str, lens))} elements")
            else:
                lines.append(f"# {role} = [...]  # {', '.join(map(str, lens))} elements; "
                             "default: the cable order")
    lines += ["", "[units]",
              "# length_scale = 1.0  # encoder length [m] = position * length_scale; e.g. "
              "0.001 for mm, -0.03 for rad on a 30 mm drum reeling in as it grows"]
    lines += ["", "[pose]"]
    if poses and poses[0].child:
        lines.append(f"child_frame = {_toml_str(poses[0].child)}")
    lines += ["# rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]  # robot = "
              "rotation * mocap + translation,",
              "#   e.g. a robot in a vertical plane (x, y) seen by a Z-up motion capture "
              "(x, z)",
              "# translation = [0.0, 0.0, 0.0]",
              'latency = "estimate"  # or the known lag of the pose stamps behind the '
              "encoders [s]"]
    return "\n".join(lines) + "\n"
