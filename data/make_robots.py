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
- ``spatial8_rigid_actual.toml`` / ``spatial8_rigid_nominal.toml``: a crossed, IPAnema-like
  spatial 8-cable rigid platform, 10 kg, in a 4 m x 3 m x 3 m frame centred at the origin,
  attachments on the corners of a 0.4 m x 0.4 m x 0.3 m platform; the upper cables run to the
  platform's lower face crossed in x, the lower ones to its upper face; 10-500 N. The nominal
  anchors are 3-5 cm off, the attachments 5 mm, the offsets guessed as zero.
- ``planar4_rigid_actual.toml`` / ``planar4_rigid_nominal.toml``: a planar 4-cable rigid
  platform (0.3 m x 0.2 m, 3 kg) in a vertical 3 m x 2 m frame, gravity [0, -9.81], the upper and
  the lower pair of cables crossed; 5-200 N; nominal anchors 1.8-2.8 cm off, attachments 5 mm.
- ``hangprinter4_actual.toml`` / ``hangprinter4_nominal.toml``: a Hangprinter-like spatial
  point-mass robot: three low anchors A, B, C on a ~3 m triangle, D 2.45 m above the origin (the
  home position, where the encoders are zeroed), 1.2 kg, spools with line buildup, 2:1 (A, B,
  C) and 4:1 (D) pulley blocks, 12.75:1 gearing, 8192-count encoders; the nominal file has
  anchors 3.4-4.4 cm off (anchor C 75.5 mm below home, known exactly), priors for what is
  tape-measured, and the spools' radius and buildup to identify.
- ``spatial4_pulleys_elastic_actual.toml`` / ``..._nominal.toml``: a suspended spatial
  point-mass robot with four masts on a 12 m x 10 m site, 7 m high, pulleys of radius 25-50 mm
  at the mast tops (the cable runs up the mast into the pulley), elastic cables with
  EA = 100 kN, 50 kg, 20-3000 N, starting 2 m above the ground; the nominal file gives two of
  the four pulley axes (the others are to be identified) and guesses EA = 80 kN.

The script is deterministic (fixed perturbations, no randomness), so rerunning it reproduces
the committed files byte for byte.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from cableid.io.robotfile import save_robot
from cableid.model.robot import (
    Cable,
    CablePrior,
    Pulley,
    Robot,
    Spool,
    StartPose,
    StribeckFriction,
)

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


