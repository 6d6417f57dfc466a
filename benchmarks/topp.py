"""Program duration against a TOPP-RA optimum on the same joint path, and conversion time.

    python benchmarks/topp.py [PROGRAM ...]     (default: every sample in samples/)

Needs the ``bench`` extra (``pip install -e '.[bench]'``: the ``toppra`` library, with its scipy
and matplotlib); without it the script says so and exits 0.

Per program, in this process:

1. The program solved once as programmed (read -> sample -> CLIK, the default rail strategy, as
   convert's first run does). Its joint path q(s) does not depend on the timing (the null-space
   terms per unit of path length, redundpost/solver/clik.py), so the path of that one solve is
   the path every timing runs on.
2. That path cut into rest-to-rest stretches of tool motion (at every interior sample the time law
   plans at rest; joint moves, dwells and rotation-only blocks are left out and keep their time).
   Per stretch the TOPP-RA problem: path coordinate the tool tip's arc length, the tool speed at
   most the line's feed (the largest planned path speed of the line: F wherever the block reaches
   it), every axis within its ``max_speed`` and ``max_acceleration``, the tool's tangential
   acceleration within ``[path] acceleration_mm_s2``, at rest at both ends.
3. Solved three ways: ``toppra`` (the library: cubic spline through the samples, its own grid
   solver), ours (:func:`redundpost.path.topp.parameterize`) on the same problem (the spline's
   derivatives at the same grid points), and ours on the finite differences of the samples
   (:func:`redundpost.path.topp.joint_path_problem`, what a time law on the solved path has).
   ``ours / toppra`` on the same problem is the solver's figure (goal <= 1.03).
4. Today's feed plan (``redundpost convert``'s, in process: the trapezoid law, caps per line,
   re-solves until no axis is over a limit) timed, and its program duration put beside the
   program's TOPP-RA optimum (the stretches' optima plus the untouched parts' planned time).

5. :func:`redundpost.timeoptimal.convert_timed` (one solve, the TOPP-RA time law, one tracking
   solve): its duration beside the optimum, the largest axis acceleration of its tracked joints
   over the axis' limit (finite differences, steps of 0.1 ms or more), and its CPU time against
   today's convert's (which also writes and checks the program, and re-solves where it caps).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

try:
    import toppra as ta
    import toppra.algorithm as ta_algo
    import toppra.constraint as ta_constraint
except ImportError:  # the optional extra
    ta = None

from redundpost.jobs.convert import ConvertSettings, convert  # noqa: E402
from redundpost.machine import load_machine  # noqa: E402
from redundpost.path import topp  # noqa: E402
from redundpost.path.postures import Postures  # noqa: E402
from redundpost.pipeline import read_program, sample, solve, with_rail_plan  # noqa: E402
from redundpost.timeoptimal import convert_timed  # noqa: E402


def solved_path(src: Path, m, settings):
    """Per sample of the as-programmed solve: t, tool position p, joints q (model order), planned
    path speed v, rotation rate omega, line, joint-move flag."""
    s = with_rail_plan(settings, m, src)
    postures = Postures()
    cols: dict[str, list] = {k: [] for k in ("t", "p", "R", "q", "v", "omega", "line", "joint", "end")}
    for step in solve(sample(read_program(src, None, m, runs=True), m, postures=postures, file=src), m, s,
                      str(src), postures):
        if step.solution is None:
            continue
        ch = step.solution.samples
        cols["t"].append(ch.t)
        cols["p"].append(ch.p)
        cols["R"].append(step.samples.R)  # the program's orientation (free spin: not the solved spin)
        cols["end"].append(ch.block_end)
        cols["q"].append(step.solution.q)
        cols["v"].append(ch.v)
        cols["omega"].append(np.broadcast_to(ch.omega, ch.t.shape))
        cols["line"].append(ch.line)
        cols["joint"].append(np.zeros(len(ch.t), bool) if ch.q is None else np.isfinite(ch.q[:, 0]))
    return {k: np.concatenate(v) for k, v in cols.items()}


def stretches(rec) -> list[slice]:
    """Rest-to-rest runs of Cartesian samples that move or turn the tool (an interior planned rest,
    neither moving nor turning, ends one)."""
    n = len(rec["t"])
    rest = ((rec["v"] == 0.0) & (rec["omega"] == 0.0)) | rec["joint"]
    out, start = [], None
    for i in range(n):
        if rec["joint"][i]:
            if start is not None:
                out.append(slice(start, i))
            start = None
            continue
        if start is None:
            start = i
        elif rest[i]:
            out.append(slice(start, i + 1))
            start = i
    if start is not None and n - start > 1:
        out.append(slice(start, n))
    keep = []
    for sl in out:
        moved = np.linalg.norm(np.diff(rec["p"][sl], axis=0), axis=1).sum() + _angles(rec["R"][sl]).sum()
        if sl.stop - sl.start >= 4 and moved > 1e-6:
            keep.append(sl)
    return keep


def block_feed(rec) -> np.ndarray:
    """Per sample, the largest planned path speed of its block (F where the block reaches it; the
    samples up to and with a block end are that block's)."""
    block = np.concatenate([[0], np.cumsum(rec["end"][:-1])])
    peak = np.zeros(int(block[-1]) + 1)
    np.maximum.at(peak, block, rec["v"])
    return peak[block]


def with_toppra(s, Q, vmax, amax):
    """toppra's duration on the joints and virtual axes ``Q`` over the grid ``s`` (its cubic spline
    through them), and that spline's derivatives at the grid (None: it found no profile)."""
    path = ta.SplineInterpolator(s, Q)

    def vlim(z):
        k = min(max(int(np.searchsorted(s, z)), 0), len(s) - 1)
        return np.column_stack([-vmax[k], vmax[k]])

    cons = [ta_constraint.JointVelocityConstraintVarying(vlim),
            ta_constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]))]
    inst = ta_algo.TOPPRA(cons, path, gridpoints=s, parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    return (None if traj is None else float(traj.duration)), path(s, 1), path(s, 2)


def ours_on(s, qs, qss, vmax, amax):
    """Our duration on the derivatives ``qs``, ``qss`` of the same joints and virtual axes."""
    with np.errstate(divide="ignore", over="ignore"):
        x_max = np.min(np.where(qs != 0.0, (vmax / np.where(qs != 0.0, np.abs(qs), 1.0)) ** 2, np.inf), axis=1)
    x, dt = topp.parameterize(s, x_max, qs, qss, np.broadcast_to(amax, qs.shape))
    return float(dt.sum())


def _angles(R: np.ndarray) -> np.ndarray:
    D = np.einsum("nij,nkj->nik", R[1:], R[:-1])
    return np.arccos(np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


def cpu() -> float:
    return time.process_time()


def bench(src: Path, m, settings) -> dict:
    vmax = np.array([a.max_speed for a in m.axes])
    amax = np.array([a.max_acc for a in m.axes])
    idx = m.output_index
    t0 = cpu()
    rec = solved_path(src, m, settings)
    t_solve = cpu() - t0
    feed = block_feed(rec)
    parts = stretches(rec)
    got = dict(name=src.stem, samples=len(rec["t"]), stretches=len(parts), toppra=0.0, ours_same=0.0,
               ours_fd=0.0, planned=0.0, failed=0)
    t_topp = 0.0
    for sl in parts:
        p, R, q = rec["p"][sl], rec["R"][sl], rec["q"][sl][:, idx]
        s, x_max, a, b, c, keep = topp.joint_path_problem(p, R, q, feed[sl], vmax, amax, m.defaults.path.path_acc,
                                                          m.defaults.path.orient_speed, m.defaults.path.orient_acc)
        if len(s) < 4:
            continue
        t1 = cpu()
        x, dt = topp.parameterize(s, x_max, a, b, c)
        t_topp += cpu() - t1
        # toppra has joint-type rows only: the joints and the two virtual axes (the tool's arc
        # length and rotation angle, their speed and acceleration bounds); the across-the-path
        # row of arcs is left out of both solves of the same problem
        Q = np.column_stack([q[keep], np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[keep], axis=0), axis=1))]),
                             np.concatenate([[0.0], np.cumsum(_angles(R[keep]))])])
        v_all = np.column_stack([np.broadcast_to(vmax, (len(s), len(vmax))), feed[sl][keep],
                                 np.full(len(s), m.defaults.path.orient_speed)])
        a_all = np.concatenate([amax, [m.defaults.path.path_acc, m.defaults.path.orient_acc]])
        T_lib, d1, d2 = with_toppra(s, Q, v_all, a_all)
        if T_lib is None:
            got["failed"] += 1
            continue
        got["toppra"] += T_lib
        got["ours_same"] += ours_on(s, d1, d2, v_all, a_all)
        got["ours_fd"] += float(dt.sum())
        got["planned"] += float(rec["t"][sl][-1] - rec["t"][sl][0])
    total_planned = float(rec["t"][-1])
    got["optimum_s"] = total_planned - got["planned"] + got["ours_fd"]
    with tempfile.TemporaryDirectory() as d:
        t2 = cpu()
        r = convert(src, Path(d) / "out.nc", ConvertSettings.build(report=Path(d) / "r.json"))
        t_convert = cpu() - t2
    t3 = cpu()
    timed = convert_timed(src, m, settings)
    t_timed = cpu() - t3
    sols = [x.solution for x in timed.steps if x.solution is not None]
    tq = np.concatenate([x.samples.t for x in sols])
    qq = np.concatenate([x.q for x in sols])[:, idx]
    dtq = np.diff(tq)
    V = np.diff(qq, axis=0) / dtq[:, None]
    A = np.diff(V, axis=0) / (0.5 * (dtq[1:] + dtq[:-1]))[:, None]
    ok = (dtq[1:] > 1e-4) & (dtq[:-1] > 1e-4)
    got.update(timed_s=timed.duration_s, t_timed=t_timed,
               timed_acc=float((np.abs(A[ok]) / amax).max()) if ok.any() else 0.0)
    fl = r.report.get("feed_limited") or {}
    got.update(today_s=float(fl.get("duration_s", total_planned)), runs=int(fl.get("runs", 1)),
               t_convert=t_convert, t_solve=t_solve, t_topp=t_topp)
    return got


