"""Damaged but usable logs (repaired and reported) and unusable ones (clean errors)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import make_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from io_helpers import (
    T0,
    assert_same_run,
    joint_msgs,
    make_run,
    pose_msgs,
    write_mcap_json,
    write_mcap_ros2,
)

from cableid.errors import CableNameError, LogError, MissingStreamError, NotMcapError
from cableid.io import read_run, write_run

ROBOT4 = make_robot([[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]])


def _write_ros2_messages(path, items):
    """items: (topic, kind, msg dict, log_time) written in the given order with mcap_ros2."""
    from mcap_ros2.writer import Writer

    from cableid.io import cdr

    with open(path, "wb") as fh:
        w = Writer(fh)
        schemas = {"pose": w.register_msgdef(cdr.POSE_STAMPED, cdr.POSE_STAMPED_MSGDEF),
                   "joint": w.register_msgdef(cdr.JOINT_STATE, cdr.JOINT_STATE_MSGDEF)}
        for topic, kind, msg, lt in items:
            w.write_message(topic, schemas[kind], msg, log_time=lt, publish_time=lt)
        w.finish()
    return path


def _items(run, order=None):
    items = [("/platform/pose", "pose", m, ns) for ns, m in pose_msgs(run)]
    items += [("/cables/state", "joint", m, ns) for ns, m in joint_msgs(run, "cable_state",
                                                                          order)]
    return sorted(items, key=lambda x: x[3])


# -- damaged but usable ------------------------------------------------------------------------
def test_nonfinite_samples_dropped_and_counted(tmp_path):
    run = make_run(command=False)
    items = _items(run)
    bad_cable = [k for k, it in enumerate(items) if it[0] == "/cables/state"][10:13]
    for k, value in zip(bad_cable, [np.nan, np.inf, -np.inf], strict=True):
        items[k][2]["position"][1] = value
    bad_pose = [k for k, it in enumerate(items) if it[0] == "/platform/pose"][4]
    items[bad_pose][2]["pose"]["position"]["y"] = np.nan
    back = read_run(_write_ros2_messages(tmp_path / "nan.mcap", items), ROBOT4)
    rep = back.report.streams
    assert (rep["cable_state"].nonfinite, rep["cable_state"].kept) == (3, 497)
    assert (rep["pose"].nonfinite, rep["pose"].kept) == (1, 49)
    keep = np.ones(500, bool)
    keep[10:13] = False
    np.testing.assert_array_equal(back.length, run.length[keep])
    np.testing.assert_allclose(back.cable_t, run.cable_t[keep], atol=1e-9)
    assert np.isfinite(back.length).all() and np.isfinite(back.pose).all()
    assert any("dropped 3 of 500" in line for line in back.report.lines())


def test_nan_in_json_written_by_python_json(tmp_path):
    run = make_run(command=False)
    msgs = joint_msgs(run, "cable_state")
    msgs[3][1]["velocity"][0] = float("nan")  # json.dumps writes the literal NaN
    path = write_mcap_json(tmp_path / "nan.mcap", run, joint_override=msgs)
    back = read_run(path, ROBOT4)
    assert back.report.streams["cable_state"].nonfinite == 1
    assert back.length.shape == (499, 4)


@pytest.mark.parametrize("empty_every", [7, 1])
def test_velocity_empty_in_some_messages(tmp_path, empty_every):
    # CONTRACT: velocity "may be empty" - per message too. The positions of those messages
    # stand; the rates are interpolated (a few gaps) or left out (empty in most messages)
    run = make_run(command=False)
    msgs = joint_msgs(run, "cable_state")
    gaps = list(range(3, len(msgs), empty_every)) if empty_every > 1 else list(range(len(msgs)))
    gaps = gaps if empty_every > 1 else gaps[: len(msgs) * 3 // 4]
    for k in gaps:
        msgs[k][1]["velocity"] = []
    back = read_run(write_mcap_json(tmp_path / "v.mcap", run, joint_override=msgs), ROBOT4)
    rep = back.report.streams["cable_state"]
    assert rep.nonfinite == 0 and back.length.shape == (500, 4)
    np.testing.assert_array_equal(back.length, run.length)
    np.testing.assert_array_equal(back.tension, run.tension)
    if empty_every > 1:
        assert rep.filled == {"velocity": len(gaps)}
        keep = np.setdiff1d(np.arange(500), gaps)
        np.testing.assert_array_equal(back.velocity[keep], run.velocity[keep])
        k = gaps[5]
        expect = 0.5 * (run.velocity[k - 1] + run.velocity[k + 1])  # evenly spaced stamps
        np.testing.assert_allclose(back.velocity[k], expect, rtol=1e-6, atol=1e-9)
        assert any("velocity empty in" in line for line in back.report.lines())
    else:
        assert back.velocity is None and rep.fields_dropped == ("velocity",)
        assert any("not used" in line for line in back.report.lines())


def test_all_nan_effort_is_damage_not_an_empty_array(tmp_path):
    # a load-cell dropout writes NaN for every cable: dropped and counted (CONTRACT), not
    # mistaken for a message without effort
    run = make_run(command=False)
    msgs = joint_msgs(run, "cable_state")
    msgs[7][1]["effort"] = [float("nan")] * 4
    msgs[9][1]["effort"] = []  # this one has no effort: kept, filled
    back = read_run(write_mcap_json(tmp_path / "e.mcap", run, joint_override=msgs), ROBOT4)
    rep = back.report.streams["cable_state"]
    assert rep.nonfinite == 1 and rep.filled == {"effort": 1}
    assert back.length.shape == (499, 4)


def test_velocity_empty_in_some_ros2_messages(tmp_path):
    run = make_run(command=False)
    items = _items(run)
    cable = [k for k, it in enumerate(items) if it[0] == "/cables/state"]
    for k in cable[10:20]:
        items[k][2]["velocity"] = []
    items[cable[30]][2]["velocity"] = [float("nan")] * 4  # present but NaN: damage
    back = read_run(_write_ros2_messages(tmp_path / "v.mcap", items), ROBOT4)
    rep = back.report.streams["cable_state"]
    assert rep.filled == {"velocity": 10} and rep.nonfinite == 1
    assert back.length.shape == (499, 4) and np.isfinite(back.velocity).all()


def test_out_of_order_and_duplicate_stamps(tmp_path):
    run = make_run(command=False)
    items = _items(run)
    cable = [k for k, it in enumerate(items) if it[0] == "/cables/state"]
    a, b = cable[100], cable[101]
    items[a], items[b] = items[b], items[a]  # one swapped pair
    dup = dict(items[cable[200]][2])
    items.insert(cable[200] + 1, ("/cables/state", "joint", dup, items[cable[200]][3]))
    back = read_run(_write_ros2_messages(tmp_path / "order.mcap", items), ROBOT4)
    rep = back.report.streams["cable_state"]
    assert rep.messages == 501
    assert rep.reordered == 1
    assert rep.duplicates == 1
    assert np.all(np.diff(back.cable_t) > 0)
    np.testing.assert_array_equal(back.length, run.length)


def test_zero_stamp_falls_back_to_log_time(tmp_path):
    run = make_run(command=False)
    items = _items(run)
    k = [i for i, it in enumerate(items) if it[0] == "/cables/state"][5]
    items[k][2]["header"]["stamp"] = {"sec": 0, "nanosec": 0}
    back = read_run(_write_ros2_messages(tmp_path / "z.mcap", items), ROBOT4)
    assert back.report.streams["cable_state"].log_time_stamps == 1
    np.testing.assert_allclose(back.cable_t, run.cable_t, atol=1e-9)


@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_truncated_file_read_up_to_the_break(tmp_path, encoding):
    run = make_run(n_cable=20000, n_pose=2000, command=False)
    full = write_run(tmp_path / "full.mcap", run, encoding=encoding).read_bytes()
    # cut in the middle of the data: inside some chunk
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full[: len(full) // 2])
    back = read_run(cut, ROBOT4)
    rep = back.report
    assert rep.truncated and "chunk" in rep.truncated_reason
    n = back.length.shape[0]
    assert 5000 < n < 15000  # about half, including messages from the cut chunk
    np.testing.assert_array_equal(back.length, run.length[:n])
    np.testing.assert_allclose(back.cable_t, run.cable_t[:n], atol=1e-9)
    assert any("truncated" in line for line in rep.lines())


def test_missing_footer_only(tmp_path):
    run = make_run()
    full = write_run(tmp_path / "full.mcap", run).read_bytes()
    data_end = full.rfind(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00")  # DataEnd record
    cut = tmp_path / "nofooter.mcap"
    cut.write_bytes(full[:data_end])
    back = read_run(cut, ROBOT4)
    assert back.report.truncated
    assert_same_run(run, back)  # nothing lost


@pytest.mark.parametrize("compression", ["NONE", "LZ4"])
def test_chunk_cut_in_uncompressed_and_lz4_files(tmp_path, compression):
    from mcap.writer import CompressionType

    run = make_run(command=False)
    full = write_mcap_ros2(tmp_path / "u.mcap", run, compression=CompressionType[compression],
                           chunk_size=10**7).read_bytes()
    cut = tmp_path / "ucut.mcap"
    cut.write_bytes(full[: int(len(full) * 0.6)])
    back = read_run(cut, ROBOT4)
    n = back.length.shape[0]
    assert back.report.truncated and 200 < n < 400
    np.testing.assert_array_equal(back.length, run.length[:n])


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0))
def test_any_cut_reads_a_prefix_or_fails_cleanly(tmp_path, frac):
    run = make_run(n_cable=3000, n_pose=300, command=False)
    full = tmp_path / "f.mcap"
    if not full.exists():
        write_run(full, run)
    data = full.read_bytes()
    cut = tmp_path / "c.mcap"
    cut.write_bytes(data[: int(len(data) * frac)])
    try:
        back = read_run(cut, ROBOT4)
    except (MissingStreamError, NotMcapError):
        return
    n = back.length.shape[0]
    np.testing.assert_array_equal(back.length, run.length[:n])
    np.testing.assert_array_equal(back.pose, run.pose[: back.pose.shape[0]])


# -- unusable input ------------------------------------------------------------------------------
def test_not_mcap_and_empty(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    (tmp_path / "t.mcap").write_text("hello, I am a CSV\n1,2,3\n")
    with pytest.raises(NotMcapError, match="empty"):
        read_run(tmp_path / "e.mcap", ROBOT4)
    with pytest.raises(NotMcapError, match="not an MCAP"):
        read_run(tmp_path / "t.mcap", ROBOT4)


def test_missing_topic_lists_topics_found(tmp_path):
    run = make_run()
    path = write_run(tmp_path / "x.mcap", run)
    from cableid.io import TopicMap

    with pytest.raises(MissingStreamError, match=r"/mocap.*topics found: /cables/command, "
                                                 r"/cables/state, /platform/pose"):
        read_run(path, ROBOT4, topics=TopicMap(pose="/mocap"))


def test_unknown_and_missing_cable_names(tmp_path):
    run = make_run()
    path = write_run(tmp_path / "x.mcap", run)
    other = make_robot(ROBOT4.anchors)  # c1..c4
    renamed = type(other)(name="r", dimension=2, mass=50.0, gravity=[0, 0], cables=tuple(
        type(c)(name=nm, anchor=c.anchor, length_offset=0.0, tension_min=1.0, tension_max=2.0)
        for c, nm in zip(other.cables, ["c1", "c2", "c3", "winch4"], strict=True)))
    with pytest.raises(CableNameError, match=r"c4 not in the robot file.*winch4 missing"):
        read_run(path, renamed)
    five = make_robot(np.r_[ROBOT4.anchors, [[0.0, 20.0]]])
    with pytest.raises(CableNameError, match="c5 missing"):
        read_run(path, five)


def test_all_nan_stream_is_an_error(tmp_path):
    run = make_run(command=False)
    run.length[:] = np.nan
    path = write_run(tmp_path / "n.mcap", run)
    with pytest.raises(MissingStreamError, match="/cables/state.*no valid samples"):
        read_run(path, ROBOT4)


def test_missing_json_field(tmp_path):
    run = make_run(command=False)
    poses = [(ns, {"timestamp": {"sec": 1, "nsec": 2}, "pose": {"orientation": {}}})
             for ns, _ in pose_msgs(run)]
    path = write_mcap_json(tmp_path / "f.mcap", run, pose_msgs_override=poses)
    with pytest.raises(LogError, match="/platform/pose.*pose.position.x"):
        read_run(path, ROBOT4)


def test_empty_position_is_an_error(tmp_path):
    run = make_run(command=False)
    items = _items(run)
    for it in items:
        if it[0] == "/cables/state":
            it[2]["position"] = []
    with pytest.raises(LogError, match="/cables/state.*position"):
        read_run(_write_ros2_messages(tmp_path / "p.mcap", items), ROBOT4)


def test_wrong_schema_and_encoding(tmp_path):
    from mcap.writer import Writer

    with open(tmp_path / "w.mcap", "wb") as fh:
        w = Writer(fh)
        w.start()
        s = w.register_schema("sensor_msgs/msg/Imu", "ros2msg", b"")
        c = w.register_channel("/platform/pose", "cdr", s)
        w.add_message(c, log_time=T0, data=b"\x00\x01\x00\x00", publish_time=T0)
        w.finish()
    with pytest.raises(LogError, match="/platform/pose.*PoseStamped.*Imu"):
        read_run(tmp_path / "w.mcap", ROBOT4)
    with open(tmp_path / "p.mcap", "wb") as fh:
        w = Writer(fh)
        w.start()
        s = w.register_schema("x.Pose", "protobuf", b"")
        c = w.register_channel("/platform/pose", "protobuf", s)
        w.add_message(c, log_time=T0, data=b"\x01", publish_time=T0)
        w.finish()
    with pytest.raises(LogError, match="unsupported message encoding 'protobuf'"):
        read_run(tmp_path / "p.mcap", ROBOT4)


def test_json_message_not_json(tmp_path):
    from mcap.writer import Writer

    with open(tmp_path / "b.mcap", "wb") as fh:
        w = Writer(fh)
        w.start()
        s = w.register_schema("foxglove.PoseInFrame", "jsonschema", json.dumps({}).encode())
        c = w.register_channel("/platform/pose", "json", s)
        w.add_message(c, log_time=T0, data=b"{not json", publish_time=T0)
        w.finish()
    with pytest.raises(LogError, match="/platform/pose.*not valid JSON"):
        read_run(tmp_path / "b.mcap", ROBOT4)


def test_damage_report_goes_into_a_toml_table(tmp_path):
    import tomllib

    import tomli_w

    run = make_run(n_cable=20000, n_pose=2000)
    run.length[7, 2] = np.nan
    data = write_run(tmp_path / "f.mcap", run).read_bytes()
    (tmp_path / "c.mcap").write_bytes(data[: len(data) // 2])
    rep = read_run(tmp_path / "c.mcap", ROBOT4).report
    table = tomllib.loads(tomli_w.dumps({"identification": {"damage": rep.to_dict()}}))
    d = table["identification"]["damage"]
    assert d["truncated"] is True and d["truncated_at"] == rep.truncated_at > 0
    assert d["cable_state"]["nonfinite_dropped"] == 1
    assert d["cable_state"]["kept"] == rep.streams["cable_state"].kept
    assert d["pose"]["topic"] == "/platform/pose"
