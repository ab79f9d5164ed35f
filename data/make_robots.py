"""Write the robot files shipped in ``data/robots/`` (run: ``python data/make_robots.py``).

- ``thesis3_actual.toml`` / ``thesis3_initial.toml``: the thesis' fully constrained planar
  3-cable robot (Tables 3.2 / 4.1), 50 kg, zero gravity (horizontal plane), 200-2000 N.
- ``thesis4_actual.toml`` / ``thesis4_initial.toml``: the redundant planar 4-cable robot
  (Tables 3.3 / 4.3), 50 kg, zero gravity, 50-2000 N.
- ``lab4_vertical_actual.toml`` / ``lab4_vertical_nominal.toml``: a planar 4-cable robot in a
  vertical 4 m x 3 m frame, 5 kg, gravity [0, -9.81], 5-300 N, stribeck friction on every
  winch; the nominal file has anchors off by a few mm to cm, non-zero length offsets guessed as
  zero, and friction guesses.
- ``spatial8_actual.toml`` / ``spatial8_nominal.toml``: a spatial 8-cable point-mass robot in a
  4 m x 4 m x 3 m frame, 10 kg, gravity [0, 0, -9.81], 10-500 N.

The script is deterministic (fixed perturbations, no randomness), so rerunning it reproduces
the committed files byte for byte.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from cableid.io.robotfile import save_robot
from cableid.model.robot import Cable, Robot, StribeckFriction

HERE = Path(__file__).resolve().parent
OUT = HERE / "robots"

THESIS3_ACTUAL = [[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]]
THESIS3_INITIAL = [[-14.25, -13.75], [16.5, -12.75], [0.75, 14.25]]
THESIS4_ACTUAL = [[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]]
THESIS4_INITIAL = [[-15.25, -13.25], [16.5, -13.75], [12.5, 14.25], [-13.5, 15.75]]

LAB4_NAMES = ("winch_bl", "winch_br", "winch_tr", "winch_tl")
"""Lab robot cables: bottom-left, bottom-right, top-right, top-left (the file's order)."""
LAB4_ACTUAL = [[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]]
LAB4_ERROR = [[0.012, -0.008], [-0.015, 0.006], [0.021, 0.018], [-0.009, -0.024]]
LAB4_OFFSETS = [0.153, -0.087, 0.211, 0.046]
"""True encoder length offsets [m] of the lab robot (the nominal file guesses 0)."""

SPATIAL8_NAMES = tuple(
    f"winch_{level}{corner}" for level in ("lo", "hi") for corner in ("_fl", "_fr", "_br", "_bl")
)
_CORNERS = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]]
SPATIAL8_ACTUAL = [[x, y, z] for z in (0.0, 3.0) for x, y in _CORNERS]
SPATIAL8_ERROR = [
    [0.010, -0.006, 0.004], [-0.012, 0.008, -0.005], [0.007, 0.011, 0.009],
    [-0.009, -0.010, 0.006], [0.015, 0.004, -0.012], [-0.006, -0.014, 0.010],
    [0.011, -0.009, -0.008], [-0.013, 0.012, 0.007],
]
SPATIAL8_OFFSETS = [0.12, -0.05, 0.08, 0.02, -0.11, 0.06, 0.09, -0.03]


def _robot(name, anchors, names, *, mass, gravity, tmin, tmax, offsets=None, friction=None,
           extra=None) -> Robot:
    anchors = np.asarray(anchors, dtype=float)
    n = anchors.shape[0]
    offsets = [0.0] * n if offsets is None else offsets
    cables = tuple(
        Cable(
            name=names[i], anchor=anchors[i], length_offset=float(offsets[i]),
            tension_min=tmin, tension_max=tmax,
            friction=None if friction is None else friction[i],
        )
        for i in range(n)
    )
    return Robot(name=name, dimension=anchors.shape[1], mass=mass, gravity=gravity,
                 cables=cables, extra=extra or {})


def lab_friction(scale: float = 1.0, n: int = 4) -> list[StribeckFriction]:
    """Winch friction of the lab robot (``scale`` 1: the truth, per cable slightly different)."""
    out = []
    for i in range(n):
        k = scale * (1.0 + 0.05 * (i - 1.5))
        out.append(StribeckFriction(
            static_neg=round(-3.0 * k, 6), coulomb_neg=round(-5.0 * k, 6),
            static_pos=round(3.0 * k, 6), coulomb_pos=round(5.0 * k, 6),
            viscous=round(20.0 * k, 6), stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
            deadband=0.002,
        ))
    return out


def robots() -> dict[str, Robot]:
    """All shipped robots by file name."""
    c3 = tuple(f"c{i + 1}" for i in range(3))
    c4 = tuple(f"c{i + 1}" for i in range(4))
    thesis = dict(mass=50.0, gravity=[0.0, 0.0], tmax=2000.0)
    note3 = {"source": "Table 3.2 / 4.1 of the thesis (alpha = 0.1 in eq. 3.5)"}
    note4 = {"source": "Table 3.3 / 4.3 of the thesis (alpha1 = alpha2 = 0.006 in eq. 3.9)"}
    lab = dict(mass=5.0, gravity=[0.0, -9.81], tmin=5.0, tmax=300.0)
    sp = dict(mass=10.0, gravity=[0.0, 0.0, -9.81], tmin=10.0, tmax=500.0)
    lab_nominal_anchors = np.round(np.asarray(LAB4_ACTUAL) + np.asarray(LAB4_ERROR), 9)
    sp_nominal_anchors = np.round(np.asarray(SPATIAL8_ACTUAL) + np.asarray(SPATIAL8_ERROR), 9)
    return {
        "thesis3_actual.toml": _robot("thesis-3cable", THESIS3_ACTUAL, c3, tmin=200.0,
                                      extra=note3, **thesis),
        "thesis3_initial.toml": _robot("thesis-3cable-initial", THESIS3_INITIAL, c3,
                                       tmin=200.0, extra=note3, **thesis),
        "thesis4_actual.toml": _robot("thesis-4cable", THESIS4_ACTUAL, c4, tmin=50.0,
                                      extra=note4, **thesis),
        "thesis4_initial.toml": _robot("thesis-4cable-initial", THESIS4_INITIAL, c4,
                                       tmin=50.0, extra=note4, **thesis),
        "lab4_vertical_actual.toml": _robot(
            "lab-4cable-vertical", LAB4_ACTUAL, LAB4_NAMES, offsets=LAB4_OFFSETS,
            friction=lab_friction(1.0), **lab),
        "lab4_vertical_nominal.toml": _robot(
            "lab-4cable-vertical-nominal", lab_nominal_anchors, LAB4_NAMES,
            friction=lab_friction(0.6), **lab),
        "spatial8_actual.toml": _robot(
            "spatial-8cable", SPATIAL8_ACTUAL, SPATIAL8_NAMES, offsets=SPATIAL8_OFFSETS, **sp),
        "spatial8_nominal.toml": _robot(
            "spatial-8cable-nominal", sp_nominal_anchors, SPATIAL8_NAMES, **sp),
    }


def main(out: Path = OUT) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for name, robot in robots().items():
        save_robot(robot, out / name)
        print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
