"""Human-readable description of a machine (``redundpost machine show``)."""

from __future__ import annotations

import math

from redundpost.machine.model import Machine
from redundpost.machine.tables import GAIN_NAMES


def describe(m: Machine) -> str:
    """Axes with joint types, limits, speeds (unit/s), accelerations (unit/s^2) and jerks (unit/s^3); IPO clock;
    gains; output dialect; TCP pose at home."""
    clik, path, out = m.defaults.solver, m.defaults.path, m.defaults.output
    lines = [
        f"machine   {m.name}",
        f"toml      {m.toml_path.name}",
        f"urdf      {m.urdf_path.name}",
        f"frames    tcp={m.tcp_frame}  program={m.program_frame}"
        + (f"  flange={m.flange_frame}" if m.flange_frame else ""),
        "tool      " + (_xyzabc(m.tool) + f"  (TCP in {m.flange_frame})" if m.tool is not None
                        else "- (TCP given as tcp_frame only)"),
        "base      " + _xyzabc(m.base) + "  (program frame in the URDF's root link)",
        f"ipo       {m.ipo_s * 1000:g} ms",
        "gains     " + "  ".join(f"{n}={k:g}" for n, k in zip(GAIN_NAMES, clik.gains)) + "  (1/s)",
        f"clik      orientation_error={clik.orientation_error}  nullspace_gain={clik.nullspace_gain:g} 1/s"
        f"  max_error={clik.max_error_m * 1000:g} mm",
        f"path      acc={path.path_acc * 1000:g} mm/s^2  rapid={path.rapid_speed * 1000:g} mm/s"
        f"  orient={math.degrees(path.orient_speed):g} deg/s  corner={math.degrees(path.corner_angle):g} deg",
        f"output    dialect={out.dialect}  min_block="
        + ("the dialect's" if out.min_block_s is None else f"{out.min_block_s:g} s")
        + "".join(f"  [output.{k}]" for k in sorted(out.dialect_options)),
        "",
        f"{'axis':<5} {'joint':<10} {'type':<9} {'min':>10} {'max':>10} {'speed':>9} {'acc':>9} {'jerk':>9} {'unit':<4}"
        f" {'sign':>4} {'offset':>8} {'weight':>6} {'home':>9} {'pref':>9}",
    ]
    for a in m.axes:
        s = a.scale
        pref = "-" if a.preferred is None else f"{a.preferred * s:.3f}"
        lines.append(
            f"{a.name:<5} {a.joint:<10} {a.kind:<9} {a.lower * s:>10.3f} {a.upper * s:>10.3f}"
            f" {a.max_speed * s:>9.2f} {a.max_acc * s:>9.1f} {a.jerk_limit * s:>9.0f} {a.unit:<4} {a.sign:>4g}"
            f" {a.offset:>8g} {a.weight:>6g}"
            f" {a.home * s:>9.3f} {pref:>9}"
        )
    x, y, z, aa, bb, cc = m.tcp_abc(m.q_home)
    lines += ["", f"tcp at home (in {m.program_frame}): X {x:.4f} Y {y:.4f} Z {z:.4f} mm"
                  f"  A {aa:.5f} B {bb:.5f} C {cc:.5f} deg"]
    return "\n".join(lines)


def _xyzabc(v: tuple[float, ...]) -> str:
    """X Y Z (mm) A B C (deg) as the pendant shows them."""
    return (f"X {v[0]:.4f} Y {v[1]:.4f} Z {v[2]:.4f} mm  A {v[3]:.5f} B {v[4]:.5f} C {v[5]:.5f} deg")
