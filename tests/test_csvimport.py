"""``cableid log import``: CSV samples -> contract MCAP (round trip through the reader), and
bad input (one line on stderr, exit 2, nothing written)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_clean_error, make_robot, run_cli

from cableid.errors import CsvFormatError
from cableid.io.csvimport import read_csv
from cableid.io.reader import read_run
from cableid.io.robotfile import load_robot, save_robot

HP = "data/robots/hangprinter4_nominal.toml"


def _write(path, header, rows):
    path.write_text("# a comment line\n" + ",".join(header) + "\n" +
                    "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


@pytest.mark.parametrize("encoding", ["ros2", "json"])
def test_counts_tension_and_pose_round_trip(tmp_path, encoding):
    robot = load_robot(HP)
    rng = np.random.default_rng(1)
    counts = rng.integers(-50000, 50000, (20, 4))
    tension = rng.uniform(5, 20, (20, 4))
    pose = rng.uniform(-0.5, 0.5, (20, 3))
    header = ["time"] + [f"{c}.counts" for c in "DCBA"] + [f"{c}.tension" for c in "ABCD"] + [
        "x", "y", "z"]
    rows = [[1.7e9 + 0.5 * k, *counts[k, ::-1], *tension[k], *pose[k]] for k in range(20)]
    csv = _write(tmp_path / "s.csv", header, rows)
    out = tmp_path / "s.mcap"
    proc = run_cli("log", "import", csv, "--robot", HP, "--output", out, "--encoding", encoding)
    assert proc.returncode == 0, proc.stderr
    run = read_run(out, robot)
    assert np.array_equal(run.length, counts)
    assert np.allclose(run.tension, tension)
    assert np.allclose(run.pose, pose)
    assert np.allclose(run.cable_t, 0.5 * np.arange(20))
    assert run.t0_ns == int(1.7e9 * 1e9)


def test_lengths_in_mm_without_pose_make_a_self_calibration_log(tmp_path):
    robot = make_robot([[0, -1.7, -0.1], [1.5, 0.9, -0.1], [-1.5, 0.9, -0.1], [0, 0, 2.5]],
                       name="hp")
    save_robot(robot, tmp_path / "r.toml")
    rows = [[k, 1.0 * k, -2.0 * k, 0.5, ""] if k == 3 else [k, 1.0 * k, -2.0 * k, 0.5, 7]
            for k in range(6)]
    csv = _write(tmp_path / "s.csv", ["time"] + [f"c{i}.length_mm" for i in range(1, 5)], rows)
    imported = read_csv(csv, robot)
    assert imported.dropped == 1 and imported.run.pose_t.size == 0
    assert np.allclose(imported.run.length[:, 0], 1e-3 * np.array([0, 1, 2, 4, 5]))


BAD = {
    "unknown_column": (["time", "A.lenth"], [[0, 1]], "A.lenth"),
    "not_a_number": (["time", "A.counts", "B.counts", "C.counts", "D.counts"],
                     [[0, 1, 2, 3, "abc"]], "abc"),
    "missing_cable": (["time", "A.counts", "B.counts", "C.counts"], [[0, 1, 2, 3]], "D"),
    "wrong_unit": (["time", "A.length", "B.counts", "C.counts", "D.counts"], [[0, 1, 2, 3, 4]],
                   "A.counts"),
    "times_not_increasing": (["time", "A.counts", "B.counts", "C.counts", "D.counts"],
                             [[1, 1, 2, 3, 4], [0, 1, 2, 3, 4]], "increase"),
    "header_only": (["time", "A.counts", "B.counts", "C.counts", "D.counts"], [], "no data"),
    "partial_tension": (["time", "A.counts", "B.counts", "C.counts", "D.counts", "A.tension"],
                        [[0, 1, 2, 3, 4, 5]], "tension"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_csv_is_one_line_and_writes_nothing(tmp_path, case):
    header, rows, needle = BAD[case]
    csv = _write(tmp_path / "bad.csv", header, rows)
    out = tmp_path / "out.mcap"
    proc = run_cli("log", "import", csv, "--robot", HP, "--output", out)
    assert_clean_error(proc, needle)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [csv]


def test_missing_csv_and_binary_file(tmp_path):
    out = tmp_path / "out.mcap"
    assert_clean_error(run_cli("log", "import", tmp_path / "nope.csv", "--output", out),
                       "nope.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x81garbage")
    assert_clean_error(run_cli("log", "import", tmp_path / "bin.csv", "--output", out), "bin.csv")
    assert not out.exists()


def test_a_file_that_is_not_samples_is_a_csv_format_error():
    with pytest.raises(CsvFormatError):
        read_csv("README.md")
