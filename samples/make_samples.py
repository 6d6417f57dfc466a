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
    for name, text in SMALL.items():
        (HERE / name).write_text(text)


if __name__ == "__main__":
    main()
