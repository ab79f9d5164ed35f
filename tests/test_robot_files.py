"""Robot model and TOML robot files: validation, round trips, shipped files, CLI errors."""

from __future__ import annotations

import copy
import importlib.util
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from conftest import (
    REPO,
    THESIS_3_ACTUAL,
    THESIS_3_INITIAL,
    THESIS_4_ACTUAL,
    THESIS_4_INITIAL,
    assert_clean_error,
    run_cli,
)

from cableid.errors import InputFileNotFoundError, RobotFileError
from cableid.io.robotfile import (
    dumps_robot,
    load_robot,
    robot_from_dict,
    robot_to_dict,
    robots_equal,
    save_robot,
)
from cableid.model.robot import Cable, Robot, StribeckFriction

ROBOTS = REPO / "data" / "robots"
SHIPPED = sorted(ROBOTS.glob("*.toml"))

FRICTION = {
    "model": "stribeck", "static_neg": -3.0, "coulomb_neg": -5.0, "static_pos": 3.0,
    "coulomb_pos": 5.0, "viscous": 20.0, "stribeck_velocity_1": 0.01,
    "stribeck_velocity_2": 0.05, "deadband": 0.002,
}


def base_dict() -> dict:
    """The contract's example robot file as a dict (3 cables, planar, with friction)."""
    return {
        "name": "thesis-3cable",
        "dimension": 2,
        "mass": 50.0,
        "gravity": [0.0, 0.0],
        "cables": [
            {"name": f"c{i + 1}", "anchor": list(a), "length_offset": 0.0,
             "tension_min": 200.0, "tension_max": 2000.0, "friction": dict(FRICTION)}
            for i, a in enumerate(THESIS_3_ACTUAL)
        ],
    }


# -- shipped files ----------------------------------------------------------------------------
def test_all_shipped_robots_exist():
    names = {p.name for p in SHIPPED}
    assert {
        "thesis3_actual.toml", "thesis3_initial.toml", "thesis4_actual.toml",
        "thesis4_initial.toml", "lab4_vertical_actual.toml", "lab4_vertical_nominal.toml",
        "spatial8_actual.toml", "spatial8_nominal.toml",
        "spatial8_rigid_actual.toml", "spatial8_rigid_nominal.toml",
        "planar4_rigid_actual.toml", "planar4_rigid_nominal.toml",
        "hangprinter4_actual.toml", "hangprinter4_nominal.toml",
        "spatial4_pulleys_elastic_actual.toml", "spatial4_pulleys_elastic_nominal.toml",
    } <= names


@pytest.mark.parametrize(
    ("file", "anchors", "tmin"),
    [
        ("thesis3_actual.toml", THESIS_3_ACTUAL, 200.0),
        ("thesis3_initial.toml", THESIS_3_INITIAL, 200.0),
        ("thesis4_actual.toml", THESIS_4_ACTUAL, 50.0),
        ("thesis4_initial.toml", THESIS_4_INITIAL, 50.0),
    ],
)
def test_thesis_robot_files_hold_the_thesis_tables(file, anchors, tmin):
    r = load_robot(ROBOTS / file)
    np.testing.assert_array_equal(r.anchors, anchors)  # Tables 3.2/3.3/4.1/4.3
    assert r.mass == 50.0
    np.testing.assert_array_equal(r.gravity, [0.0, 0.0])
    np.testing.assert_array_equal(r.tension_min, tmin)
    np.testing.assert_array_equal(r.tension_max, 2000.0)
    assert r.cable_names == tuple(f"c{i + 1}" for i in range(len(anchors)))


