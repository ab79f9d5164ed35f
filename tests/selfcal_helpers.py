"""Pose-free logs for the self-calibration tests, written with the ``mcap`` library (never
cableid's writer): JSON ``cableid.JointState`` cable-state messages only, as a robot without
motion capture logs them; and an independent Kabsch alignment for comparing geometries that
differ by a rigid motion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from acceptance_helpers import JOINT_STATE_JSONSCHEMA, T0_NS
from mcap.writer import Writer as McapWriter


def write_cable_log(path: Path, t: np.ndarray, names: tuple[str, ...], position: np.ndarray,
                    effort: np.ndarray | None = None, topic: str = "/cables/state") -> Path:
    """A log with one JointState stream (JSON): ``position`` (N, n) at times ``t`` [s]."""
    with open(path, "wb") as fh:
        w = McapWriter(fh)
        w.start(profile="", library="selfcal-test third-party writer")
        sid = w.register_schema("cableid.JointState", "jsonschema",
                                json.dumps(JOINT_STATE_JSONSCHEMA).encode())
        cid = w.register_channel(topic, "json", sid)
        for k in range(t.shape[0]):
            ns = T0_NS + int(round(float(t[k]) * 1e9))
            msg = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                              "frame_id": ""},
                   "name": list(names), "position": [float(v) for v in position[k]],
                   "velocity": [],
                   "effort": [] if effort is None else [float(v) for v in effort[k]]}
            w.add_message(cid, log_time=ns, publish_time=ns, data=json.dumps(msg).encode())
        w.finish()
    return path


def kabsch_align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a`` (n, d) moved by the proper rigid motion that brings it closest to ``b``."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    s = np.eye(a.shape[1])
    s[-1, -1] = np.sign(np.linalg.det(u @ vt))
    rot = (u @ s @ vt).T
    return (a - ca) @ rot.T + cb
