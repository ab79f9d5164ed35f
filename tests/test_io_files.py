"""Output-path checks, atomic output's errors, and the io package's lazy face."""

from __future__ import annotations

import errno
import os
import subprocess
import sys

import pytest

import cableid.io
from cableid.errors import CableidError, LogError, OutputPathError
from cableid.io.files import atomic_output, check_writable


# -- check_writable ---------------------------------------------------------------------------
def test_writable_paths_pass(tmp_path):
    assert check_writable(tmp_path / "cal.toml") == tmp_path / "cal.toml"
    (tmp_path / "old.toml").write_text("x")
    assert check_writable(tmp_path / "old.toml", "output") == tmp_path / "old.toml"
    # missing parents are fine: atomic_output creates them
    assert check_writable(tmp_path / "a" / "b" / "cal.toml").parent == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()  # a check writes nothing


def test_output_is_a_directory(tmp_path):
    with pytest.raises(OutputPathError, match=f"output is a directory, expected a file path: "
                       f"{tmp_path}"):
        check_writable(tmp_path, "output")


@pytest.mark.parametrize("depth", [1, 3])
def test_a_parent_is_a_file(tmp_path, depth):
    (tmp_path / "cal.toml").write_text("x")
    target = tmp_path / "cal.toml" / "/".join(["d"] * (depth - 1)) / "new.toml"
    with pytest.raises(OutputPathError, match=f"cannot write report {target}: "
                       f"{tmp_path / 'cal.toml'} is a file, not a directory"):
        check_writable(target, "report")


def test_directory_not_writable(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(locked)
                        else real_access(p, mode))
    with pytest.raises(OutputPathError, match=f"directory {locked} is not writable"):
        check_writable(locked / "sub" / "out.mcap", "log")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions that bind (not root)")
def test_directory_not_writable_for_real(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(OutputPathError, match="not writable"):
            check_writable(locked / "out.toml")
    finally:
        locked.chmod(0o700)


def test_output_path_error_is_an_os_error():
    assert issubclass(OutputPathError, CableidError) and issubclass(OutputPathError, OSError)


# -- atomic_output ------------------------------------------------------------------------------
def test_atomic_output_onto_a_directory(tmp_path):
    (tmp_path / "out").mkdir()
    with pytest.raises(OutputPathError, match="robot file is a directory"), \
            atomic_output(tmp_path / "out", "robot file") as tmp:
        tmp.write_text("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_atomic_output_below_a_file(tmp_path):
    (tmp_path / "f").write_text("keep")
    with pytest.raises(OutputPathError, match=f"cannot write output file {tmp_path}/f/x.toml: "
                       f"{tmp_path}/f is a file, not a directory"), \
            atomic_output(tmp_path / "f" / "x.toml"):
        pass
    assert (tmp_path / "f").read_text() == "keep"


def test_atomic_output_disk_full(tmp_path):
    target = tmp_path / "run.mcap"
    target.write_text("old")
    with pytest.raises(OutputPathError, match=f"cannot write log {target}: "
                       "No space left on device") as info, atomic_output(target, "log"):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert isinstance(info.value.__cause__, OSError)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]


def test_atomic_output_lets_cableid_errors_pass(tmp_path):
    with pytest.raises(LogError, match="bad input"), atomic_output(tmp_path / "x"):
        raise LogError("bad input")
    with pytest.raises(KeyboardInterrupt), atomic_output(tmp_path / "x"):
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


# -- the lazy face ------------------------------------------------------------------------------
@pytest.mark.parametrize("module", ["cableid.io.robotfile", "cableid.io.files", "cableid.io"])
def test_light_modules_do_not_load_the_mcap_stack(module):
    code = (f"import {module}, sys; heavy = [m for m in ('mcap', 'pandas', 'orjson', "
            "'zstandard', 'cableid.io.reader', 'cableid.io.writer') if m in sys.modules]; "
            "assert not heavy, heavy")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_every_exported_name_resolves():
    assert sorted(cableid.io.__all__) == sorted(cableid.io._HOME)
    for name in cableid.io.__all__:
        value = getattr(cableid.io, name)
        assert getattr(value, "__module__", cableid.io._HOME[name]).endswith(
            cableid.io._HOME[name]) or name == "STREAMS", name
    assert set(cableid.io.__all__) <= set(dir(cableid.io))
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        cableid.io.nope  # noqa: B018