def test_lab_robot_has_friction_gravity_and_realistic_names():
    actual = load_robot(ROBOTS / "lab4_vertical_actual.toml")
    nominal = load_robot(ROBOTS / "lab4_vertical_nominal.toml")
    assert actual.has_friction and nominal.has_friction
    np.testing.assert_array_equal(actual.gravity, [0.0, -9.81])
    assert actual.cable_names == nominal.cable_names
    assert all(n.startswith("winch_") for n in actual.cable_names)
    err = np.linalg.norm(actual.anchors - nominal.anchors, axis=1)
    assert np.all((err > 1e-3) & (err < 0.05))  # a few mm to cm
    f = actual.cables[0].friction
    assert f is not None and f.static_neg < 0 < f.static_pos and f.deadband == 0.002
    assert np.any(actual.length_offsets != 0) and np.all(nominal.length_offsets == 0)


def test_spatial_robot():
    r = load_robot(ROBOTS / "spatial8_actual.toml")
    assert (r.dimension, r.n_cables, r.mass) == (3, 8, 10.0)
    np.testing.assert_array_equal(np.ptp(r.anchors, axis=0), [4.0, 4.0, 3.0])
    np.testing.assert_array_equal(r.gravity, [0.0, 0.0, -9.81])


def test_shipped_files_are_what_the_script_writes(tmp_path):
    spec = importlib.util.spec_from_file_location("make_robots", REPO / "data" / "make_robots.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(tmp_path)
    for p in SHIPPED:
        assert (tmp_path / p.name).read_text() == p.read_text(), p.name


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_round_trip(path, tmp_path):
    r = load_robot(path)
    out = save_robot(r, tmp_path / "copy.toml")
    r2 = load_robot(out)
    assert robots_equal(r, r2)
    assert out.read_text() == path.read_text()


# -- round trips ------------------------------------------------------------------------------
def calibrated_robot() -> Robot:
    fr = StribeckFriction(**{k: v for k, v in FRICTION.items()}).with_theta(
        [-2.9, -5.1, 3.05, 4.93, 19.7], std=[0.1, 0.2, 0.11, 0.21, 0.5]
    )
    cables = tuple(
        Cable(name=n, anchor=np.array(a) + 0.01, length_offset=0.1 * i, tension_min=200.0,
              tension_max=2000.0, friction=fr, anchor_std=np.array([0.003, 0.004]),
              length_offset_std=0.002, extra={"winch_id": i})
        for i, (n, a) in enumerate(zip(("left", "right", "top"), THESIS_3_ACTUAL, strict=True))
    )
    return Robot(
        name="calibrated", dimension=2, mass=50.0, gravity=np.zeros(2), cables=cables,
        identification={"log": "run.mcap", "estimator": "rls", "samples_used": 12345,
                        "residual_rms": 0.0123, "dropped": {"pose": 3}},
        extra={"comment": "bench A"},
    )


def test_round_trip_keeps_std_identification_and_extra_keys(tmp_path):
    r = calibrated_robot()
    path = save_robot(r, tmp_path / "cal.toml")
    back = load_robot(path)
    assert robots_equal(r, back)
    c = back.cables[1]
    np.testing.assert_array_equal(c.anchor_std, [0.003, 0.004])
    assert c.length_offset_std == 0.002 and c.extra == {"winch_id": 1}
    assert c.friction.viscous == 19.7 and c.friction.viscous_std == 0.5
    assert back.identification["samples_used"] == 12345
    assert back.identification["dropped"] == {"pose": 3}
    assert back.extra == {"comment": "bench A"}
    raw = tomllib.loads(path.read_text())
    assert raw["cables"][0]["anchor_std"] == [0.003, 0.004]
    assert raw["cables"][0]["friction"]["coulomb_pos_std"] == 0.21
    assert raw["identification"]["estimator"] == "rls"


def test_dict_round_trip_equals_input():
    d = base_dict()
    assert robot_to_dict(robot_from_dict(d)) == d


def test_save_is_atomic_on_failure(tmp_path):
    target = tmp_path / "robot.toml"
    target.write_text("old contents")
    bad = calibrated_robot()
    object.__setattr__(bad, "extra", {"unwritable": object()})
    with pytest.raises(TypeError):
        save_robot(bad, target)
    assert target.read_text() == "old contents"
    assert list(tmp_path.iterdir()) == [target]


def test_robot_views(robot3):
    assert robot3.n_cables == 3 and robot3.cable_index("c2") == 1
    with pytest.raises(KeyError):
        robot3.cable_index("nope")
    moved = robot3.with_anchors(robot3.anchors + 1.0)
    np.testing.assert_array_equal(moved.anchors, np.array(THESIS_3_ACTUAL) + 1.0)
    assert robot3.with_length_offsets([1, 2, 3]).length_offsets.tolist() == [1, 2, 3]
    with pytest.raises(RobotFileError, match="shape"):
        robot3.with_anchors(np.zeros((2, 2)))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputFileNotFoundError, match="not found"):
        load_robot(tmp_path / "nope.toml")
    with pytest.raises(InputFileNotFoundError, match="directory"):
        load_robot(tmp_path)


