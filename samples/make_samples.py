"""Regenerate the bundled sample programs: ``python samples/make_samples.py``.

The programs are written in the built-in machine's program frame (``workpiece`` of kr500-rail:
x along the rail, tool axis pointing down is A 90 B 0 C 180). Numbers are rounded to the G-code
precision CAM posts use (3 decimals for mm and deg).
"""

from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _f(v: float) -> str:
    text = f"{v:.3f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def wing_edge() -> str:
    """Trailing-edge trim of a 6 m wing: position and tool orientation change along the edge."""
    out = ["%", "(redundpost sample: wing trailing-edge trim, 6 m along the rail)",
           "(program frame: workpiece of kr500-rail, x along the edge, tool axis down at A90 B0 C180)",
           "N10 G90 G21 G17 G94", "N20 T1 M6 (router D10)", "N30 S18000 M3",
           "N40 G0 X-40. Y0. Z80. A90. B0. C180.", "N50 G1 Z0. F1000."]
    n = 60
    step = 25.0
    for i in range(0, int(6000 / step) + 1):
        x = i * step
        u = x / 6000.0
        y = 35.0 * math.sin(3.0 * math.pi * u)
        z = 20.0 * u * u
        a = 90.0 + 6.0 * math.sin(math.pi * u)
        b = 8.0 * math.sin(2.0 * math.pi * u)
        c = 180.0 - 4.0 * math.sin(4.0 * math.pi * u)
        words = f"X{_f(x)} Y{_f(y)} Z{_f(z)} A{_f(a)} B{_f(b)} C{_f(c)}"
        out.append(f"N{n} G1 {words}" + (" F4000." if i == 0 else ""))
        n += 10
    out += [f"N{n} G1 Z80. F2000.", f"N{n + 10} M5", f"N{n + 20} M30", "%"]
    return "\n".join(out) + "\n"


def ring_chamfer(turns: float = 1.0) -> str:
    """Chamfer around a round hole, 300 mm across, with the tool tilted 30 deg towards its centre:
    a five-axis program (X Y Z and the tool vector A3= B3= C3=, tip to spindle, Sinumerik style),
    2 deg chords. Its tool axis turns once about the vertical per turn; the 6-axis form of the same
    path with the spin a table-type CAM post implies (the tool frame turning with the azimuth,
    ``ring_chamfer_abc``) drives A6 into its limit, the spin-free run does not (README)."""
    out = ["%", "(redundpost sample: chamfer around a 300 mm hole, tool tilted 30 deg to its centre)",
           "(five-axis: tool vector A3= B3= C3= from the tip to the spindle; the spin is free)",
           "N10 G90 G21 G17 G94", "N20 T1 M6 (chamfer mill D12)", "N30 S12000 M3"]
    n = 40
    for k, (x, y, z, v, _) in enumerate(_ring(turns)):
        words = f"X{_f(x)} Y{_f(y)} Z{_f(z)} A3={v[0]:.6f} B3={v[1]:.6f} C3={v[2]:.6f}"
        out.append(f"N{n} {'G0' if k == 0 else 'G1'} {words}" + (" F2000." if k == 1 else ""))
        n += 10
    out += [f"N{n} M5", f"N{n + 10} M30", "%"]
    return "\n".join(out) + "\n"


def ring_chamfer_abc(turns: float = 1.0) -> str:
    """The same path as :func:`ring_chamfer` as a 6-axis program: A B C of the tool frame
    Rz(theta) Ry(-30 deg) Rz(90) Rx(180) (the frame turns with the azimuth theta, as a rotary
    table's C axis would turn the part)."""
    out = ["(ring chamfer as a 6-axis program: the spin turns with the azimuth)", "G90 G21 G17 G94"]
    for k, (x, y, z, _, abc) in enumerate(_ring(turns)):
        words = f"X{_f(x)} Y{_f(y)} Z{_f(z)} A{_f(abc[0])} B{_f(abc[1])} C{_f(abc[2])}"
        out.append(f"{'G0' if k == 0 else 'G1'} {words}" + (" F2000." if k == 1 else ""))
    out.append("M30")
    return "\n".join(out) + "\n"


def _ring(turns: float, radius: float = 150.0, tilt_deg: float = 30.0, step_deg: float = 2.0,
          centre: tuple[float, float, float] = (1500.0, 0.0, 20.0)) -> list:
    """Points of the ring: (x, y, z mm, tool vector tip to spindle, KUKA A B C deg of the frame)."""
    t = math.radians(tilt_deg)
    out = []
    for k in range(int(round(360.0 * turns / step_deg)) + 1):
        th = math.radians(k * step_deg)
        ct, st = math.cos(th), math.sin(th)
        # frame columns of Rz(th) Ry(-t) Rz(90) Rx(180): x, y, z (z the TCP axis, holder to tip)
        zc = (math.sin(t) * ct, math.sin(t) * st, -math.cos(t))
        yc = (math.cos(t) * ct, math.cos(t) * st, math.sin(t))
        xc = (-st, ct, 0.0)
        # KUKA ABC of R = [x y z]: B = atan2(-R20, hypot(R00, R10)), A = atan2(R10, R00), C = atan2(R21, R22)
        abc = (math.degrees(math.atan2(xc[1], xc[0])), math.degrees(math.atan2(-xc[2], math.hypot(xc[0], xc[1]))),
               math.degrees(math.atan2(yc[2], zc[2])))
        out.append((centre[0] + radius * ct, centre[1] + radius * st, centre[2], tuple(-c for c in zc), abc))
    return out


SMALL = {
    "line.nc": """(redundpost sample: one straight line along the rail)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
N30 G1 X1500 F6000
N40 M30
""",
    "arc.nc": """(redundpost sample: two half circles in the XY plane, IJK and R form, a full circle)
N10 G90 G21 G17 G94
N20 G0 X0 Y0 Z20 A90 B0 C180
N30 G2 X400 Y0 I200 J0 F3000
N40 G2 X0 Y0 R200
N50 M30
""",
    "orient.nc": """(redundpost sample: orientation-only moves, timed by the orientation speed limit)
N10 G90 G21 G94
N20 G0 X500 Y0 Z50 A90 B0 C180
N30 G1 A100 F1000
N40 G1 B10
N50 G1 C170 B0 A90
N60 M30
""",
    "g91.nc": """(redundpost sample: incremental G91 moves)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
N30 G91
N40 G1 X300 F4000
N50 G1 Y40 Z-20
N60 G1 X300 A5
N70 G90
N80 M30
""",
}


def main() -> None:
    (HERE / "wing-edge.nc").write_text(wing_edge())
    (HERE / "ring-chamfer.nc").write_text(ring_chamfer())
    for name, text in SMALL.items():
        (HERE / name).write_text(text)


if __name__ == "__main__":
    main()
