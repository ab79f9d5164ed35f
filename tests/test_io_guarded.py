"""The guarded opener, the guarded TOML loader and output paths: every class of hostile path
ends in one clean line (exit 2), never hangs, and leaves nothing behind (issue 15)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cableid.errors import (
    InputFileNotFoundError,
    InputTooLargeError,
    OutputPathError,
    RobotFileError,
    TopicMapError,
)
from cableid.io.files import (
    MAX_TOML_BYTES,
    atomic_output,
    check_output_dir,
    check_readable,
    check_writable,
    load_toml,
    open_input,
    remove_stale_temporaries,
)
from cableid.io.robotfile import load_robot
from cableid.io.topics import load_topic_map
from tests.conftest import assert_clean_error, run_cli

REPO = Path(__file__).resolve().parents[1]
ROBOT = REPO / "data" / "robots" / "thesis4_initial.toml"
LOG = REPO / "data" / "logs" / "thesis4_excitation.mcap"
LONG_NAME = "n" * 300


def _dead_pid() -> int:
    """A process id that is not running now."""
    for pid in range(4_000_000, 3_000_000, -7919):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return pid
        except PermissionError:
            continue
    pytest.skip("no free pid found")


# -- inputs ------------------------------------------------------------------------------------
def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "robot.toml"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    with pytest.raises(InputFileNotFoundError, match=r"robot file is a FIFO \(named pipe\), "
                       "expected a regular file"):
        load_robot(fifo)
    with pytest.raises(InputFileNotFoundError, match="FIFO"), open_input(fifo, "log"):
        pass
    assert time.perf_counter() - t0 < 1.0  # no one writes to the FIFO: opening would block


def test_device_and_directory_are_refused(tmp_path):
    with pytest.raises(InputFileNotFoundError, match="robot file is a character device"):
        check_readable("/dev/null", "robot file")  # looked at, never opened for writing
    with pytest.raises(InputFileNotFoundError, match="topic map is a directory"):
        load_topic_map(tmp_path)


def test_path_and_name_limits(tmp_path):
    with pytest.raises(InputFileNotFoundError, match="file name longer than the system's limit"):
        check_readable(tmp_path / LONG_NAME, "log")
    deep = Path("/".join(["d" * 200] * 25))
    with pytest.raises(InputFileNotFoundError, match="path longer than the system's limit"):
        check_readable(deep, "log")
    with pytest.raises(InputFileNotFoundError, match="a parent of it is a file"):
        check_readable(ROBOT / "x.toml", "robot file")


def test_toml_limits(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 500 + "]" * 500 + "\n")
    with pytest.raises(RobotFileError, match="not a valid TOML robot file"):
        load_robot(deep)
    deep.write_text("x = " + "[" * 40 + "1" + "]" * 40 + "\n")  # parsed, but nested too deep
    with pytest.raises(TopicMapError, match="nested more than 32 deep"):
        load_topic_map(deep)
    big = tmp_path / "big.toml"
    big.write_text(f"mass = {'9' * 400}\n")
    with pytest.raises(RobotFileError, match="integer out of range at mass"):
        load_robot(big)
    big.write_text(f"mass = {2**63}\n")
    with pytest.raises(RobotFileError, match="integer out of range"):
        load_toml(big, "robot file", RobotFileError)
    big.write_text("# " + "x" * MAX_TOML_BYTES + "\n")
    with pytest.raises(InputTooLargeError, match="more than a robot file can be"):
        load_robot(big)


def test_robot_with_too_many_cables(tmp_path):
    text = ROBOT.read_text()
    head, _, _ = text.partition("[[cables]]")
    cable = "[[cables]]\nname=\"c{k}\"\n"
    f = tmp_path / "many.toml"
    f.write_text(head + "".join(cable.format(k=k) for k in range(20_000)))
    with pytest.raises(RobotFileError, match="20000 cables, more than a robot file may have "
                       r"\(256 at most\)"):
        load_robot(f)


# -- outputs -----------------------------------------------------------------------------------
def test_output_checks(tmp_path):
    with pytest.raises(OutputPathError, match="file name longer than the system's limit"):
        check_writable(tmp_path / LONG_NAME, "output")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        check_writable(tmp_path / "f" / "out.toml", "output")
    with pytest.raises(OutputPathError, match="expected a directory"):
        check_output_dir(tmp_path / "f", "report directory")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OutputPathError, match="FIFO"):
        check_writable(fifo, "output")  # os.replace would swap the FIFO for a file
    assert check_output_dir(tmp_path / "new" / "dir") == tmp_path / "new" / "dir"
    assert not (tmp_path / "new").exists()


def test_read_only_directory(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == ro else real(p, m))
    with pytest.raises(OutputPathError, match=f"directory {ro} is not writable"):
        check_writable(ro / "cal.toml", "output")


def test_temporary_named_with_pid_and_stale_one_removed(tmp_path):
    target = tmp_path / "cal.toml"
    stale = tmp_path / f".cal.toml.{_dead_pid()}.abc123.part"
    stale.write_text("half")
    alive = tmp_path / f".cal.toml.{os.getppid()}.xyz.part"  # a live process: kept
    alive.write_text("busy")
    with atomic_output(target) as tmp:
        assert f".{os.getpid()}." in tmp.name
        assert not stale.exists()
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert alive.exists()
    assert remove_stale_temporaries(target) == []


# -- the CLI, one subprocess per class ----------------------------------------------------------
def _no_leftovers(directory: Path) -> None:
    assert not [p for p in directory.rglob("*.part")], list(directory.rglob("*"))


@pytest.mark.parametrize("role", ["robot", "topics", "log"])
def test_cli_fifo_inputs(tmp_path, role):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    args = {"robot": ROBOT, "topics": None, "log": LOG}
    args[role] = fifo
    extra = ["--topics", str(fifo)] if role == "topics" else []
    out = tmp_path / "cal.toml"
    proc = run_cli("identify", args["log"], "--robot", args["robot"], "--output", out, *extra,
                   timeout=60)
    assert_clean_error(proc, "FIFO", str(fifo))
    assert proc.returncode == 2
    assert not out.exists()


@pytest.mark.parametrize("case", ["parent_file", "directory", "name_max", "report_file"])
def test_cli_identify_output_checked_before_work(tmp_path, case):
    (tmp_path / "f").write_text("x")
    out = {"parent_file": tmp_path / "f" / "cal.toml", "directory": tmp_path,
           "name_max": tmp_path / LONG_NAME, "report_file": tmp_path / "cal.toml"}[case]
    extra = ["--report", str(tmp_path / "f")] if case == "report_file" else []
    t0 = time.perf_counter()
    proc = run_cli("identify", LOG, "--robot", ROBOT, "--output", out, *extra, timeout=120)
    needle = {"parent_file": "is a file, not a directory", "directory": "is a directory",
              "name_max": "file name longer", "report_file": "expected a directory"}[case]
    assert_clean_error(proc, needle)
    assert proc.returncode == 2
    assert time.perf_counter() - t0 < 30  # found before the identification ran
    assert not (tmp_path / "cal.toml").exists()


def test_cli_other_commands_check_outputs_first(tmp_path):
    (tmp_path / "f").write_text("x")
    bad = tmp_path / "f" / "out"
    for args, needle in (
        (["simulate", "--plant", ROBOT, "--robot", ROBOT, "--controller", "pid", "--output",
          bad / "run.mcap"], "is a file, not a directory"),
        (["batch", REPO / "pipelines" / "default.toml", "--out", tmp_path / "f"],
         "expected a directory"),
        (["plan", ROBOT, "--output", tmp_path], "is a directory"),
    ):
        proc = run_cli(*args, timeout=120)
        assert_clean_error(proc, needle)
        assert proc.returncode == 2
    _no_leftovers(tmp_path)


def _csv(path: Path, rows: int) -> None:
    names = [f"c{k}" for k in range(4)]
    lines = ["time," + ",".join(f"{n}.length" for n in names)]
    lines += [f"{0.001 * k:.3f}," + ",".join(f"{1.0 + 1e-4 * (k % 97) + j:.6f}"
                                            for j in range(4)) for k in range(rows)]
    path.write_text("\n".join(lines) + "\n")


def _limit_fsize(limit: int):
    def pre() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return pre


def test_cli_file_size_limit_is_a_clean_line_and_nothing_is_left(tmp_path):
    csv = tmp_path / "s.csv"
    _csv(csv, 20_000)
    out = tmp_path / "out" / "log.mcap"
    stale = out.parent / f".log.mcap.{_dead_pid()}.zz.part"
    out.parent.mkdir()
    stale.write_text("left by a killed run")
    env = {k: v for k, v in os.environ.items() if k != "CABLEID_DEBUG"}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    proc = subprocess.run([sys.executable, "-m", "cableid", "log", "import", str(csv),
                           "--output", str(out)], capture_output=True, text=True, cwd=REPO,
                          env=env, timeout=120, preexec_fn=_limit_fsize(64 * 1024))
    assert_clean_error(proc, "File too large", str(out))
    assert proc.returncode == 2
    assert not out.exists()
    assert not stale.exists()
    _no_leftovers(tmp_path)
    proc = run_cli("log", "import", csv, "--output", out, timeout=120)  # no limit: written
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 64 * 1024
