"""Five-axis: the same path as a full 6-axis program and as a tool-vector program.

For each path the CLIK loop runs on the same time law (the programmed feed, no feed caps, so
both runs see the same IPO samples of the tool tip) three ways:

- ``6-axis``: the program's A B C followed in full (the 6-D task, rotvec);
- ``6-axis --free-spin``: the same program, its spin left free (the 5-D task; identical samples);
- ``tool vector``: the program rewritten with A3= B3= C3= (the TCP z axis of each A B C, tip to
  spindle), read by the tool-vector reader, which runs with the spin free.

Printed per run: the smallest joint-limit margin (distance to the nearer end, as a share of the
range, and which axis), the peak joint speeds (finite differences of the solved samples, as a
share of each axis' ``max_speed``) and the spin range used. Free spin should give equal or larger
margins and equal or lower peak speeds; where it does not, the table shows it (the null space's
posture pull, not the joint-limit or speed margin, decides where the spin goes).

What it shows on kr500-rail (the spindle lies along the flange's z axis, which is A6's axis):
in the 5-D task A6's Jacobian column is zero (turning A6 moves neither the tool tip nor the tool
axis), so the free spin is A6 standing still, held by the posture pull; A1..A5 and the rail must
give the same tool position and axis in both runs and differ only in how the rail's null space is
resolved. So A6 gains everything (its margin and speed; a full turn of the ring is possible only
with the spin free) and the other axes stay within a point or two either way: with the posture
pull on, the ring's A4 peak speed is about one point higher and A3's margin 0.2 points lower than
in the 6-axis run; with the pull off, the free-spin run is equal or better on every axis but A4's
peak speed (+0.5 points). The spin is not chosen for margins or speeds (no such null-space
objective acts on it), only kept where the posture pull puts it.

Paths: the wing-edge sample (a 6-axis trim whose spin is already a sensible one) and the
ring chamfer (``samples/ring-chamfer.nc``, three quarters of a turn, with the spin a table-type CAM
post implies: the tool frame turning with the azimuth). A 6-axis run that stops (a limit) is
reported with its message.

Run: ``python benchmarks/five_axis.py``.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "samples"))

import make_samples  # noqa: E402

from redundpost.errors import RedundpostError  # noqa: E402
from redundpost.machine.model import Machine, load_machine  # noqa: E402
from redundpost.pipeline import read_program, sample, solve  # noqa: E402
from redundpost.rotations import abc_to_matrix  # noqa: E402
from redundpost.solver.settings import ClikSettings  # noqa: E402

_WORD = {"A": 3, "B": 4, "C": 5}


def to_tool_vector(text: str) -> str:
    """A 6-axis program (absolute A B C on every motion block, as the samples write them) with each
    A B C replaced by A3= B3= C3=, the TCP z axis negated (tip to spindle)."""
    out = []
    for line in text.splitlines():
        if line.lstrip().startswith(("(", "%")):
            out.append(line)
            continue
        words = line.split()
        abc = {w[0]: float(w[1:]) for w in words if w[:1] in _WORD and not w.startswith("(")}
        if len(abc) == 3:
            z = abc_to_matrix(*(math.radians(abc[k]) for k in "ABC"))[:, 2]
            words = [w for w in words if w[:1] not in _WORD]
            words += [f"A3={-z[0]:.9f}", f"B3={-z[1]:.9f}", f"C3={-z[2]:.9f}"]
            line = " ".join(words)
        elif abc:
            raise ValueError(f"needs all of A B C on a block: {line}")
        out.append(line)
    return "\n".join(out) + "\n"


def run(path: Path, machine: Machine, form: str, **overrides: float) -> dict:
    """Solve the program; joint-limit margins, peak speeds and the spin range."""
    settings = ClikSettings.from_machine(machine, orientation_error=form, stop_on_speed=False, **overrides)
    qs, ts, spins = [], [], []
    for step in solve(sample(read_program(path, None, machine), machine), machine, settings, str(path)):
        if step.solution is None:
            continue
        qs.append(step.solution.q)
        ts.append(step.samples.t)
        if step.solution.spin is not None:
            spins.append(step.solution.spin)
    q, t = np.concatenate(qs), np.concatenate(ts)
    axes = sorted(machine.axes, key=lambda a: a.q_index)
    margin = {a.name: float(min(q[:, a.q_index].min() - a.lower, a.upper - q[:, a.q_index].max()) / (a.upper - a.lower))
              for a in axes}
    dt = np.diff(t)
    ok = dt > 1e-9
    speed = {a.name: float(np.max(np.abs(np.diff(q[:, a.q_index])[ok] / dt[ok])) / a.max_speed) for a in axes}
    spin = np.degrees(np.unwrap(np.concatenate(spins))) if spins else None
    return {"margin": margin, "speed": speed, "spin": spin, "samples": len(t)}


def table(name: str, path6: Path, pathv: Path, machine: Machine, **overrides: float) -> None:
    print(f"\n{name}")
    runs = []
    for label, path, form in (("6-axis", path6, "rotvec"), ("6-axis --free-spin", path6, "axis"),
                              ("tool vector", pathv, "axis")):
        try:
            runs.append((label, run(path, machine, form, **overrides)))
        except RedundpostError as err:
            print(f"  {label:20s} stops: {err}")
    names = [a.name for a in sorted(machine.axes, key=lambda a: a.q_index)]
    head = " ".join(f"{n:>6s}" for n in names)
    print(f"  {'run':20s} {'':22s} {head}   spin deg")
    for label, r in runs:
        spin = "" if r["spin"] is None else f"{r['spin'].min():.1f} .. {r['spin'].max():.1f}"
        print(f"  {label:20s} {'limit margin, % range':22s} " + " ".join(f"{100 * r['margin'][n]:6.1f}" for n in names)
              + f"   {spin}")
        print(f"  {'':20s} {'peak speed, % max':22s} " + " ".join(f"{100 * r['speed'][n]:6.1f}" for n in names))
    if not runs or runs[0][0] != "6-axis":
        return
    base = runs[0][1]
    for label, r in runs[1:]:
        worse = [f"{n} margin {100 * (r['margin'][n] - base['margin'][n]):+.1f}" for n in names
                 if r["margin"][n] < base["margin"][n] - 5e-4]
        worse += [f"{n} speed {100 * (r['speed'][n] - base['speed'][n]):+.1f}" for n in names
                  if r["speed"][n] > base["speed"][n] + 5e-4]
        dm = min(r["margin"].values()) - min(base["margin"].values())
        ds = max(r["speed"].values()) - max(base["speed"].values())
        print(f"  {label} against 6-axis: smallest margin {100 * dm:+.1f} points, highest peak speed "
              f"{100 * ds:+.1f} points; per axis " + ("equal or better everywhere" if not worse else
                                                       "worse (points): " + ", ".join(worse)))


def main() -> None:
    machine = load_machine("kr500-rail")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        wing6 = ROOT / "samples" / "wing-edge.nc"
        wingv = folder / "wing-edge-vector.nc"
        wingv.write_text(to_tool_vector(wing6.read_text()))
        table("wing edge (samples/wing-edge.nc, 6 m trim)", wing6, wingv, machine)
        ring6, ringv = folder / "ring6.nc", folder / "ringv.nc"
        ring6.write_text(make_samples.ring_chamfer_abc(0.75))
        ringv.write_text(make_samples.ring_chamfer(0.75))
        table("ring chamfer, 3/4 turn (the spin of a table-type CAM post in the 6-axis form)", ring6, ringv, machine)
        table("the same ring with the posture pull off (nullspace_gain 0: the plain weighted pseudoinverse)",
              ring6, ringv, machine, nullspace_gain=0.0)


if __name__ == "__main__":
    main()
