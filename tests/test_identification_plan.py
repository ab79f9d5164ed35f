"""The fit plan for every method and data combination, on its own (no fitting), and the
parameter layout it carries."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import THESIS_4_ACTUAL, make_robot

from cableid.errors import IdentificationError, MethodError
from cableid.identification.layout import GROUPS, Layout, group
from cableid.identification.plan import (
    METHODS,
    NOTE_DYNAMICS_LOAD_CELLS,
    NOTE_DYNAMICS_NO_TABLES,
    NOTE_FRICTION_KEPT,
    Carries,
    FitPlan,
    describe,
    make_plan,
)
from cableid.model.robot import StribeckFriction

FR = StribeckFriction(-3.0, -5.0, 3.0, 5.0, 20.0, 0.01, 0.05, 0.002)
PLAIN = make_robot(THESIS_4_ACTUAL, tmin=50.0)
TABLES = PLAIN.with_friction([FR] * 4)

ALL = Carries(lengths=True, tension=True, command=True)
NO_LOAD_CELLS = Carries(lengths=True, tension=False, command=True)
LENGTHS = Carries(lengths=True, tension=False, command=False)
TENSIONS = Carries(lengths=False, tension=True, command=False)
TENSIONS_CMD = Carries(lengths=False, tension=True, command=True)
NOTHING = Carries(lengths=False, tension=False, command=True)

GEO = ("anchors", "offsets")

# method, what the run carries, robot -> estimator, blocks, groups, friction, starts, fusion
CASES = [
    ("auto", ALL, TABLES, "joint", ("kinematic", "force"), GEO, "load_cells",
     ("nominal", "squared_lengths"), "informative"),
    ("auto", ALL, PLAIN, "joint", ("kinematic", "force"), GEO, "none",
     ("nominal", "squared_lengths"), "informative"),
    ("auto", NO_LOAD_CELLS, TABLES, "kinematic", ("kinematic",), GEO, "nominal",
     ("nominal", "squared_lengths"), "all"),
    ("auto", LENGTHS, TABLES, "kinematic", ("kinematic",), GEO, "none",
     ("nominal", "squared_lengths"), "all"),
    ("auto", TENSIONS, TABLES, "force", ("force",), ("anchors",), "none",
     ("nominal", "force_balance"), "all"),
    ("auto", TENSIONS_CMD, TABLES, "force", ("force",), ("anchors",), "load_cells",
     ("nominal", "force_balance"), "all"),
    ("kinematic", ALL, TABLES, "kinematic", ("kinematic",), GEO, "load_cells",
     ("nominal", "squared_lengths"), "all"),
    ("force", ALL, TABLES, "force", ("force",), ("anchors",), "load_cells",
     ("nominal", "force_balance"), "all"),
    ("joint", ALL, TABLES, "joint", ("kinematic", "force"), GEO, "load_cells",
     ("nominal", "squared_lengths"), "all"),
    ("dynamics", NO_LOAD_CELLS, TABLES, "kinematic", ("kinematic", "dynamics"),
     (*GEO, "friction"), "dynamics", ("nominal", "squared_lengths"), "all"),
    ("dynamics", ALL, TABLES, "kinematic", ("kinematic",), GEO, "load_cells",
     ("nominal", "squared_lengths"), "all"),
    ("dynamics", NO_LOAD_CELLS, PLAIN, "kinematic", ("kinematic",), GEO, "none",
     ("nominal", "squared_lengths"), "all"),
    ("rls", ALL, TABLES, "rls", ("kinematic",), GEO, "none", ("nominal",), "all"),
    ("gradient", TENSIONS_CMD, TABLES, "gradient", ("force",), ("anchors",), "none",
     ("nominal",), "all"),
    ("kalman", LENGTHS, PLAIN, "kalman", ("kinematic",), GEO, "none", ("nominal",), "all"),
    ("ukf", ALL, TABLES, "ukf", ("kinematic",), GEO, "none", ("nominal",), "all"),
]


@pytest.mark.parametrize(
    ("method", "carries", "robot", "estimator", "blocks", "groups", "friction", "starts",
     "fusion"), CASES,
    ids=[f"{c[0]}-{'L' * c[1].lengths}{'T' * c[1].tension}{'C' * c[1].command}"
         f"-{'tables' if c[2].has_friction else 'plain'}" for c in CASES])
def test_plan_for_each_method_and_data(method, carries, robot, estimator, blocks, groups,
                                       friction, starts, fusion):
    plan = make_plan(method, carries, robot)
    assert isinstance(plan, FitPlan)
    assert (plan.method, plan.estimator, plan.blocks) == (method, estimator, blocks)
    assert plan.layout.groups == groups
    assert plan.layout.cable_names == robot.cable_names and plan.layout.dimension == 2
    assert (plan.friction, plan.starts, plan.fusion) == (friction, starts, fusion)
    assert plan.recursive == (estimator in ("rls", "gradient", "kalman", "ukf"))
    assert plan.staged == (not plan.recursive and len(blocks) > 1)
    notes = (NOTE_FRICTION_KEPT,) if friction == "nominal" else ()
    if method == "dynamics" and friction != "dynamics":  # says what runs instead
        notes += (NOTE_DYNAMICS_LOAD_CELLS if friction == "load_cells"
                  else NOTE_DYNAMICS_NO_TABLES,)
    assert plan.notes == notes


def test_plan_is_immutable():
    plan = make_plan("auto", ALL, TABLES)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.estimator = "force"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.layout.groups = ("anchors",)  # type: ignore[misc]


@pytest.mark.parametrize(("method", "carries", "match"), [
    ("magic", ALL, "unknown method 'magic'"),
    ("kinematic", TENSIONS, "needs encoder lengths"),
    ("joint", LENGTHS, "needs measured tensions"),
    ("force", LENGTHS, "needs measured tensions"),
    ("ukf", TENSIONS, "needs encoder lengths"),
    ("dynamics", TENSIONS_CMD, "'dynamics' needs encoder lengths"),
    ("dynamics", LENGTHS, "'dynamics' needs the command stream"),
    ("rls", NOTHING, "needs encoder lengths or tensions"),
])
def test_a_method_the_data_lacks_is_an_error(method, carries, match):
    with pytest.raises(MethodError, match=match):
        make_plan(method, carries, TABLES)


def test_auto_without_lengths_or_tensions_is_an_error():
    with pytest.raises(IdentificationError, match="neither encoder lengths nor tensions"):
        make_plan("auto", NOTHING, TABLES)


def test_every_method_has_a_plan_on_a_full_run():
    for method in METHODS:
        plan = make_plan(method, ALL, TABLES)
        assert describe(plan.estimator, plan.friction)


def test_description_names_the_friction_source():
    assert describe("kinematic", "dynamics").endswith("; friction from the dynamics")
    assert "measured - command" in describe("joint", "load_cells")
    assert describe("rls", "none") == "recursive least squares"


# -- layout --------------------------------------------------------------------------------------
def test_layout_places_groups_in_order_with_names_and_units():
    lay = Layout(("a", "b", "c"), 2, ("anchors", "offsets", "friction"))
    assert lay.size == 6 + 3 + 15
    assert lay.slice("anchors") == slice(0, 6)
    assert lay.slice("offsets") == slice(6, 9)
    assert lay.slice("friction") == slice(9, 24)
    assert lay.names[:3] == ("a.anchor_x", "a.anchor_y", "b.anchor_x")
    assert lay.names[6] == "a.length_offset" and lay.names[9] == "a.static_neg"
    assert lay.names[-1] == "c.viscous" and lay.units[-1] == "N s/m"
    np.testing.assert_array_equal(lay.indices("m"), np.arange(9))
    assert "friction" in lay and "attachments" not in lay


def test_layout_pack_and_get_round_trip():
    lay = Layout(("a", "b", "c"), 3, ("anchors", "offsets"))
    anchors = np.arange(9.0).reshape(3, 3)
    offsets = np.array([0.1, 0.2, 0.3])
    # values of groups the layout does not hold are ignored; missing ones are zeros
    theta = lay.pack(anchors=anchors, offsets=offsets, friction=np.ones((3, 5)))
    np.testing.assert_array_equal(theta, np.concatenate([anchors.ravel(), offsets]))
    np.testing.assert_array_equal(lay.get(theta, "anchors"), anchors)
    np.testing.assert_array_equal(lay.get(theta, "offsets"), offsets)
    assert lay.get(theta, "friction", None) is None
    with pytest.raises(IdentificationError, match="no parameter group 'friction'"):
        lay.get(theta, "friction")
    np.testing.assert_array_equal(lay.get(theta, "friction", np.zeros(2)), np.zeros(2))
    np.testing.assert_array_equal(lay.pack(anchors=anchors)[9:], np.zeros(3))
    assert set(lay.unpack(theta)) == {"anchors", "offsets"}


def test_layout_rejects_unknown_or_repeated_groups_and_wrong_sizes():
    with pytest.raises(IdentificationError, match="unknown parameter group 'pulleys'"):
        Layout(("a",), 2, ("anchors", "pulleys"))
    with pytest.raises(IdentificationError, match="repeat"):
        Layout(("a",), 2, ("anchors", "anchors"))
    lay = Layout(("a", "b"), 2, ("anchors",))
    with pytest.raises(IdentificationError, match="no parameter group 'offsets'"):
        lay.slice("offsets")
    with pytest.raises(IdentificationError, match="needs 4 values, got 3"):
        lay.pack(anchors=np.zeros(3))


def test_every_group_is_defined_for_planar_and_spatial_robots():
    for name in GROUPS:
        for d in (2, 3):
            g = group(name, d)
            assert len(g.keys) == len(g.units) and g.name == name
    assert group("anchors", 3).keys == ("anchor_x", "anchor_y", "anchor_z")