# -- invalid robot files ----------------------------------------------------------------------
def _variant(edit):
    d = base_dict()
    edit(d)
    return d


def _set(path, value):
    def edit(d):
        target = d
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return edit


def _delete(path):
    def edit(d):
        target = d
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return edit


INVALID = {
    "missing_mass": (_delete(["mass"]), ["missing key", "mass"]),
    "missing_cables": (_delete(["cables"]), ["missing key", "cables"]),
    "missing_anchor": (_delete(["cables", 1, "anchor"]), ["cables[1]", "anchor"]),
    "missing_tension_max": (_delete(["cables", 0, "tension_max"]), ["tension_max"]),
    "anchor_3_components": (_set(["cables", 2, "anchor"], [0.5, 14.0, 1.0]),
                            ["anchor", "3 components", "expected 2"]),
    "gravity_1_component": (_set(["gravity"], [0.0]), ["gravity", "expected 2"]),
    "zero_mass": (_set(["mass"], 0.0), ["mass", "positive", "0"]),
    "negative_mass": (_set(["mass"], -5.0), ["mass", "-5"]),
    "mass_not_a_number": (_set(["mass"], "heavy"), ["mass", "heavy"]),
    "tmin_above_tmax": (_set(["cables", 1, "tension_min"], 3000.0),
                        ["c2", "tension_min", "3000", "tension_max", "2000"]),
    "negative_tmin": (_set(["cables", 0, "tension_min"], -1.0), ["tension_min", "-1"]),
    "duplicate_names": (_set(["cables", 2, "name"], "c1"), ["duplicate", "c1"]),
    "too_few_cables": (lambda d: d["cables"].pop(), ["at least 3 cables", "got 2"]),
    "dimension_4": (_set(["dimension"], 4), ["dimension", "4"]),
    "shared_anchor": (_set(["cables", 1, "anchor"], list(THESIS_3_ACTUAL[0])),
                      ["same anchor"]),
    "nan_anchor": (_set(["cables", 0, "anchor"], [float("nan"), 1.0]), ["anchor", "finite"]),
    "friction_missing_viscous": (_delete(["cables", 0, "friction", "viscous"]),
                                 ["friction", "viscous"]),
    "friction_model": (_set(["cables", 0, "friction", "model"], "lugre"),
                       ["friction.model", "lugre"]),
    "friction_negative_vs1": (_set(["cables", 0, "friction", "stribeck_velocity_1"], -0.01),
                              ["stribeck_velocity_1", "positive"]),
}


@pytest.mark.parametrize("case", sorted(INVALID))
def test_invalid_robot_dict(case):
    edit, needles = INVALID[case]
    with pytest.raises(RobotFileError) as info:
        robot_from_dict(_variant(edit))
    msg = str(info.value)
    assert "\n" not in msg
    for needle in needles:
        assert needle.lower() in msg.lower(), (needle, msg)


