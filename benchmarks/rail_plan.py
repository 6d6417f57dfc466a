"""Rail travel, reversals, the arm's least manipulability, program time and verify's verdict:
``--rail plan`` against ``--rail auto`` on every sample (and the puma seam weld of
``../shared/realworld`` when it is there), with the corridor's own lower bound on travel beside
them; then, on the wing edge, what keeping the planned rail further off the corridor's edges
(``railplan.CLEARANCE_M``, ``TRAVEL_SLACK``) costs in travel and gives in manipulability.

    python benchmarks/rail_plan.py

Prints two tables; the conversion times of both strategies in the same process (plan samples
the program once more and evaluates its corridor).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from click.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from redundpost.cli import main  # noqa: E402

SHARED = ROOT.parent / "shared" / "realworld"


def arm_manipulability(out: Path, machine: str = "kr500-rail", every: int = 10) -> float:
    """The arm's least manipulability |det J6| over the written blocks (every ``every``-th): J6 the
    TCP's 6 x 6 Jacobian of the six arm joints (Pinocchio, world-aligned), the rail's column left
    out. The report's ``manipulability_min`` is that of the Jacobian the CLIK steps with, which
    under ``auto`` has the rail's column too (by Cauchy-Binet never less than the arm's), under
    ``plan`` (the rail held) the arm's alone: this is the same measure for both."""
    import re

    import numpy as np
    import pinocchio as pin

    from redundpost.machine.model import load_machine

    m = load_machine(machine)
    names = [a.name for a in m.axes]
    rows = []
    for k, line in enumerate(ln for ln in out.read_text().splitlines() if ln.startswith("N") and " E1=" in ln):
        if k % every == 0:
            words = dict(re.findall(r"([A-Z][A-Z0-9_]*)=(-?[0-9.]+)", line))
            rows.append([float(words[n]) for n in names])
    Q = m.from_output(np.array(rows))
    arm = [a.q_index for a in m.axes if a.kind == "revolute"]
    data = m.model.createData()
    least = float("inf")
    for q in Q:
        J = pin.computeFrameJacobian(m.model, data, q, m.tcp_fid, pin.LOCAL_WORLD_ALIGNED)
        least = min(least, abs(float(np.linalg.det(J[:, [m.model.joints[j].idx_v for j in _joints_of(m, arm)]]))))
    return least


def _joints_of(m, q_indices: list[int]) -> list[int]:
    """Pinocchio joint ids of the joints at the given q indices."""
    return [next(j for j in range(1, m.model.njoints) if m.model.joints[j].idx_q == qi) for qi in q_indices]


def run(src: Path, rail: str, extra: list[str], tmp: Path) -> dict:
    out, rep = tmp / f"{src.stem}.{rail}.nc", tmp / f"{src.stem}.{rail}.json"
    t0 = time.perf_counter()
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "--rail", rail, "-q", *extra])
    wall = time.perf_counter() - t0
    if res.exit_code not in (0, 1) or not rep.exists():
        return {"error": (res.output.strip().splitlines() or ["?"])[-1][:60]}
    r = json.loads(rep.read_text())
    ver = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--accelerations", *extra])
    return {"travel": r["rail"]["travel_mm"], "rev": r["rail"]["reversals"], "moving": r["rail"]["moving_fraction"],
            "duration": r["duration_s"], "verify": "pass" if ver.exit_code == 0 else "FAIL", "wall": wall,
            "bound": r["rail"].get("corridor_travel_mm"), "manip": r.get("manipulability_min"),
            "arm": arm_manipulability(out)}


def main_() -> None:
    cases = [(p, []) for p in sorted((ROOT / "samples").glob("*.nc"))]
    weld = SHARED / "puma_seam_weld.ngc"
    if weld.exists():
        cases.append((weld, ["--start-from-home"]))
    print(f"{'program':<18} {'rail':<5} {'travel mm':>10} {'bound mm':>9} {'rev':>4} {'moving':>7} {'manip':>6} "
          f"{'arm':>6} {'time s':>8} {'verify':>7} {'convert s':>9}")
    with tempfile.TemporaryDirectory() as d:
        for src, extra in cases:
            for rail in ("auto", "plan"):
                r = run(src, rail, extra, Path(d))
                if "error" in r:
                    print(f"{src.stem:<18} {rail:<5} {r['error']}")
                    continue
                bound = "" if r["bound"] is None else f"{r['bound']:.1f}"
                manip = "" if r["manip"] is None else f"{r['manip']:.2f}"
                print(f"{src.stem:<18} {rail:<5} {r['travel']:>10.1f} {bound:>9} {r['rev']:>4} {r['moving']:>7.0%} "
                      f"{manip:>6} {r['arm']:>6.2f} {r['duration']:>8.2f} {r['verify']:>7} {r['wall']:>9.2f}")
        margins(Path(d))


def margins(tmp: Path) -> None:
    """The wing edge under --rail plan with the corridor narrowed by up to CLEARANCE_M for up to
    TRAVEL_SLACK more travel: travel, reversals and the arm's least manipulability."""
    from redundpost.solver import railplan

    src = ROOT / "samples" / "wing-edge.nc"
    saved = railplan.CLEARANCE_M, railplan.TRAVEL_SLACK
    print(f"\n{src.stem}: {'margin m':>8} {'slack':>6} {'travel mm':>10} {'bound mm':>9} {'rev':>4} {'manip':>6} {'arm':>6}")
    try:
        for clearance, slack in ((0.0, 0.0), (0.1, 0.05), (0.3, 0.25), (0.5, 0.5), (1.0, 1.0)):
            railplan.CLEARANCE_M, railplan.TRAVEL_SLACK = clearance, slack
            r = run(src, "plan", [], tmp)
            if "error" in r:
                print(f"{'':>10} {clearance:>8.2f} {slack:>6.0%} {r['error']}")
                continue
            print(f"{'':>10} {clearance:>8.2f} {slack:>6.0%} {r['travel']:>10.1f} {r['bound']:>9.1f} {r['rev']:>4} "
                  f"{r['manip']:>6.2f} {r['arm']:>6.2f}")
    finally:
        railplan.CLEARANCE_M, railplan.TRAVEL_SLACK = saved


if __name__ == "__main__":
    main_()
