"""Topic maps: every table of the contract's 'Topic map', and what is wrong with a bad one."""

from __future__ import annotations

import numpy as np
import pytest

from cableid.errors import TopicMapError
from cableid.io import PoseSettings, TopicMap, load_topic_map

FULL = '''
[topics]
pose = "/mocap/platform"
cable_state = "/winch/joint_states"
command = "/winch/command"
tension = "/winch/load_cells"

[cables]
c1 = "winch_front_left_joint"
c2 = "winch_front_right_joint"

[arrays]
command = ["c1", "c2", "c3", "c4"]
tension = ["c4", "c3", "c2", "c1"]

[units]
length_scale = -0.03

[pose]
child_frame = "platform"
rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
translation = [0.1, 0.2, 0.3]
latency = "estimate"
'''


def test_the_contracts_example(tmp_path):
    (tmp_path / "m.toml").write_text(FULL)
    tm = load_topic_map(tmp_path / "m.toml")
    assert (tm.pose, tm.cable_state, tm.command, tm.tension) == (
        "/mocap/platform", "/winch/joint_states", "/winch/command", "/winch/load_cells")
    assert tm.joint_of("c1") == "winch_front_left_joint" and tm.joint_of("c3") == "c3"
    assert tm.arrays == {"command": ("c1", "c2", "c3", "c4"),
                         "tension": ("c4", "c3", "c2", "c1")}
    np.testing.assert_array_equal(tm.scale_of(("c1", "c2")), [-0.03, -0.03])
    ps = tm.pose_settings
    assert ps.child_frame == "platform" and ps.latency is None
    assert ps.translation == (0.1, 0.2, 0.3) and not ps.is_identity
    np.testing.assert_allclose(ps.rotation_matrix, [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
                               atol=1e-15)
    assert tm.role_of("/winch/load_cells") == "tension"


def test_only_some_tables(tmp_path):
    (tmp_path / "u.toml").write_text("[units]\nlength_scale = 0.001\n\n[pose]\nlatency = 0.012\n")
    tm = load_topic_map(tmp_path / "u.toml")
    assert tm.pose == "/platform/pose" and tm.tension is None
    assert tm.length_scale == 0.001 and tm.pose_settings.latency == 0.012
    assert TopicMap().scale_of(("c1",)) is None  # 1.0: nothing to do
    (tmp_path / "t.toml").write_text('[units]\nlength_scale = {c1 = 0.001, c2 = -0.03}\n')
    tm = load_topic_map(tmp_path / "t.toml")
    np.testing.assert_array_equal(tm.scale_of(("c2", "c1")), [-0.03, 0.001])
    with pytest.raises(TopicMapError, match=r"names c9, not cable\(s\) of the run; lacks "
                                            r"cable\(s\) c1"):
        TopicMap(length_scale={"c2": 1.0, "c9": 2.0}).scale_of(("c1", "c2"))


def test_a_hand_typed_rotation_is_made_exact():
    c = 0.7071
    ps = PoseSettings(rotation=[[c, -c, 0], [c, c, 0], [0, 0, 1]])
    r = ps.rotation_matrix
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(r, [[c, -c, 0], [c, c, 0], [0, 0, 1]], atol=1e-4)


@pytest.mark.parametrize(("text", "needles"), [
    ("[pose]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]\n",
     ["rotation is not a rotation", "determinant is -1", "reflection"]),
    ("[pose]\nrotation = [[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n",
     ["rotation is not a rotation", "differs from the identity by up to 0.2"]),
    ("[pose]\nrotation = [[1.0, 0.0], [0.0, 1.0]]\n", ["rotation must be 3 rows of 3"]),
    ("[pose]\ntranslation = [1.0, 2.0]\n", ["translation must be 3 finite numbers"]),
    ('[pose]\nlatency = "soon"\n', ['latency must be "estimate" or a number']),
    ("[pose]\nlatency = 12.0\n", ["latency must be", "within +-10"]),
    ('[pose]\nchild_frame = ""\n', ["child_frame must be a non-empty string"]),
    ("[pose]\nframe = \"x\"\n", ["unknown key(s) in [pose]: frame"]),
    ("[units]\nlength_scale = [0.001, 0.001, 0.001]\n",
     ["length_scale must be a number or a table of one number per cable"]),
    ("[units]\nlength_scale = 0\n", ["length_scale must be a finite non-zero number"]),
    ("[units]\nlength_scale = {c1 = \"mm\"}\n", ["length_scale.c1 must be a finite non-zero"]),
    ("[units]\nscale = 1.0\n", ["unknown key(s) in [units]: scale"]),
    ('[cables]\nc1 = "j"\nc2 = "j"\n', ["several cables to the same joint: j"]),
    ("[cables]\nc1 = 3\n", ["[cables] c1 must be a joint name"]),
    ('[arrays]\nforce = ["c1"]\n', ["unknown key in [arrays]: force"]),
    ('[arrays]\ncommand = ["c1", "c1"]\n', ["[arrays] command lists cable(s) more than once"]),
    ("[arrays]\ncommand = []\n", ["[arrays] command must be a list of cable names"]),
    ('[topics]\ntension = "/cables/state"\n', ["the streams need distinct topics"]),
    ('[topics]\ncamera = "/x"\n', ["unknown key(s) in [topics]: camera"]),
    ('[camera]\ntopic = "/x"\n', ["unknown table(s) camera"]),
    ('title = "x"\n', ["unknown table(s) title; expected [topics], [cables]"]),
    ("# nothing\n", ["expected a [topics] table"]),
    ("[pose]\nrotation = [[[[[[1]]]]]]\n", ["rotation must be 3 rows of 3"]),
])
def test_bad_topic_maps_name_the_key(tmp_path, text, needles):
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(TopicMapError) as err:
        load_topic_map(tmp_path / "bad.toml")
    msg = str(err.value)
    assert str(tmp_path / "bad.toml") in msg
    for needle in needles:
        assert needle in msg, (needle, msg)
