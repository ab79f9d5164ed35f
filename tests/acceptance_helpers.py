"""Third-party writers for the acceptance tests: robot files as TOML text, MCAP logs written
with the ``mcap`` / ``mcap_ros2`` libraries (never with cableid's own writer), and physically
consistent simulated runs computed here with numpy.

Everything follows ``/work/shared/CONTRACT.md`` only:

* dynamics ``mass * p_ddot = sum_i T_i u_i + mass * g``, ``u_i = (a_i - p) / |a_i - p|``;
* ``geometric length = encoder length + length_offset``;
* ``measured tension = commanded tension + friction(l_dot)`` with the ``stribeck`` model.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

T0_NS = 1_765_432_100_123_456_789
"""A UNIX-epoch start time [ns] (December 2025), large as real stamps are."""

# --------------------------------------------------------------------------- robot files


@dataclass(frozen=True)
class Friction:
    """Stribeck friction constants of one cable (contract's model, N, N*s/m, m/s)."""

    static_neg: float = -3.0
    coulomb_neg: float = -5.0
    static_pos: float = 3.0
    coulomb_pos: float = 5.0
    viscous: float = 20.0
    stribeck_velocity_1: float = 0.01
    stribeck_velocity_2: float = 0.05
    deadband: float = 0.002

    IDENTIFIED = ("static_neg", "coulomb_neg", "static_pos", "coulomb_pos", "viscous")

    def __call__(self, v: np.ndarray) -> np.ndarray:
        """Friction force [N] at cable rates ``v`` [m/s], shape of v.

        Inside the dead band, where the model says nothing, a real winch's friction is taken
        as the straight line between the model's values at ``-deadband`` and ``+deadband``.
        """
        v = np.asarray(v, dtype=float)
        e1 = np.exp(-np.abs(v) / self.stribeck_velocity_1)
        e2 = 1.0 - np.exp(-np.abs(v) / self.stribeck_velocity_2)
        pos = self.static_pos * e1 + self.coulomb_pos * e2 + self.viscous * v
        neg = self.static_neg * e1 + self.coulomb_neg * e2 + self.viscous * v
        psi = self.deadband
        b1 = np.exp(-psi / self.stribeck_velocity_1)
        b2 = 1.0 - np.exp(-psi / self.stribeck_velocity_2)
        f_hi = self.static_pos * b1 + self.coulomb_pos * b2 + self.viscous * psi
        f_lo = self.static_neg * b1 + self.coulomb_neg * b2 - self.viscous * psi
        inside = f_lo + (f_hi - f_lo) * (v + psi) / (2 * psi)
        return np.where(v >= psi, pos, np.where(v <= -psi, neg, inside))


@dataclass(frozen=True)
class RobotSpec:
    """A robot as another program would describe it (truth or nominal)."""

    name: str
    anchors: np.ndarray  # (n, d) m
    mass: float
    gravity: Sequence[float]
    offsets: np.ndarray  # (n,) m
    tension_min: float = 200.0
    tension_max: float = 2000.0
    friction: tuple[Friction, ...] | None = None
    cable_names: tuple[str, ...] = field(default=())

    @property
    def n(self) -> int:
        return int(np.asarray(self.anchors).shape[0])

    @property
    def d(self) -> int:
        return int(np.asarray(self.anchors).shape[1])

    @property
    def names(self) -> tuple[str, ...]:
        return self.cable_names or tuple(f"c{i + 1}" for i in range(self.n))


def _vec(v: Sequence[float]) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def robot_toml(spec: RobotSpec, *, drop: Sequence[str] = (), cable_override: dict | None = None,
               top_override: dict | None = None) -> str:
    """The robot file of ``spec`` as TOML text written by hand (not by cableid).

    ``drop`` removes keys (``"mass"`` at top level, ``"cables.anchor"`` in every cable);
    ``cable_override`` / ``top_override`` replace raw TOML values (text) of cable 1 / top level.
    """
    cable_override = cable_override or {}
    top_override = top_override or {}
    top = {
        "name": json.dumps(spec.name),
        "dimension": str(spec.d),
        "mass": repr(float(spec.mass)),
        "gravity": _vec(spec.gravity),
    }
    top.update(top_override)
    lines = ["# robot file written by a third-party tool", ""]
    lines += [f"{k} = {v}" for k, v in top.items() if k not in drop]
    for i in range(spec.n):
        c = {
            "name": json.dumps(spec.names[i]),
            "anchor": _vec(spec.anchors[i]),
            "length_offset": repr(float(spec.offsets[i])),
            "tension_min": repr(float(spec.tension_min)),
            "tension_max": repr(float(spec.tension_max)),
        }
        if i == 0:
            c.update(cable_override)
        lines += ["", "[[cables]]"]
        lines += [f"{k} = {v}" for k, v in c.items() if f"cables.{k}" not in drop]
        if spec.friction is not None:
            f = spec.friction[i]
            lines += ["", "[cables.friction]", 'model = "stribeck"']
            for k in ("static_neg", "coulomb_neg", "static_pos", "coulomb_pos", "viscous",
                      "stribeck_velocity_1", "stribeck_velocity_2", "deadband"):
                lines.append(f"{k} = {float(getattr(f, k))!r}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- simulated runs


@dataclass(frozen=True)
class SimRun:
    """Sampled streams of a run (times in s from T0_NS), as sensors would report them."""

    pose_t: np.ndarray  # (P,)
    pose: np.ndarray  # (P, 3) noisy, z = 0 for planar
    cable_t: np.ndarray  # (C,)
    position: np.ndarray  # (C, n) encoder lengths, noisy
    velocity: np.ndarray  # (C, n) cable rates [m/s], noisy
    tension: np.ndarray  # (C, n) measured, noisy
    command: np.ndarray  # (C, n) commanded
    true_tension: np.ndarray  # (C, n)
    l_dot: np.ndarray  # (C, n)


def trajectory(t: np.ndarray, d: int, center: Sequence[float], amp: Sequence[float],
               freq: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sum-of-sines platform motion: p, p_dot, p_ddot of shape (len(t), d).

    Each axis k moves as ``amp[k] * (sin(w t + k) + 0.5 sin(2.7 w t + 2k))``, ``w = 2 pi freq[k]``.
    """
    t = np.asarray(t, dtype=float)[:, None]
    c = np.asarray(center, dtype=float)[None, :d]
    a = np.asarray(amp, dtype=float)[None, :d]
    w = 2 * np.pi * np.asarray(freq, dtype=float)[None, :d]
    ph = np.arange(d, dtype=float)[None, :]
    p = c + a * (np.sin(w * t + ph) + 0.5 * np.sin(2.7 * w * t + 2 * ph))
    v = a * (w * np.cos(w * t + ph) + 0.5 * 2.7 * w * np.cos(2.7 * w * t + 2 * ph))
    acc = -a * (w**2 * np.sin(w * t + ph) + 0.5 * (2.7 * w) ** 2 * np.sin(2.7 * w * t + 2 * ph))
    return p, v, acc


def simulate_run(truth: RobotSpec, *, duration: float, center, amp, freq, seed: int,
                 tension_level: float = 450.0, pose_rate: float = 100.0,
                 cable_rate: float = 1000.0, pose_phase: float = 0.0037,
                 pose_noise: float = 1e-3, tension_noise: float = 1.0,
                 encoder_noise: float = 2e-5) -> SimRun:
    """Sample a physically consistent run of ``truth``.

    Tensions solve the dynamics exactly (particular solution plus the positive null-space
    direction of the fully constrained robot, lifted so the smallest is ``tension_level``).
    """
    rng = np.random.default_rng(seed)
    a = np.asarray(truth.anchors, dtype=float)
    n, d = a.shape
    tc = np.arange(0.0, duration, 1.0 / cable_rate)
    tp = np.arange(pose_phase, duration, 1.0 / pose_rate)
    tp = tp + rng.uniform(-2e-4, 2e-4, tp.shape)  # camera jitter
    p, pd, pdd = trajectory(tc, d, center, amp, freq)
    diff = a[None, :, :] - p[:, None, :]  # (C, n, d)
    length = np.linalg.norm(diff, axis=2)  # (C, n)
    u = diff / length[:, :, None]
    l_dot = -np.einsum("cnd,cd->cn", u, pd)
    g = np.asarray(truth.gravity, dtype=float)
    f = truth.mass * (pdd - g[None, :])  # (C, d) = sum T_i u_i
    um = np.transpose(u, (0, 2, 1))  # (C, d, n)
    tp_part = np.einsum("cnd,cd->cn", np.linalg.pinv(um), f)
    null = np.linalg.svd(um)[2][:, -1, :]  # (C, n)
    null = null * np.sign(null[:, :1])
    if not np.all(null > 0):
        raise ValueError("trajectory leaves the region where the null space is positive")
    lam = np.max((tension_level - tp_part) / null, axis=1)
    tension = tp_part + lam[:, None] * null
    if tension.max() > truth.tension_max or tension.min() < truth.tension_min - 1e-9:
        raise ValueError(f"tensions {tension.min():.0f}..{tension.max():.0f} N out of bounds")
    resid = np.einsum("cdn,cn->cd", um, tension) - f
    assert np.abs(resid).max() < 1e-6
    fric = np.zeros_like(tension)
    if truth.friction is not None:
        fric = np.stack([truth.friction[i](l_dot[:, i]) for i in range(n)], axis=1)
    command = tension - fric
    pp, _, _ = trajectory(tp, d, center, amp, freq)
    pose = np.zeros((tp.size, 3))
    pose[:, :d] = pp + rng.normal(0.0, pose_noise, pp.shape)
    enc = length - np.asarray(truth.offsets, dtype=float)[None, :]
    return SimRun(
        pose_t=tp, pose=pose, cable_t=tc,
        position=enc + rng.normal(0.0, encoder_noise, enc.shape),
        velocity=l_dot + rng.normal(0.0, 1e-4, l_dot.shape),
        tension=tension + rng.normal(0.0, tension_noise, tension.shape),
        command=command, true_tension=tension, l_dot=l_dot,
    )


# --------------------------------------------------------------------------- MCAP writers

POSE_STAMPED_MSGDEF = """std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""

JOINT_STATE_MSGDEF = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

_TIME_S = {"type": "object", "properties": {"sec": {"type": "integer"},
                                            "nsec": {"type": "integer"}}}
POSE_IN_FRAME_JSONSCHEMA = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME_S,
        "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {
            "position": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
            "orientation": {"type": "object",
                            "properties": {k: {"type": "number"} for k in "xyzw"}},
        }},
    },
}
JOINT_STATE_JSONSCHEMA = {
    "title": "cableid.JointState",
    "type": "object",
    "properties": {
        "header": {"type": "object", "properties": {
            "stamp": {"type": "object", "properties": {"sec": {"type": "integer"},
                                                       "nanosec": {"type": "integer"}}},
            "frame_id": {"type": "string"}}},
        "name": {"type": "array", "items": {"type": "string"}},
        "position": {"type": "array", "items": {"type": "number"}},
        "velocity": {"type": "array", "items": {"type": "number"}},
        "effort": {"type": "array", "items": {"type": "number"}},
    },
}