def main(argv: list[str]) -> int:
    if ta is None:
        print("benchmarks/topp.py: the toppra library is not installed (pip install -e '.[bench]'); skipped")
        return 0
    ta.setup_logging("WARNING")
    m = load_machine()
    from redundpost.solver.settings import ClikSettings

    settings = ClikSettings.from_machine(m, rail="plan")
    programs = [Path(a) for a in argv] or sorted([*(ROOT / "samples").glob("*.nc"), *(ROOT / "samples").glob("*.apt"),
                                                 *(ROOT / "samples").glob("*.cls")])
    print(f"{'program':16s} {'samples':>8s} {'str':>4s} {'toppra s':>9s} {'ours s':>9s} {'ours/lib':>8s} "
          f"{'fd/lib':>7s} {'today s':>8s} {'optimum s':>9s} {'today/opt':>9s} {'runs':>4s} "
          f"{'convert s':>9s} {'timed s':>8s} {'timed/opt':>9s} {'acc max':>7s} {'cpu timed/convert':>17s}")
    ratios = []
    for src in programs:
        g = bench(src, m, settings)
        same = g["ours_same"] / g["toppra"] if g["toppra"] > 0 else float("nan")
        fd = g["ours_fd"] / g["toppra"] if g["toppra"] > 0 else float("nan")
        if g["toppra"] > 0:
            ratios.append(same)
        print(f"{g['name']:16s} {g['samples']:8d} {g['stretches']:4d} {g['toppra']:9.3f} {g['ours_same']:9.3f} "
              f"{same:8.4f} {fd:7.4f} {g['today_s']:8.3f} {g['optimum_s']:9.3f} {g['today_s'] / g['optimum_s']:9.4f} "
              f"{g['runs']:4d} {g['t_convert']:9.3f} {g['timed_s']:8.3f} {g['timed_s'] / g['optimum_s']:9.4f} "
              f"{g['timed_acc']:7.3f} {g['t_timed'] / g['t_convert']:17.3f}"
              + (f"  ({g['failed']} stretches toppra found no profile for)" if g["failed"] else ""))
    if ratios:
        print(f"ours / toppra on the same problem: max {max(ratios):.4f}, median {np.median(ratios):.4f} "
              f"(goal <= 1.03)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