# -- rigid spatial 8-cable (IPAnema-like, crossed) ---------------------------------------------
RIGID8_NAMES = tuple(
    f"winch_{level}{corner}" for level in ("lo", "hi") for corner in ("_fl", "_fr", "_br", "_bl")
)
_SIGNS8 = [(sx, sy, sz) for sz in (-1, 1) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
RIGID8_ANCHORS = [[2.0 * sx, 1.5 * sy, 1.5 * sz] for sx, sy, sz in _SIGNS8]
RIGID8_ATTACHMENTS = [
    # lower anchors -> the platform's upper face (same corner); upper anchors -> its lower face,
    # crossed in x
    [0.2 * sx, 0.2 * sy, 0.15] if sz < 0 else [-0.2 * sx, 0.2 * sy, -0.15]
    for sx, sy, sz in _SIGNS8
]
RIGID8_ANCHOR_ERROR = [
    [0.021, -0.018, 0.024], [-0.026, 0.017, -0.019], [0.019, 0.028, 0.015],
    [-0.023, -0.020, 0.027], [0.031, 0.012, -0.022], [-0.018, -0.030, 0.016],
    [0.024, -0.021, -0.025], [-0.027, 0.022, 0.019],
]
"""Nominal minus actual anchors [m] (norms 3.6-4.1 cm)."""
RIGID8_ATTACHMENT_ERROR = [
    [0.003, -0.003, 0.002], [-0.003, 0.002, -0.003], [0.002, 0.003, 0.003],
    [-0.003, -0.003, -0.002], [0.003, 0.002, -0.003], [-0.002, -0.003, 0.003],
    [0.003, -0.003, -0.002], [-0.003, 0.003, 0.002],
]
"""Nominal minus actual attachments [m] (norms 4.7 mm)."""
RIGID8_OFFSETS = [0.11, -0.07, 0.05, 0.13, -0.04, 0.09, -0.12, 0.06]
RIGID8_INERTIA = [[0.21, 0.0, 0.0], [0.0, 0.21, 0.0], [0.0, 0.0, 0.27]]
"""Inertia [kg m^2] of a 10 kg box 0.4 m x 0.4 m x 0.3 m about its centre."""

# -- rigid planar 4-cable -----------------------------------------------------------------------
PLANAR4_NAMES = LAB4_NAMES
_SIGNS4 = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
PLANAR4_ANCHORS = [[1.5 * sx, 1.0 * sy] for sx, sy in _SIGNS4]
PLANAR4_ATTACHMENTS = [[-0.15 * sx, 0.1 * sy] for sx, sy in _SIGNS4]
"""Each cable runs to the platform corner on the other side: the pairs cross."""
PLANAR4_ANCHOR_ERROR = [[0.014, -0.011], [-0.021, 0.009], [0.017, 0.022], [-0.012, -0.019]]
PLANAR4_ATTACHMENT_ERROR = [[0.004, -0.003], [-0.003, 0.004], [0.003, 0.004], [-0.004, -0.003]]
PLANAR4_OFFSETS = [0.084, -0.046, 0.122, 0.031]
PLANAR4_INERTIA = 0.0325
"""3 kg * (0.3^2 + 0.2^2) / 12 [kg m^2]."""

# -- Hangprinter-like (point mass, spools) -------------------------------------------------------
HANG_NAMES = ("A", "B", "C", "D")
HANG_ANCHORS = [[0.0, -1.712, -0.118], [1.493, 0.861, -0.127], [-1.487, 0.874, -0.0755],
                [0.0, 0.0, 2.453]]
HANG_ANCHOR_ERROR = [[0.0, 0.027, 0.021], [-0.031, 0.024, -0.018], [0.035, -0.026, 0.0],
                     [0.0, 0.0, 0.042]]
"""Nominal minus actual anchors [m]; zero where the nominal is exact (prior std 0)."""
HANG_PRIOR_ANCHOR = [[0.0, 0.05, 0.03], [0.05, 0.05, 0.03], [0.05, 0.05, 0.0],
                     [0.0, 0.0, 0.05]]
"""Prior stds [m]: A on the y axis (x = 0 by definition), D plumb above home, C's height
measured exactly (75.5 mm below home); the rest tape-measured to a few cm."""
HANG_RADII = [0.0651, 0.0648, 0.0653, 0.0650]
HANG_BUILDUP = [8.3e-6, 7.8e-6, 8.1e-6, 15.9e-6]
"""[m]: ~0.5 mm line on a ~10 mm wide spool; D winds two lines on one spool."""
HANG_LINE_COUNT = [2, 2, 2, 4]
HANG_DIRECTION = [1, 1, -1, -1]


def _hang_spool(i: int, *, nominal: bool) -> Spool:
    return Spool(
        radius=0.065 if nominal else HANG_RADII[i],
        buildup=(16e-6 if i == 3 else 8e-6) if nominal else HANG_BUILDUP[i],
        line_count=HANG_LINE_COUNT[i], encoder="counts", counts_per_rev=8192, gear_ratio=12.75,
        direction=HANG_DIRECTION[i], identify=("radius", "buildup") if nominal else (),
    )


# -- pulleys and elastic cables (point mass, 10 m scale) -----------------------------------------
MAST_NAMES = ("mast_sw", "mast_se", "mast_ne", "mast_nw")
MAST_ANCHORS = [[-6.0, -5.0, 7.0], [6.0, -5.0, 7.0], [6.0, 5.0, 7.0], [-6.0, 5.0, 7.0]]
MAST_ANCHOR_ERROR = [[0.018, -0.024, 0.011], [-0.022, 0.016, -0.019], [0.025, 0.021, 0.014],
                     [-0.017, -0.023, -0.016]]
MAST_RADII = [0.025, 0.035, 0.04, 0.05]
MAST_AXES = [[0.02, -0.015, 0.999687], [-0.01, 0.025, 0.999637], [0.0, 0.0, 1.0],
             [0.015, 0.01, 0.999837]]
"""Swivel axes (the cable runs up the mast into the pulley), a little off vertical."""
MAST_OFFSETS = [0.35, -0.21, 0.48, 0.12]
MAST_EA = 100e3
"""Axial stiffness [N] of the cables (e.g. a 6 mm Dyneema line)."""


def robots_beyond_contract() -> dict[str, Robot]:
    """The rigid, Hangprinter-like and pulley/elastic robots by file name."""
    rig = dict(mass=10.0, gravity=[0.0, 0.0, -9.81])
    rigid8 = {}
    for label, nominal in (("actual", False), ("nominal", True)):
        anchors = np.asarray(RIGID8_ANCHORS) + (np.asarray(RIGID8_ANCHOR_ERROR) if nominal
                                                else 0.0)
        att = np.asarray(RIGID8_ATTACHMENTS) + (np.asarray(RIGID8_ATTACHMENT_ERROR) if nominal
                                                else 0.0)
        cables = tuple(
            Cable(name=RIGID8_NAMES[i], anchor=np.round(anchors[i], 9),
                  attachment=np.round(att[i], 9),
                  length_offset=0.0 if nominal else RIGID8_OFFSETS[i],
                  tension_min=10.0, tension_max=500.0)
            for i in range(8)
        )
        rigid8[label] = Robot(
            name="spatial-8cable-rigid" + ("-nominal" if nominal else ""), dimension=3,
            cables=cables, platform="rigid", inertia=np.asarray(RIGID8_INERTIA), **rig)
    planar = {}
    for label, nominal in (("actual", False), ("nominal", True)):
        anchors = np.asarray(PLANAR4_ANCHORS) + (np.asarray(PLANAR4_ANCHOR_ERROR) if nominal
                                                 else 0.0)
        att = np.asarray(PLANAR4_ATTACHMENTS) + (np.asarray(PLANAR4_ATTACHMENT_ERROR)
                                                 if nominal else 0.0)
        cables = tuple(
            Cable(name=PLANAR4_NAMES[i], anchor=np.round(anchors[i], 9),
                  attachment=np.round(att[i], 9),
                  length_offset=0.0 if nominal else PLANAR4_OFFSETS[i],
                  tension_min=5.0, tension_max=200.0)
            for i in range(4)
        )
        planar[label] = Robot(
            name="planar-4cable-rigid" + ("-nominal" if nominal else ""), dimension=2,
            mass=3.0, gravity=[0.0, -9.81], cables=cables, platform="rigid",
            inertia=PLANAR4_INERTIA)
    hang = {}
    for label, nominal in (("actual", False), ("nominal", True)):
        anchors = np.round(np.asarray(HANG_ANCHORS)
                           + (np.asarray(HANG_ANCHOR_ERROR) if nominal else 0.0), 9)
        cables = tuple(
            Cable(name=HANG_NAMES[i], anchor=anchors[i],
                  # encoders zeroed at home (the origin): offset = the length there
                  length_offset=round(float(np.linalg.norm(anchors[i])), 6),
                  tension_min=1.0, tension_max=60.0, spool=_hang_spool(i, nominal=nominal),
                  prior=CablePrior(anchor=np.asarray(HANG_PRIOR_ANCHOR[i]), length_offset=0.01,
                                   spool_radius=0.0005, spool_buildup=4e-6) if nominal
                  else None)
            for i in range(4)
        )
        hang[label] = Robot(
            name="hangprinter-4cable" + ("-nominal" if nominal else ""), dimension=3, mass=1.2,
            gravity=[0.0, 0.0, -9.81], cables=cables,
            extra={"source": "Hangprinter-like: anchors A, B, C low, D above home; HP4's 2:1 / "
                             "4:1 line blocks and 255/20 gearing"})
    mast = {}
    for label, nominal in (("actual", False), ("nominal", True)):
        anchors = np.round(np.asarray(MAST_ANCHORS)
                           + (np.asarray(MAST_ANCHOR_ERROR) if nominal else 0.0), 9)
        cables = []
        for i in range(4):
            if nominal:
                pulley = Pulley(radius=MAST_RADII[i],
                                axis=np.array([0.0, 0.0, 1.0]) if i < 2 else None)
            else:
                pulley = Pulley(radius=MAST_RADII[i], axis=np.asarray(MAST_AXES[i]))
            cables.append(Cable(
                name=MAST_NAMES[i], anchor=anchors[i],
                length_offset=0.0 if nominal else MAST_OFFSETS[i],
                tension_min=20.0, tension_max=3000.0, pulley=pulley,
                axial_stiffness=80e3 if nominal else MAST_EA,
                prior=CablePrior(axial_stiffness=40e3) if nominal else None))
        mast[label] = Robot(
            name="spatial-4cable-pulleys-elastic" + ("-nominal" if nominal else ""),
            dimension=3, mass=50.0, gravity=[0.0, 0.0, -9.81], cables=tuple(cables),
            start=StartPose(position=np.array([0.0, 0.0, 2.0])))
    out: dict[str, Robot] = {}
    for stem, pair in (("spatial8_rigid", rigid8), ("planar4_rigid", planar),
                       ("hangprinter4", hang), ("spatial4_pulleys_elastic", mast)):
        for label, robot in pair.items():
            out[f"{stem}_{label}.toml"] = robot
    return out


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
        **robots_beyond_contract(),
    }


def main(out: Path = OUT) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for name, robot in robots().items():
        save_robot(robot, out / name)
        print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