POSE, STATE, COMMAND = "pose", "cable_state", "command"
DEFAULT_TOPICS = {POSE: "/platform/pose", STATE: "/cables/state", COMMAND: "/cables/command"}


@dataclass
class Msg:
    """One message to write: stream, encoding ('cdr'/'json'), log time, stamp and payload."""

    stream: str
    encoding: str
    log_time: int
    payload: dict


def _split(ns: int) -> tuple[int, int]:
    return int(ns // 1_000_000_000), int(ns % 1_000_000_000)


def pose_msgs(run: SimRun, encoding: str, *, latency_ns: int = 0, zero_stamp: bool = False,
              drop_position: bool = False, nan_rows: Sequence[int] = (),
              outliers: dict[int, Sequence[float]] | None = None,
              missing: slice | None = None) -> list[Msg]:
    """Pose messages; log time = stamp + latency (or = true time when the stamp is zero).

    ``outliers`` maps a sample index to a displacement [m] (camera glitch); ``missing`` drops
    a stretch of samples (dropped frames)."""
    out = []
    stamps = T0_NS + np.round(run.pose_t * 1e9).astype(np.int64)
    nan_set = set(int(k) for k in nan_rows)
    outliers = outliers or {}
    gone = set(range(*missing.indices(stamps.size))) if missing is not None else set()
    for k, ns in enumerate(stamps.tolist()):
        if k in gone:
            continue
        disp = np.zeros(3)
        if k in outliers:
            disp[: len(outliers[k])] = outliers[k]
        x, y, z = (float(v) for v in run.pose[k] + disp)
        if k in nan_set:
            x = float("nan") if k % 2 else float("inf")
        sec, nsec = (0, 0) if zero_stamp else _split(ns)
        pos = {"x": x, "y": y, "z": z}
        if drop_position:
            pos = {}
        if encoding == "json":
            pl = {"timestamp": {"sec": sec, "nsec": nsec}, "frame_id": "world",
                  "pose": {"orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
            if not drop_position:
                pl["pose"]["position"] = pos
        else:
            pl = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "world"},
                  "pose": {"position": pos or {"x": 0.0, "y": 0.0, "z": 0.0},
                           "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
        lt = ns if zero_stamp else ns + latency_ns
        out.append(Msg(POSE, encoding, lt, pl))
    return out


def joint_msgs(run: SimRun, names: Sequence[str], stream: str, encoding: str, *, seed: int,
               with_velocity: bool = False, with_effort: bool = True, with_position: bool = True,
               zero_stamp_every: int = 0, nan_rows: Sequence[int] = (),
               decimate: int = 1) -> list[Msg]:
    """JointState messages of the cable state (position, effort = measured tension) or the
    command (position, effort = commanded tension); names in a fresh random order per message."""
    rng = np.random.default_rng(seed)
    n = len(names)
    perms = np.argsort(rng.random((run.cable_t.size, n)), axis=1)
    stamps = T0_NS + np.round(run.cable_t * 1e9).astype(np.int64)
    eff = run.tension if stream == STATE else run.command
    nan_set = set(int(k) for k in nan_rows)
    pos_l, vel_l, eff_l = run.position.tolist(), run.velocity.tolist(), eff.tolist()
    out = []
    for k in range(0, run.cable_t.size, decimate):
        ns = int(stamps[k])
        perm = perms[k].tolist()
        pos = [pos_l[k][j] for j in perm]
        if k in nan_set:
            pos[0] = float("nan")
        zero = zero_stamp_every and k % zero_stamp_every == 0
        sec, nsec = (0, 0) if zero else _split(ns)
        pl = {
            "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""},
            "name": [names[j] for j in perm],
            "position": pos if with_position else [],
            "velocity": [vel_l[k][j] for j in perm] if with_velocity else [],
            "effort": [eff_l[k][j] for j in perm] if with_effort else [],
        }
        out.append(Msg(stream, encoding, ns, pl))
    return out


STRING_MSGDEF = "string data\n"


def unrelated_msgs(t0: float, t1: float, rate: float = 10.0) -> list[Msg]:
    """Messages of topics a real log also carries (a CDR ``std_msgs/msg/String`` on
    ``/rosout_text`` and a JSON ``foxglove.Log`` on ``/diagnostics``); cableid must ignore them."""
    out = []
    for k, t in enumerate(np.arange(t0, t1, 1.0 / rate).tolist()):
        ns = T0_NS + int(round(t * 1e9))
        out.append(Msg("other:/rosout_text", "cdr", ns, {"data": f"tick {k}"}))
        sec, nsec = _split(ns)
        out.append(Msg("other:/diagnostics", "json", ns,
                       {"timestamp": {"sec": sec, "nsec": nsec}, "level": 1,
                        "message": "winch temperature ok", "name": "winch", "file": "",
                        "line": 0}))
    return out


def write_mcap(path: Path, msgs: list[Msg], *, topics: dict[str, str] | None = None,
               sort: bool = True, compression: CompressionType = CompressionType.ZSTD,
               chunked: bool = True, chunk_size: int = 64 * 1024) -> Path:
    """Write ``msgs`` with the ``mcap`` library into one file: JSON channels with ``jsonschema``
    schemas, CDR channels encoded by ``mcap_ros2`` (its dynamic CDR serialiser from the message
    definition text, as its ``Writer`` does); interleaved in log-time order unless ``sort`` is
    False."""
    topics = {**DEFAULT_TOPICS, **(topics or {})}
    topics.update({m.stream: m.stream[6:] for m in msgs if m.stream.startswith("other:")})
    if sort:
        msgs = sorted(msgs, key=lambda m: m.log_time)
    with open(path, "wb") as fh:
        w = McapWriter(fh, chunk_size=chunk_size, compression=compression,
                       use_chunking=chunked)
        w.start(profile="ros2", library="acceptance-test third-party writer")
        chan: dict[tuple[str, str], tuple[int, object]] = {}
        for m in msgs:
            key = (m.stream, m.encoding)
            if key not in chan:
                if m.encoding == "cdr":
                    if m.stream == POSE:
                        name, text = "geometry_msgs/msg/PoseStamped", POSE_STAMPED_MSGDEF
                    elif m.stream.startswith("other:"):
                        name, text = "std_msgs/msg/String", STRING_MSGDEF
                    else:
                        name, text = "sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF
                    sid = w.register_schema(name, "ros2msg", text.encode())
                    enc = serialize_dynamic(name, text)[name]
                    chan[key] = (w.register_channel(topics[m.stream], "cdr", sid), enc)
                else:
                    sch = POSE_IN_FRAME_JSONSCHEMA if m.stream == POSE else JOINT_STATE_JSONSCHEMA
                    if m.stream.startswith("other:"):
                        sch = {"title": "foxglove.Log", "type": "object"}
                    sid = w.register_schema(sch["title"], "jsonschema", json.dumps(sch).encode())
                    chan[key] = (w.register_channel(topics[m.stream], "json", sid),
                                 lambda pl: json.dumps(pl).encode())
            cid, enc = chan[key]
            w.add_message(cid, log_time=m.log_time, publish_time=m.log_time, data=enc(m.payload))
        w.finish()
    return path


def topic_map_toml(pose: str, cable_state: str, command: str) -> str:
    """A topic map as TOML text."""
    return (f'[topics]\npose = "{pose}"\ncable_state = "{cable_state}"\n'
            f'command = "{command}"\n')
