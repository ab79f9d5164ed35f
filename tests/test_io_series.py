"""``write_series``: time series as MCAP (JSON or CDR), read back with the mcap libraries."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cableid.errors import OutputPathError, RunError
from cableid.io import log_duration, write_series

T0 = 1_700_000_000_000_000_000
TOPIC = "/identification/estimates"


def _series(n=40):
    t = np.linspace(0.0, 3.9, n)
    theta = np.c_[np.sin(t), 1e-3 * t]
    std = np.c_[1.0 / (1 + t), np.full(n, np.nan)]
    std[0, 0] = np.inf
    return t, {"method": "rls", "estimate.c1_anchor_x": theta[:, 0],
               "estimate.c1_length_offset": theta[:, 1], "std.c1_anchor_x": std[:, 0],
               "std.c1_length_offset": std[:, 1]}


def _messages(path, topic=TOPIC):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        return [(sch, ch, msg) for sch, ch, msg in reader.iter_messages(topics=[topic])]


def test_json_series_nest_and_leave_non_finite_out(tmp_path):
    t, cols = _series()
    path = write_series(tmp_path / "e.mcap", T0, {TOPIC: (t, cols)},
                        schema_names={TOPIC: "cableid.Estimates"}, metadata={"run": 3})
    msgs = _messages(path)
    assert len(msgs) == t.size
    schema, channel, _ = msgs[0]
    assert (schema.name, schema.encoding, channel.message_encoding) == (
        "cableid.Estimates", "jsonschema", "json")
    props = json.loads(schema.data)["properties"]
    assert props["estimate"]["properties"]["c1_anchor_x"] == {"type": "number"}
    assert props["method"] == {"type": "string"}
    for k, (_, _, m) in enumerate(msgs):
        ns = T0 + round(t[k] * 1e9)
        assert m.log_time == m.publish_time == ns
        body = json.loads(m.data)
        assert body["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}
        assert body["method"] == "rls"
        assert body["estimate"] == {"c1_anchor_x": cols["estimate.c1_anchor_x"][k],
                                    "c1_length_offset": cols["estimate.c1_length_offset"][k]}
        expect_std = {} if k == 0 else {"c1_anchor_x": cols["std.c1_anchor_x"][k]}
        assert body.get("std", {}) == expect_std  # inf and NaN are left out
    assert log_duration(path) == pytest.approx(t[-1], abs=1e-9)


def test_ros2_series_decode_with_mcap_ros2(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    t, cols = _series(12)
    path = write_series(tmp_path / "c.mcap", T0, {TOPIC: (t, cols), "/other": (t[:3], {
        "Residual RMS [m]": [1.0, 2.0, 3.0]})}, encoding="ros2")
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        got: dict[str, list] = {}
        for schema, channel, message, ros in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            got.setdefault(channel.topic, []).append((message, ros))
    assert len(got[TOPIC]) == 12 and len(got["/other"]) == 3
    for k, (message, ros) in enumerate(got[TOPIC]):
        assert ros.header.stamp.sec * 10**9 + ros.header.stamp.nanosec == message.log_time
        assert ros.method == "rls"
        assert ros.estimate_c1_anchor_x == cols["estimate.c1_anchor_x"][k]
        std = cols["std.c1_length_offset"][k]
        assert math.isnan(ros.std_c1_length_offset) and math.isnan(std)  # NaN stays NaN
    assert [ros.residual_rms_m for _, ros in got["/other"]] == [1.0, 2.0, 3.0]


def test_empty_series_is_a_valid_file(tmp_path):
    path = write_series(tmp_path / "e.mcap", T0, {TOPIC: (np.empty(0), {"method": "none"})})
    assert _messages(path) == []
    assert log_duration(path) is None  # no messages: no time span


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_third_party_validator_finds_nothing(tmp_path, encoding):
    """``pymcap-cli doctor`` (strict message order): no errors or warnings; the one info says
    that the file has no attachments (it has none to have)."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("pymcap-cli")
    exe = exe if exe.exists() else shutil.which("pymcap-cli")
    if exe is None:
        pytest.skip("pymcap-cli not installed")
    t, cols = _series()
    path = write_series(tmp_path / "v.mcap", T0, {TOPIC: (t, cols)}, encoding=encoding)
    proc = subprocess.run([str(exe), "doctor", str(path), "--strict-message-order",
                           "--format", "jsonl"], capture_output=True, text=True, timeout=120)
    lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
    summary = [x for x in lines if x["type"] == "summary"][0]
    assert proc.returncode == 0, proc.stdout
    assert (summary["errors"], summary["warnings"]) == (0, 0)
    infos = [x["code"] for x in lines if x["type"] == "finding"]
    assert infos == ["NO_ATTACHMENTS"] and summary["info"] == 1
    assert summary["messages"] == 40


def test_bad_series(tmp_path):
    t, cols = _series()
    with pytest.raises(RunError, match="encoding must be one of ros2, json, got 'yaml'"):
        write_series(tmp_path / "x.mcap", T0, {TOPIC: (t, cols)}, encoding="yaml")
    with pytest.raises(RunError, match=r"column 'a' must have shape \(40,\) like its t, got "
                       r"\(39,\)"):
        write_series(tmp_path / "x.mcap", T0, {TOPIC: (t, {"a": t[1:]})})
    with pytest.raises(RunError, match="t must be 1-D"):
        write_series(tmp_path / "x.mcap", T0, {TOPIC: (t[:, None], {})})
    with pytest.raises(RunError, match="same field name a_b"):
        write_series(tmp_path / "x.mcap", T0, {TOPIC: (t, {"a.b": t, "a_b": t})},
                     encoding="ros2")
    (tmp_path / "dir.mcap").mkdir()
    with pytest.raises(OutputPathError, match="is a directory"):
        write_series(tmp_path / "dir.mcap", T0, {TOPIC: (t, cols)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.mcap"]