def _write(tmp_path: Path, case: str) -> Path:
    edit, _ = INVALID[case]
    d = _variant(edit)
    path = tmp_path / f"{case}.toml"
    # NaN is valid TOML (nan) and tomli_w writes it
    path.write_text(tomli_w.dumps(d))
    return path


@pytest.mark.parametrize("case", sorted(INVALID))
def test_robot_check_cli_invalid(case, tmp_path):
    path = _write(tmp_path, case)
    proc = run_cli("robot", "check", path)
    assert_clean_error(proc, path.name, *INVALID[case][1])
    assert proc.returncode == 2


def test_robot_check_cli_not_toml_and_missing(tmp_path):
    bad = tmp_path / "garbage.toml"
    bad.write_bytes(b"name = \n\x00\xff[[[")
    assert_clean_error(run_cli("robot", "check", bad), "garbage.toml", "not a valid TOML")
    assert_clean_error(run_cli("robot", "check", tmp_path / "absent.toml"), "not found")


def test_robot_check_cli_summary():
    proc = run_cli("robot", "check", ROBOTS / "lab4_vertical_actual.toml")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("lab-4cable-vertical: planar robot, 4 cables, mass 5 kg")
    assert len(lines) == 5 and "winch_bl" in lines[1] and "friction=stribeck" in lines[1]
    assert "tension [5, 300] N" in lines[1]


def _identify_available() -> bool:
    try:
        from cableid.identification import identify_files  # noqa: F401
    except ImportError:
        return False
    return True


needs_identify = pytest.mark.skipif(
    not _identify_available(), reason="cableid.identification.identify_files not built yet"
)

IDENTIFY_CASES = [  # the contract's list (each subprocess imports the whole identify stack)
    "missing_mass", "anchor_3_components", "zero_mass", "tmin_above_tmax", "duplicate_names",
    "too_few_cables",
]


@needs_identify
@pytest.mark.parametrize("case", IDENTIFY_CASES)
def test_identify_cli_fails_on_the_robot_file(case, tmp_path):
    """``cableid identify`` loads the robot first: a bad robot file is its one-line error."""
    path = _write(tmp_path, case)
    log = tmp_path / "x.mcap"
    log.write_bytes(b"\x89MCAP0\r\n")  # exists; the robot file must be rejected first
    out = tmp_path / "o.toml"
    proc = run_cli("identify", log, "--robot", path, "--output", out)
    assert_clean_error(proc, path.name, *INVALID[case][1])
    assert proc.returncode == 2
    assert not out.exists()


@needs_identify
def test_identify_cli_missing_robot_file(tmp_path):
    log = tmp_path / "x.mcap"
    log.write_bytes(b"\x89MCAP0\r\n")
    out = tmp_path / "o.toml"
    out.write_text("keep me")
    proc = run_cli("identify", log, "--robot", tmp_path / "none.toml", "--output", out)
    assert_clean_error(proc, "none.toml", "not found")
    assert out.read_text() == "keep me"


def test_dumps_is_toml_with_contract_key_order():
    text = dumps_robot(robot_from_dict(base_dict()))
    keys = [ln.split(" =")[0] for ln in text.splitlines() if " = " in ln][:4]
    assert keys == ["name", "dimension", "mass", "gravity"]
    assert tomllib.loads(text) == base_dict()
    assert copy.deepcopy(base_dict()) == base_dict()


def test_robot_check_calibrated_file_in_process(tmp_path):
    """typer's CliRunner: a calibrated file (with _std keys) checks fine."""
    from typer.testing import CliRunner

    from cableid.cli import app

    path = save_robot(calibrated_robot(), tmp_path / "cal.toml")
    result = CliRunner().invoke(app, ["robot", "check", str(path)])
    assert result.exit_code == 0, result.output
    assert result.output.splitlines()[0] == (
        "calibrated: planar robot, 3 cables, mass 50 kg, gravity [0.0, 0.0]")
    assert "left: anchor [-14.99, -13.99]" in result.output
