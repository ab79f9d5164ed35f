"""The face ``import cableid as ci``: the README's example, run as written, writes nothing."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cableid as ci

REPO = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def _tree() -> dict[str, float]:
    return {str(p): p.stat().st_mtime for p in REPO.rglob("*")
            if ".venv" not in p.parts and ".git" not in p.parts and "__pycache__" not in p.parts
            and ".hypothesis" not in p.parts and ".pytest_cache" not in p.parts and p.is_file()}


def test_readme_example_runs_as_written_and_writes_nothing(monkeypatch, capsys) -> None:
    monkeypatch.chdir(REPO)
    before = _tree()
    ns: dict[str, object] = {}
    exec(compile(_readme_example(), "README.md", "exec"), ns)  # noqa: S102 - our own README
    assert _tree() == before
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    # what it computed: the anchors of the thesis 3-cable robot (Table 4.1), within their std
    truth = ci.load_robot("data/robots/thesis3_actual.toml")
    r = ns["r"]
    err = np.abs(r.robot.anchors - truth.anchors)
    std = np.stack([c.anchor_std for c in r.robot.cables])
    assert np.all(err < 4 * std + 1e-9)
    assert float(r.std.max()) < 1e-3
    table = ns["table"]
    assert {"nominal", "estimate", "std"} <= set(table.columns)
    assert table.loc["c1.anchor_x", "estimate"] == pytest.approx(-15.0, abs=1e-3)
    frame = ns["frame"]
    assert ("pose", "x") in frame.columns and frame.index.name == "t"
    sim = ns["sim"]
    assert sim.summary["max_error_first_5s"] == pytest.approx(np.hypot(6.0, 10.0), rel=1e-6)
    df = sim.to_pandas()
    assert df.shape[0] == 2001 and "error.x" in df.columns


def test_every_exported_name_resolves() -> None:
    for name in ci.__all__:
        assert getattr(ci, name) is not None
    with pytest.raises(AttributeError):
        ci.no_such_name  # noqa: B018


def test_import_is_cheap() -> None:
    """``import cableid`` loads no numerical stack (the CLI checks inputs before it loads)."""
    code = ("import sys, cableid; heavy = [m for m in ('numpy', 'scipy', 'numba', 'pandas', "
            "'mcap', 'matplotlib') if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.stdout.strip() == ""
