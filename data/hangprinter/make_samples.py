"""Write the Hangprinter samples used by benchmarks/bench_selfcal.py (``real`` section).

Source: the public repository tobbelobb/auto-calibration-simulation-for-hangprinter, file
``simulation.py`` (commit 00be07873bfb2a7724c2bbc21d513bc62c4fdc79): the ODrive motor
positions [degrees] of the data collection marked "Tried taking measurements only on the bed"
and the eight samples before it (the rows left active there; the later "very slack lines,
resetting encoder ref often" rows, which the author notes did not work, are not used), and the
"rough approximations from manual measuring" of the anchors [mm]. Encoders were zeroed with
the platform at home (the origin), so a row of zeros is a sample at home.

Writes ``hp4_odrive_degrees_xyz.csv`` (the same rows with the platform position the file gives
for every one, below) and ``hp4_odrive_degrees.csv`` (``cableid log import`` layout: ``time, A.deg ... D.deg,
x, y, z`` with the position given only for the home row, the origin)
and ``hp4_nominal.toml`` (the hand-measured anchors, offsets = distance from home, HP4 spools:
75 mm, 12.75:1 gearing, 2:1 / 4:1 line blocks, buildup factor 0.05 mm per line; the spool radii
identified, with a 1 mm prior (otherwise the scale is barely determined); A.x = 0 and
D.x = D.y = 0 known, the author's frame).
"""

from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).resolve().parent

MOTOR_DEGREES = [
    [9568.20, -1954.78, -6728.08, 1.80], [9679.44, -9815.10, 2424.67, 1.39],
    [1610.73, 2192.66, 5428.78, -22385.79], [8571.15, 2945.31, -2174.37, -22384.61],
    [8610.92, 8887.24, -3690.93, -25555.04], [8612.37, -5273.09, 3779.56, -16405.40],
    [6864.52, -4144.30, -358.82, -8330.11], [1465.66, 2095.35, -3899.67, 385.29],
    # measurements only on the bed
    [0.00, -0.08, -0.12, 0.00], [1073.93, 711.24, -2111.09, 197.72],
    [3200.32, -1156.25, -2440.45, 292.29], [3729.87, -3860.43, 240.16, 360.79],
    [-6423.30, 3696.84, 4938.21, 1026.52], [-5569.06, 10006.12, -1711.93, 2337.86],
    [973.44, 5270.84, -5980.70, 1178.80], [5663.11, 2834.60, -8541.25, 1846.55],
    [10299.34, 842.02, -10208.01, 3417.89], [9501.16, -4269.03, -4620.67, 2131.01],
    [9583.11, -7789.53, -608.77, 2156.84], [9992.16, -10926.45, 3247.88, 2801.00],
    [1739.14, -5099.11, 5228.41, 815.94], [-6191.53, 5181.06, 2649.17, 924.97],
    [3542.39, 4499.68, 4533.41, -28439.68],
]

HOME = 8
"""Row of MOTOR_DEGREES taken at home (all motors at their zero)."""

XYZ_MM = [
    [-204.986, 481.404, 61.3799], [286.227, 478.716, 63.8561], [120.141, -71.862, 587.729],
    [-217.577, 293.977, 626.494], [-479.619, 188.839, 756.471], [233.685, 351.62, 469.438],
    [67.3321, 325.857, 239.275], [-198.748, 63.0038, 0.0],
    # on the bed (z set to 0 in the repository)
    [0.315936, -0.23533, 0.0], [-97.4069, 52.5763, 0.0], [-61.9536, 165.719, 0.0],
    [99.6092, 192.1, 0.0], [88.8442, -340.808, 0.0], [-381.458, -352.703, 0.0],
    [-362.571, 8.45596, 0.0], [-375.109, 256.785, 0.0], [-381.863, 500.241, 0.0],
    [-79.1355, 492.18, 0.0], [134.763, 494.109, 0.0], [337.757, 492.722, 0.0],
    [326.147, 60.5438, 0.0], [-48.7167, -326.732, 0.0], [-1.86399, -34.6713, 744.696],
]
"""The platform positions [mm] the same file pairs with these rows (its ``xyz_of_samp``, the
rows left active, in order): the author's solver takes them as known. Where they come from is
not said there (the trailing comments give the z each bed row had before it was set to 0,
which suggests positions estimated earlier, or measured with hp-mark); they are not
independent of the solver's own output, so the benchmark uses them as a second, "positions
given" variant only."""

HAND_MEASURED_MM = [
    [0.0, -1620.0, -150.0],
    [1800.0 * math.cos(math.pi / 4), 1800.0 * math.sin(math.pi / 4), -150.0],
    [-1620.0 * math.cos(math.pi / 6), 1620.0 * math.sin(math.pi / 6), -150.0],
    [0.0, 0.0, 2350.0],
]


def robot_toml() -> str:
    out = ['name = "hangprinter-hp4-hand-measured"', "dimension = 3", "mass = 1.0",
           "gravity = [0.0, 0.0, -9.81]",
           'source = "tobbelobb/auto-calibration-simulation-for-hangprinter simulation.py"', ""]
    known = {"A": [0.0, math.inf, math.inf], "D": [0.0, 0.0, math.inf]}
    for name, a, lines in zip("ABCD", HAND_MEASURED_MM, (2, 2, 2, 4), strict=True):
        am = [v / 1000.0 for v in a]
        out += ["[[cables]]", f'name = "{name}"', f"anchor = {am}",
                f"length_offset = {math.sqrt(sum(v * v for v in am)):.6f}",
                "tension_min = 1.0", "tension_max = 60.0", "", "[cables.spool]",
                "radius = 0.075", f"buildup = {0.05 * 1 / 1000.0}", f"line_count = {lines}",
                'encoder = "rad"', "gear_ratio = 12.75", "direction = 1",
                'identify = ["radius"]', ""]
        out += ["[cables.prior]", "spool_radius = 0.001"]
        if name in known:
            std = ", ".join("inf" if math.isinf(v) else "0.0" for v in known[name])
            out += [f"anchor = [{std}]"]
        out += [""]
    return "\n".join(out)


def main() -> None:
    # the home sample (encoders zeroed there) is the one known pose: the origin
    rows = ["time,A.deg,B.deg,C.deg,D.deg,x,y,z"]
    rows += [f"{k},{','.join(f'{v:.2f}' for v in r)}," + ("0,0,0" if k == HOME else ",,")
             for k, r in enumerate(MOTOR_DEGREES)]
    (HERE / "hp4_odrive_degrees.csv").write_text("\n".join(rows) + "\n")
    (HERE / "hp4_nominal.toml").write_text(robot_toml())
    # the same rows with every position the repository gives (the author's usage)
    rows = ["time,A.deg,B.deg,C.deg,D.deg,x,y,z"]
    rows += [f"{k},{','.join(f'{v:.2f}' for v in r)},"
             + ",".join(f"{v / 1000.0:.7f}" for v in xyz)
             for k, (r, xyz) in enumerate(zip(MOTOR_DEGREES, XYZ_MM, strict=True))]
    (HERE / "hp4_odrive_degrees_xyz.csv").write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
