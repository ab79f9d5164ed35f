"""Robot-file keys beyond the point mass: rigid platforms, pulleys, elastic cables, spools,
priors, the start pose — validation (messages naming the key), round trips, array views,
copy helpers and the shipped robots that use them."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
import tomli_w
from conftest import REPO, assert_clean_error, run_cli
from scipy.optimize import linprog

from cableid.errors import RobotFileError
from cableid.io.robotfile import (
    load_robot,
    robot_from_dict,
    robot_to_dict,
    robots_equal,
    save_robot,
)
from cableid.model.cable_model import cable_geometry
from cableid.model.robot import CablePrior, Pulley, Spool
from cableid.model.rotation import quat_to_matrix, so3_exp, yaw_to_matrix

ROBOTS = REPO / "data" / "robots"

CORNERS3 = [(sx, sy, sz) for sz in (-1, 1) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]


def rigid_dict() -> dict:
    """A spatial rigid 8-cable robot using every key beyond the contract."""
    cables = []
    for i, (sx, sy, sz) in enumerate(CORNERS3):
        c = {
            "name": f"w{i}", "anchor": [2.0 * sx, 1.5 * sy, 1.5 * sz],
            "attachment": [-0.2 * sx, 0.2 * sy, -0.15 * sz],
            "length_offset": 0.01 * i, "tension_min": 10.0, "tension_max": 500.0,
        }
        cables.append(c)
    cables[0]["pulley"] = {"radius": 0.03, "axis": [0.0, 0.0, 1.0]}
    cables[1]["pulley"] = {"radius": 0.04}
    cables[2]["axial_stiffness"] = 1.0e5
    cables[3]["spool"] = {"radius": 0.03, "buildup": 1e-5, "line_count": 2, "encoder": "counts",
                          "counts_per_rev": 4096, "gear_ratio": 5.0, "direction": -1,
                          "identify": ["radius"]}
    cables[4]["prior"] = {"anchor": [0.01, 0.01, 0.0], "length_offset": 0.05,
                          "attachment": [0.002, 0.002, math.inf]}
    return {
        "name": "rigid8", "dimension": 3, "mass": 10.0, "gravity": [0.0, 0.0, -9.81],
        "platform": "rigid", "inertia": [[0.2, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]],
        "start": {"position": [0.0, 0.0, 0.5], "orientation": [0.0, 0.0, 0.0, 1.0]},
        "cables": cables,
    }


def planar_rigid_dict() -> dict:
    signs = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    return {
        "name": "planar-rigid", "dimension": 2, "mass": 3.0, "gravity": [0.0, -9.81],
        "platform": "rigid", "inertia": 0.0325, "start": {"yaw": 0.1},
        "cables": [{"name": f"c{i}", "anchor": [1.5 * sx, 1.0 * sy],
                    "attachment": [-0.15 * sx, 0.1 * sy], "length_offset": 0.0,
                    "tension_min": 5.0, "tension_max": 200.0} for i, (sx, sy) in
                   enumerate(signs)],
    }


# -- round trips -------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [rigid_dict, planar_rigid_dict])
def test_dict_round_trip_of_every_new_key(make):
    d = make()
    r = robot_from_dict(d)
    back = robot_to_dict(r)
    assert robots_equal(robot_from_dict(back), r)
    # every key written survives with its value (spool defaults are written out explicitly)
    for k in ("platform", "inertia", "start"):
        assert back[k] == d[k]
    for c_in, c_out in zip(d["cables"], back["cables"], strict=True):
        for k, v in c_in.items():
            if k == "spool":
                assert {kk: c_out[k][kk] for kk in v} == v
            else:
                assert c_out[k] == v, k


def test_file_round_trip_keeps_unknown_keys_in_every_table(tmp_path):
    d = rigid_dict()
    d["lab"] = "IPAnema"
    d["start"]["note"] = "home"
    d["cables"][0]["pulley"]["make"] = "igus"
    d["cables"][3]["spool"]["material"] = "dyneema"
    d["cables"][4]["prior"]["source"] = "tape"
    d["cables"][5]["winch_id"] = 5
    path = tmp_path / "r.toml"
    path.write_text(tomli_w.dumps(d))
    r = load_robot(path)
    out = save_robot(r, tmp_path / "copy.toml")
    raw = tomllib.loads(out.read_text())
    assert raw["lab"] == "IPAnema" and raw["start"]["note"] == "home"
    assert raw["cables"][0]["pulley"]["make"] == "igus"
    assert raw["cables"][3]["spool"]["material"] == "dyneema"
    assert raw["cables"][4]["prior"]["source"] == "tape"
    assert raw["cables"][5]["winch_id"] == 5
    assert robots_equal(load_robot(out), r)
    assert raw["cables"][4]["prior"]["attachment"][2] == math.inf


def test_calibrated_rigid_file_keeps_everything(tmp_path):
    """The with_* helpers write estimates and stds back; the file carries them all."""
    r = robot_from_dict(rigid_dict())
    n = r.n_cables
    cal = (r.with_anchors(r.anchors + 0.01, np.full((n, 3), 0.002))
           .with_attachments(r.attachments + 0.001, np.full((n, 3), 0.0005))
           .with_length_offsets(r.length_offsets, np.full(n, 1e-4))
           .with_stiffness(np.where(np.arange(n) == 2, 9.5e4, np.inf), np.full(n, 2e3))
           .with_pulley_axes(np.tile([0.0, 0.1, 1.0], (n, 1)), np.full((n, 3), 0.01))
           .with_spools([None if s is None else s.with_values(radius=0.0301, radius_std=1e-5)
                         for s in r.spools]))
    cal = type(cal)(**{**cal.__dict__, "identification": {"estimator": "batch", "samples": 9}})
    path = save_robot(cal, tmp_path / "cal.toml")
    raw = tomllib.loads(path.read_text())
    back = load_robot(path)
    assert robots_equal(back, cal)
    assert raw["platform"] == "rigid" and raw["inertia"][2][2] == 0.3
    c0, c2, c3 = raw["cables"][0], raw["cables"][2], raw["cables"][3]
    assert c0["attachment_std"] == [0.0005] * 3 and c0["anchor_std"] == [0.002] * 3
    assert c0["pulley"]["axis_std"] == [0.01] * 3
    np.testing.assert_allclose(np.linalg.norm(c0["pulley"]["axis"]), 1.0)
    assert c2["axial_stiffness"] == 9.5e4 and c2["axial_stiffness_std"] == 2e3
    assert "axial_stiffness" not in raw["cables"][1]
    assert c3["spool"]["radius"] == 0.0301 and c3["spool"]["radius_std"] == 1e-5
    assert raw["cables"][4]["prior"]["length_offset"] == 0.05  # priors kept, not overwritten
    assert raw["identification"]["estimator"] == "batch"


# -- views and helpers -------------------------------------------------------------------------
def test_array_views_of_a_rigid_robot():
    r = robot_from_dict(rigid_dict())
    assert r.is_rigid and r.dof == 6 and r.n_rotations == 3
    assert r.attachments.shape == (8, 3)
    np.testing.assert_array_equal(r.inertia_matrix, np.diag([0.2, 0.2, 0.3]))
    np.testing.assert_array_equal(r.pulley_radii, [0.03, 0.04, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(r.pulley_axis_given, [True] + [False] * 7)
    axes = r.pulley_axes
    np.testing.assert_array_equal(axes[0], [0, 0, 1])
    np.testing.assert_allclose(np.linalg.norm(axes[1]), 1.0)  # the starting guess
    assert np.all(np.isnan(axes[2:]))
    assert r.axial_stiffness[2] == 1e5 and np.all(np.isinf(np.delete(r.axial_stiffness, 2)))
    assert r.has_pulleys and r.has_elastic_cables and r.has_spools
    assert r.spools[3].angle_per_unit == pytest.approx(-2 * np.pi / (4096 * 5.0))
    prior = r.prior_std("anchor")
    assert prior.shape == (8, 3) and np.all(np.isinf(prior[:4]))
    np.testing.assert_array_equal(prior[4], [0.01, 0.01, 0.0])
    np.testing.assert_array_equal(r.prior_std("length_offset")[3:6], [np.inf, 0.05, np.inf])
    np.testing.assert_array_equal(r.start_position, [0, 0, 0.5])
    np.testing.assert_array_equal(r.start_orientation, [0, 0, 0, 1])
    with pytest.raises(RobotFileError, match="unknown prior"):
        r.prior_std("mass")


def test_point_and_planar_views():
    point = load_robot(ROBOTS / "lab4_vertical_actual.toml")
    assert not point.is_rigid and point.dof == 2 and point.n_rotations == 0
    assert point.inertia_matrix.shape == (0, 0)
    np.testing.assert_array_equal(point.attachments, np.zeros((4, 2)))
    np.testing.assert_array_equal(point.start_position, [0, 0])
    assert point.start_orientation == 0.0
    planar = robot_from_dict(planar_rigid_dict())
    assert planar.dof == 3 and planar.inertia_matrix.shape == (1, 1)
    assert planar.start_orientation == pytest.approx(0.1)


def test_copy_helpers_drop_what_they_say():
    r = robot_from_dict(rigid_dict())
    pm = r.as_point_mass()
    assert not pm.is_rigid and pm.inertia is None and pm.start.orientation is None
    assert all(c.attachment is None for c in pm.cables)
    assert pm.cables[4].prior.attachment is None and pm.cables[4].prior.length_offset == 0.05
    back = pm.as_rigid(r.attachments, r.inertia_matrix)
    np.testing.assert_array_equal(back.attachments, r.attachments)
    assert not r.without_pulleys().has_pulleys
    assert not r.without_elasticity().has_elastic_cables
    assert r.with_stiffness(None).axial_stiffness.tolist() == [np.inf] * 8
    with pytest.raises(RobotFileError, match="platform = 'rigid'"):
        pm.with_attachments(np.zeros((8, 3)))
    with pytest.raises(RobotFileError, match="shape"):
        r.with_attachments(np.zeros((7, 3)))
    with pytest.raises(RobotFileError, match="spools"):
        r.with_spools([None])


def test_rigid_cables_may_share_an_anchor_with_different_attachments():
    d = planar_rigid_dict()
    d["cables"][1]["anchor"] = d["cables"][0]["anchor"]
    r = robot_from_dict(d)
    assert np.array_equal(r.anchors[0], r.anchors[1])
    d["cables"][1]["attachment"] = d["cables"][0]["attachment"]
    with pytest.raises(RobotFileError, match="share the same anchor and attachment"):
        robot_from_dict(d)


def test_minimum_cable_counts():
    d = planar_rigid_dict()
    d["cables"] = d["cables"][:3]
    assert robot_from_dict(d).n_cables == 3  # planar rigid: 3
    d["cables"] = d["cables"][:2]
    with pytest.raises(RobotFileError, match="rigid 2-D platform needs at least 3 cables, got 2"):
        robot_from_dict(d)
    s = rigid_dict()
    s["cables"] = s["cables"][:3]
    assert robot_from_dict(s).n_cables == 3  # suspended under gravity: 3
    s["gravity"] = [0.0, 0.0, 0.0]
    with pytest.raises(RobotFileError, match="at least 6 cables, got 3"):
        robot_from_dict(s)
    s["cables"] = rigid_dict()["cables"][:6]
    assert robot_from_dict(s).n_cables == 6


# -- invalid keys ------------------------------------------------------------------------------
def _edit(make, path, value=None, delete=False):
    d = make()
    target = d
    for key in path[:-1]:
        target = target[key]
    if delete:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return d


R, P = rigid_dict, planar_rigid_dict
INVALID = {
    "platform_unknown": (R, ["platform"], "soft", ["platform", "soft"]),
    "rigid_without_inertia": (R, ["inertia"], None, ["missing key", "inertia"]),
    "rigid_without_attachment": (R, ["cables", 2, "attachment"], None,
                                 ["w2", "missing key", "attachment"]),
    "attachment_on_point_mass": (lambda: {**R(), "platform": "point", "inertia": None},
                                 None, None, ["w0", "attachment", "platform = 'rigid'"]),
    "inertia_on_point_mass": (lambda: {**P(), "platform": "point", "start": None, "cables": [
        {k: v for k, v in c.items() if k != "attachment"} for c in P()["cables"]]},
        None, None, ["inertia", "only for platform = 'rigid'"]),
    "attachment_size": (R, ["cables", 1, "attachment"], [0.1, 0.2], ["attachment",
                                                                     "expected 3"]),
    "attachment_std_negative": (R, ["cables", 1, "attachment_std"], [0.1, -0.2, 0.0],
                                ["attachment_std", ">= 0"]),
    "inertia_not_symmetric": (R, ["inertia"], [[0.2, 0.1, 0], [0, 0.2, 0], [0, 0, 0.3]],
                              ["inertia", "symmetric"]),
    "inertia_not_pd": (R, ["inertia"], [[0.2, 0, 0], [0, -0.2, 0], [0, 0, 0.3]],
                       ["inertia", "positive definite"]),
    "inertia_shape": (R, ["inertia"], [[0.2, 0], [0, 0.2]], ["inertia", "3x3"]),
    "inertia_planar_matrix": (P, ["inertia"], [[0.1]], ["inertia", "one number"]),
    "inertia_planar_zero": (P, ["inertia"], 0.0, ["inertia", "positive"]),
    "pulley_radius_negative": (R, ["cables", 0, "pulley", "radius"], -0.03,
                               ["w0", "pulley.radius", "positive"]),
    "pulley_radius_missing": (R, ["cables", 0, "pulley", "radius"], None,
                              ["w0", "pulley", "missing key", "radius"]),
    "pulley_axis_not_unit": (R, ["cables", 0, "pulley", "axis"], [0.0, 0.0, 2.0],
                             ["pulley.axis", "unit vector"]),
    "pulley_axis_size": (R, ["cables", 0, "pulley", "axis"], [0.0, 1.0],
                         ["pulley.axis", "expected 3"]),
    "pulley_not_a_table": (R, ["cables", 0, "pulley"], 0.03, ["pulley", "table"]),
    "stiffness_zero": (R, ["cables", 2, "axial_stiffness"], 0.0,
                       ["w2", "axial_stiffness", "positive"]),
    "stiffness_std_alone": (R, ["cables", 1, "axial_stiffness_std"], 10.0,
                            ["axial_stiffness_std", "no axial_stiffness"]),
    "spool_radius_zero": (R, ["cables", 3, "spool", "radius"], 0.0,
                          ["w3", "spool.radius", "positive"]),
    "spool_buildup_negative": (R, ["cables", 3, "spool", "buildup"], -1e-5,
                               ["spool.buildup", ">= 0"]),
    "spool_line_count": (R, ["cables", 3, "spool", "line_count"], 0,
                         ["spool.line_count", ">= 1"]),
    "spool_line_count_float": (R, ["cables", 3, "spool", "line_count"], 2.5,
                               ["spool.line_count", "integer"]),
    "spool_encoder": (R, ["cables", 3, "spool", "encoder"], "deg",
                      ["spool.encoder", "deg", "counts"]),
    "spool_counts_missing": (R, ["cables", 3, "spool", "counts_per_rev"], None,
                             ["spool.counts_per_rev", "missing"]),
    "spool_counts_with_rad": (lambda: _edit(R, ["cables", 3, "spool", "encoder"], "rad"),
                              None, None, ["counts_per_rev", "only for encoder = 'counts'"]),
    "spool_direction": (R, ["cables", 3, "spool", "direction"], 0,
                        ["spool.direction", "1 or -1"]),
    "spool_gear_ratio": (R, ["cables", 3, "spool", "gear_ratio"], -2.0,
                         ["spool.gear_ratio", "positive"]),
    "spool_identify_unknown": (R, ["cables", 3, "spool", "identify"], ["radius", "colour"],
                               ["spool.identify", "colour"]),
    "spool_identify_not_list": (R, ["cables", 3, "spool", "identify"], "radius",
                                ["spool.identify", "list"]),
    "prior_negative": (R, ["cables", 4, "prior", "length_offset"], -0.1,
                       ["w4", "prior.length_offset", ">= 0"]),
    "prior_anchor_size": (R, ["cables", 4, "prior", "anchor"], [0.1, 0.1],
                          ["prior.anchor", "3 standard deviations"]),
    "prior_without_stiffness": (R, ["cables", 4, "prior", "axial_stiffness"], 1e4,
                                ["prior.axial_stiffness", "no axial_stiffness"]),
    "prior_spool_without_spool": (R, ["cables", 4, "prior", "spool_radius"], 1e-3,
                                  ["prior.spool_radius", "no [cables.spool]"]),
    "prior_spool_not_identified": (R, ["cables", 3, "prior"], {"spool_buildup": 1e-6},
                                   ["prior.spool_buildup", "not in spool.identify"]),
    "prior_spool_zero_but_identified": (R, ["cables", 3, "prior"], {"spool_radius": 0.0},
                                        ["prior.spool_radius", "is 0", "identify"]),
    "prior_pulley_without_pulley": (R, ["cables", 4, "prior", "pulley_axis"], 0.1,
                                    ["prior.pulley_axis", "no [cables.pulley]"]),
    "start_quaternion_not_unit": (R, ["start", "orientation"], [0.0, 0.0, 0.0, 2.0],
                                  ["start.orientation", "unit quaternion"]),
    "start_quaternion_size": (R, ["start", "orientation"], [0.0, 0.0, 1.0],
                              ["start.orientation", "quaternion"]),
    "start_yaw_on_spatial": (R, ["start", "yaw"], 0.1, ["start.yaw", "planar"]),
    "start_orientation_on_planar": (P, ["start", "orientation"], [0.0, 0.0, 0.0, 1.0],
                                    ["start.orientation", "spatial"]),
    "start_position_size": (P, ["start", "position"], [0.0, 0.0, 0.0],
                            ["start.position", "expected 2"]),
}


def _invalid(case):
    make, path, value, _ = INVALID[case]
    if path is None:
        d = make()
        return {k: v for k, v in d.items() if v is not None}
    return _edit(make, path, value, delete=value is None)


@pytest.mark.parametrize("case", sorted(INVALID))
def test_invalid_new_key(case):
    with pytest.raises(RobotFileError) as info:
        robot_from_dict(_invalid(case))
    msg = str(info.value)
    assert "\n" not in msg
    for needle in INVALID[case][3]:
        assert needle.lower() in msg.lower(), (needle, msg)


def test_attachment_on_point_mass_names_the_cable():
    d = rigid_dict()
    del d["platform"], d["inertia"]
    with pytest.raises(RobotFileError, match="'w0' attachment is only for platform = 'rigid'"):
        robot_from_dict(d)


@pytest.mark.parametrize("case", ["rigid_without_attachment", "pulley_radius_negative",
                                  "spool_counts_missing", "prior_negative",
                                  "start_quaternion_not_unit"])
def test_robot_check_cli_names_the_new_key(case, tmp_path):
    path = tmp_path / f"{case}.toml"
    path.write_text(tomli_w.dumps(_invalid(case)))
    proc = run_cli("robot", "check", path)
    assert proc.returncode == 2
    assert_clean_error(proc, path.name, *INVALID[case][3])


def test_dataclasses_check_their_own_values():
    with pytest.raises(RobotFileError, match="pulley.radius"):
        Pulley(radius=0.0)
    with pytest.raises(RobotFileError, match="spool.identify lists a parameter twice"):
        Spool(radius=0.03, identify=("radius", "radius"))
    with pytest.raises(RobotFileError, match="prior.anchor"):
        CablePrior(anchor=np.array([0.1, np.nan]))
    assert Spool(radius=0.03).angle_per_unit == 1.0


# -- shipped robots ----------------------------------------------------------------------------
NEW_SHIPPED = ["spatial8_rigid", "planar4_rigid", "hangprinter4", "spatial4_pulleys_elastic"]


@pytest.mark.parametrize("stem", NEW_SHIPPED)
def test_new_shipped_pairs_match(stem):
    actual = load_robot(ROBOTS / f"{stem}_actual.toml")
    nominal = load_robot(ROBOTS / f"{stem}_nominal.toml")
    assert actual.cable_names == nominal.cable_names
    assert actual.platform == nominal.platform and actual.dimension == nominal.dimension


def test_spatial8_rigid_geometry():
    a = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
    n = load_robot(ROBOTS / "spatial8_rigid_nominal.toml")
    assert (a.is_rigid, a.n_cables, a.mass, a.dof) == (True, 8, 10.0, 6)
    np.testing.assert_array_equal(np.ptp(a.anchors, axis=0), [4.0, 3.0, 3.0])
    np.testing.assert_allclose(np.ptp(a.attachments, axis=0), [0.4, 0.4, 0.3])
    err = np.linalg.norm(n.anchors - a.anchors, axis=1)
    assert np.all((err >= 0.03) & (err <= 0.05)), err
    att = np.linalg.norm(n.attachments - a.attachments, axis=1)
    assert np.all((att > 0.004) & (att < 0.006)), att
    # crossed: an upper cable runs to the lower face on the other side in x
    up = [i for i in range(8) if a.anchors[i, 2] > 0]
    assert all(a.attachments[i, 2] < 0 and a.attachments[i, 0] * a.anchors[i, 0] < 0
               for i in up)


def test_hangprinter_like_robot():
    a = load_robot(ROBOTS / "hangprinter4_actual.toml")
    n = load_robot(ROBOTS / "hangprinter4_nominal.toml")
    low = a.anchors[:3]
    sides = np.linalg.norm(low - np.roll(low, 1, axis=0), axis=1)
    assert np.all((sides > 2.8) & (sides < 3.2)), sides
    assert 2.3 < a.anchors[3, 2] < 2.6 and a.anchors[2, 2] == -0.0755
    assert all(s is not None and s.encoder == "counts" for s in a.spools)
    assert [s.line_count for s in a.spools] == [2, 2, 2, 4]
    assert all(s.identify == ("radius", "buildup") for s in n.spools)
    # the encoders are zeroed at home (the origin), as a Hangprinter user does
    np.testing.assert_allclose(a.length_offsets, np.linalg.norm(a.anchors, axis=1), atol=1e-6)
    prior = n.prior_std("anchor")
    np.testing.assert_array_equal(prior[2, 2], 0.0)  # "anchor C is 75.5 mm below home"
    assert n.anchors[2, 2] == -0.0755
    off = np.linalg.norm(n.anchors - a.anchors, axis=1)
    assert np.all((off >= 0.02) & (off <= 0.05)), off


def test_pulley_elastic_robot():
    a = load_robot(ROBOTS / "spatial4_pulleys_elastic_actual.toml")
    n = load_robot(ROBOTS / "spatial4_pulleys_elastic_nominal.toml")
    assert np.all((a.pulley_radii >= 0.025) & (a.pulley_radii <= 0.05))
    assert np.all(a.axial_stiffness == 1e5)
    assert a.pulley_axis_given.all() and n.pulley_axis_given.tolist() == [True, True, False,
                                                                           False]
    assert np.ptp(a.anchors[:, 0]) >= 10.0
    geo = cable_geometry(a, a.start_position)
    assert geo.valid.all()
    # a ~10 m cable at ~200-300 N stretches by centimetres at EA = 100 kN
    assert np.all((geo.lengths > 8.0) & (geo.lengths < 11.0))


def _feasible(robot, p, R):
    geo = cable_geometry(robot, p, R)
    w = np.zeros(robot.dof)
    w[: robot.dimension] = -robot.mass * robot.gravity
    bounds = list(zip(robot.tension_min, robot.tension_max, strict=True))
    res = linprog(np.zeros(robot.n_cables), A_eq=geo.wrench_matrix, b_eq=w, bounds=bounds,
                  method="highs")
    return res.status == 0


def test_shipped_rigid_robots_hold_their_platform_when_it_turns():
    """Wrench-feasible (HiGHS LP) at the start and over the rotations the benchmarks use."""
    rng = np.random.default_rng(7)
    sp = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
    assert _feasible(sp, sp.start_position, quat_to_matrix(sp.start_orientation))
    ok = [_feasible(sp, rng.uniform(-0.5, 0.5, 3), so3_exp(rng.uniform(-1, 1, 3) * 0.35))
          for _ in range(40)]
    assert np.mean(ok) > 0.9
    pl = load_robot(ROBOTS / "planar4_rigid_actual.toml")
    ok = [_feasible(pl, rng.uniform(-1, 1, 2) * [0.6, 0.4],
                    yaw_to_matrix(rng.uniform(-1, 1) * np.radians(20))) for _ in range(40)]
    assert all(ok)
    for stem in ("hangprinter4_actual", "spatial4_pulleys_elastic_actual"):
        r = load_robot(ROBOTS / f"{stem}.toml")
        start = r.start_position + (np.array([0, 0, 0.3]) if stem.startswith("hang") else 0)
        assert _feasible(r, start, None), stem


def test_robot_check_prints_the_new_keys():
    proc = run_cli("robot", "check", ROBOTS / "spatial4_pulleys_elastic_nominal.toml")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "spatial robot, 4 cables" in lines[0]
    assert "pulley r=0.025 m" in lines[1] and "EA=80000 N" in lines[1]
    assert "(axis to identify)" in lines[3]
    proc = run_cli("robot", "check", ROBOTS / "spatial8_rigid_actual.toml")
    assert proc.returncode == 0, proc.stderr
    assert "spatial rigid robot, 8 cables" in proc.stdout.splitlines()[0]
    assert "inertia" in proc.stdout and "attachment [" in proc.stdout


def test_deep_copies_are_independent():
    d = rigid_dict()
    e = copy.deepcopy(d)
    robot_from_dict(d)
    assert d == e  # parsing does not mutate the input
