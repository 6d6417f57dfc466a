"""The rail planned before the arm (``--rail plan``): a corridor of reachable rail positions per
path sample, the least-travel rail through it, shaped to the rail's speed and acceleration.

SI inside (m, rad, s).

**Corridor.** For an arm on a rail with a spherical wrist (A4, A5, A6 axes through one point, the
wrist centre w), the pose of the TCP fixes w (a constant offset in the TCP frame) and the
direction of the A6 axis. With the rail at r the arm's base stands at ``o + r d`` (d the rail's
direction), so w lies at height h above the A1 axis' origin and at the horizontal distance
rho(r) = |(w - o - r d)_horizontal| from the A1 axis. A1 turns the arm's plane towards w; A2 and
A3 must then put w at (rho, h) in that plane, which is possible where (rho, h) lies in the
arm's reach map: the set of wrist-centre positions A2 x A3 reach within their ranges shrunk by a
margin (:data:`JOINT_MARGIN` of each range), on the elbow side of the home posture (the CLIK
keeps the elbow on its side, so the other side's reach does not count), sampled on a grid of
:data:`GRID_STEP` onto cells of :data:`CELL_M`, eroded by one cell. Each cell stores the forearm's direction
(the A4 axis) there; A5 is the angle between the A4 and A6 axes, which must be within A5's range
less its margin, and A1 must turn the arm's plane to w within its range less its margin. Away
from the singularities: where any rail position keeps |A5| >= :data:`WRIST_CLEAR` and w at least
:data:`SHOULDER_CLEAR_M` from the A1 axis, only those count. So the corridor of a sample is the set of rail positions r on a grid of
:data:`RAIL_STEP_M` over the stroke with w in the reach map and A5 within range; of its connected
runs the one overlapping the previous sample's (the start: the run holding the running
intersection below) is taken. A sample with an empty corridor stops the plan with an error
naming its line and the pose.

**Least travel.** In the corridor narrowed by :data:`CLEARANCE_M` on each side (where it is wider
than twice that; its middle otherwise), the lazy rail ``r_i = clip(r_{i-1}, lo_i, hi_i)`` moves
only where the corridor forces it, and only as far as it must: its travel is the least of any
rail inside the corridor from the same start (every move it makes is forced by a boundary), so
its travel in the full corridor is the corridor's lower bound on travel (reported beside the
planned rail's). It starts in the running intersection of the corridors from the first sample on
(a program one rail position can reach: the rail never moves): at the machine's home rail value
where that lies in it, else in its middle.

**Shaping.** The lazy rail's speed changes in steps; two moving averages over ``T`` (the time
in which ``share * max_acceleration`` changes the speed by twice the lazy rail's peak speed)
bound the acceleration by ``share * max_acceleration`` and make it continuous, and never raise
the peak speed (which the corridor's boundaries set: the tool's own speed along the rail). At
rest at both ends: before the lazy rail is drawn, the narrowed corridors of the last T of the
stretch (and of the first T where its start is free) are replaced by their intersection, so the
lazy rail stands still there and the averages (which hold the ends) end at rest; where the
corridor moves too fast for that, the window shortens until an intersection exists. The shaped
rail deviates from the lazy one by at most a quarter of T times the speed change; it is clipped
to the full corridor.

**Obstacles.** With a cell, rail positions where the carriage or the robot's base (the shapes
that move with the rail alone) would come closer than the cell's ``min_clearance_mm`` to an
obstacle are taken out of every corridor (:meth:`redundpost.machine.collision.CollisionModel.rail_blocked`).
The arm's own links are not: their pose at a rail position needs the arm's posture there, which
the corridor does not solve; the clearance check and, under ``--rail auto``, the clearance term
see to them.

The CLIK then holds the rail on the plan (a prescribed rail: :mod:`redundpost.solver.rail`):
the arm follows the tool with the paper's loop, its gains K and its Lyapunov report unchanged.
Programs with a joint move after Cartesian motion are refused (the move's start is the solver's
posture, which the plan would have to know first): use ``--rail auto`` there.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from redundpost.errors import SolverError, UsageError
from redundpost.machine.model import Machine
from redundpost.path.sampler import SampleChunk
from redundpost.machine.chain import compiled_fk
from redundpost.solver.rail import rail_line

JOINT_MARGIN = 0.03
"""Share of each arm joint's range kept free at both ends of the reach map and of A5's range."""
CELL_M = 0.02
"""Cell of the reach map (m)."""
RAIL_STEP_M = 0.02
"""Grid of candidate rail positions (m)."""
CLEARANCE_M = 0.1
"""The lazy rail keeps this far inside the corridor where it is wide enough (m)."""
WRIST_CLEAR = math.radians(10.0)
"""Away from the wrist singularity: |A5| at least this (rad) where any rail position gives it."""
SHOULDER_CLEAR_M = 0.2
"""Away from the shoulder singularity: the wrist centre at least this far from the A1 axis (m)."""
EVERY_S = 0.05
"""The corridor is evaluated on samples about this far apart in time (s; at 250 mm/s the tool moves
12 mm, well inside the clearance), where a joint move begins and ends, and at the last one."""
GRID_STEP = math.radians(0.4)
"""A2 x A3 grid of the reach map (rad): 9 mm at the end of the KR 500's 1.3 m upper arm, under a cell."""


@dataclass(frozen=True)
class RailPlan:
    """The planned rail ``r`` (m, joint value) at times ``t`` (s, increasing), and what the plan
    found: the corridor's lower bound on travel (m) and the planned rail's travel (m)."""

    t: np.ndarray
    r: np.ndarray
    bound_travel_m: float
    travel_m: float

    def at(self, t: np.ndarray) -> np.ndarray:
        """The planned rail at times ``t`` (s): linear between the plan's points, held beyond."""
        return np.interp(t, self.t, self.r)


class ReachMap:
    """Where the arm's wrist centre can be, for one machine (module docstring)."""

    def __init__(self, m: Machine) -> None:
        rail = next((a for a in m.axes if a.kind == "prismatic"), None)
        arm = [a for a in sorted(m.axes, key=lambda a: a.q_index) if a.kind == "revolute"]
        if rail is None or len(arm) != 6:
            raise UsageError(f"--rail plan: machine {m.name} is not a rail and a six-axis arm")
        self.m, self.rail, self.arm = m, rail, arm
        model, data = m.model, m.model.createData()
        jid = {a.q_index: next(i for i in range(1, model.njoints) if model.joints[i].idx_q == a.q_index)
               for a in [rail] + arm}
        q = m.q_home.copy()
        for a in arm[3:]:
            q[a.q_index] = 0.0
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)

        def axis_line(a):
            M = data.oMi[jid[a.q_index]]
            return M.translation.copy(), M.rotation @ _joint_axis(model, jid[a.q_index])

        (o4, u4), (o5, u5), (o6, u6) = (axis_line(a) for a in arm[3:])
        w = o5
        if _line_distance(o4, u4, w) > 1e-6 or _line_distance(o6, u6, w) > 1e-6:
            raise UsageError(f"--rail plan: machine {m.name}'s wrist is not spherical (A4 and A6 axes miss A5's origin)")
        if abs(abs(float(u4 @ u6)) - 1.0) > 1e-9:
            raise UsageError(f"--rail plan: machine {m.name}: A4 and A6 axes are not aligned at A5 = 0")
        o1, u1 = axis_line(arm[0])
        q0 = q.copy()
        q0[rail.q_index] = 0.0
        pin.forwardKinematics(model, data, q0)
        o1_0 = data.oMi[jid[arm[0].q_index]].translation.copy()
        self.d = rail_line(m, rail.q_index)[1]
        if abs(float(self.d @ u1)) > 1e-6:
            raise UsageError(f"--rail plan: machine {m.name}'s A1 axis is not square to the rail")
        self.o, self.u1 = o1_0, u1 / np.linalg.norm(u1)
        # the wrist centre and the A6 axis in the TCP frame (constant for a spherical wrist)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        T = data.oMf[m.tcp_fid]
        self.w_tcp = T.rotation.T @ (w - T.translation)
        self.a6_tcp = T.rotation.T @ (u6 / np.linalg.norm(u6))
        # the arm's plane at home: radial direction from the A1 axis to the wrist centre
        v = w - o1
        vh = v - (v @ self.u1) * self.u1
        self.e_home = vh / np.linalg.norm(vh)
        a1, a5 = arm[0], arm[4]
        self.a5_max = min(abs(a5.lower), abs(a5.upper)) - JOINT_MARGIN * (a5.upper - a5.lower)
        span = a1.upper - a1.lower
        self.a1_home, self.a1_lim = float(q[a1.q_index]), (a1.lower + JOINT_MARGIN * span, a1.upper - JOINT_MARGIN * span)
        self._build(q)

    def _build(self, q: np.ndarray) -> None:
        """Sample A2 x A3 (elbow on the home side) into the cells' reach and forearm angle."""
        a2, a3 = self.arm[1], self.arm[2]
        m = self.m
        lim = []
        for a in (a2, a3):
            span = a.upper - a.lower
            lim.append((a.lower + JOINT_MARGIN * span, a.upper - JOINT_MARGIN * span))
        g2 = np.arange(lim[0][0], lim[0][1] + 1e-12, GRID_STEP)
        g3 = np.arange(lim[1][0], lim[1][1] + 1e-12, GRID_STEP)
        Q = np.repeat(q[None], len(g2) * len(g3), axis=0)
        Q[:, a2.q_index] = np.repeat(g2, len(g3))
        Q[:, a3.q_index] = np.tile(g3, len(g2))
        # the home rail and A1: wrist centres in world, then in the home plane's coordinates
        p, R = compiled_fk(m).fk_batch(Q)
        Tw = m.world_T_program
        pw = p @ Tw.rotation.T + Tw.translation
        Rw = np.einsum("ij,njk->nik", Tw.rotation, R)
        w = pw + Rw @ self.w_tcp
        a6 = Rw @ self.a6_tcp
        o1 = self.o + q[self.rail.q_index] * self.d
        v = w - o1
        h = v @ self.u1
        rho = v @ self.e_home
        # elbow side: the home posture's side of the stretched arm (the A3 of the largest reach)
        dist = np.hypot(rho, h).reshape(len(g2), len(g3))
        a3_straight = g3[int(np.argmax(dist.mean(axis=0)))]
        side = np.sign(q[a3.q_index] - a3_straight) or 1.0
        keep = np.tile(np.sign(g3 - a3_straight) == side, len(g2))
        rho, h, a6 = rho[keep], h[keep], a6[keep]
        alpha = np.arctan2(a6 @ self.u1, a6 @ self.e_home)  # forearm direction in the plane (A5 = 0)
        self.rho0, self.h0 = float(rho.min()) - 2 * CELL_M, float(h.min()) - 2 * CELL_M
        i = np.floor((rho - self.rho0) / CELL_M).astype(np.int64)
        j = np.floor((h - self.h0) / CELL_M).astype(np.int64)
        shape = (int(i.max()) + 3, int(j.max()) + 3)
        count = np.zeros(shape)
        cs, sn = np.zeros(shape), np.zeros(shape)
        np.add.at(count, (i, j), 1.0)
        np.add.at(cs, (i, j), np.cos(alpha))
        np.add.at(sn, (i, j), np.sin(alpha))
        reach = count > 0
        # erode by one cell: a cell counts where it and its four neighbours are reached
        inner = reach.copy()
        inner[1:-1, 1:-1] &= reach[:-2, 1:-1] & reach[2:, 1:-1] & reach[1:-1, :-2] & reach[1:-1, 2:]
        inner[[0, -1], :] = False
        inner[:, [0, -1]] = False
        self.reach = inner
        self.alpha = np.arctan2(sn, cs)

    def corridor(self, p: np.ndarray, R: np.ndarray, grid: np.ndarray) -> np.ndarray:
        """Feasible rail positions: (n, len(grid)) bool for program-frame poses p (n, 3), R (n, 3, 3)."""
        Tw = self.m.world_T_program
        pw = p @ Tw.rotation.T + Tw.translation
        Rw = np.einsum("ij,njk->nik", Tw.rotation, R)
        w = pw + Rw @ self.w_tcp
        a6 = Rw @ self.a6_tcp
        v0 = w - self.o
        h = v0 @ self.u1
        vh0 = v0 - h[:, None] * self.u1
        along = vh0 @ self.d
        across = vh0 - along[:, None] * self.d  # horizontal, square to the rail: constant in r
        rel = along[:, None] - grid[None, :]  # (n, g) the wrist centre along the rail from the A1 axis
        rho = np.sqrt(rel * rel + np.einsum("ni,ni->n", across, across)[:, None])
        i = np.floor((rho - self.rho0) / CELL_M).astype(np.int64)
        j = np.broadcast_to(np.floor((h - self.h0) / CELL_M).astype(np.int64)[:, None], i.shape)
        inside = (i >= 0) & (i < self.reach.shape[0]) & (j >= 0) & (j < self.reach.shape[1])
        ic, jc = np.where(inside, i, 0), np.where(inside, j, 0)
        ok = inside & self.reach[ic, jc]
        # the forearm: the plane's radial direction towards w, tilted by the cell's alpha
        with np.errstate(invalid="ignore", divide="ignore"):
            e = (rel[..., None] * self.d + across[:, None, :]) / rho[..., None]
        al = self.alpha[ic, jc]
        f = np.cos(al)[..., None] * e + np.sin(al)[..., None] * self.u1
        cos5 = np.clip(np.einsum("ngi,ni->ng", f, a6), -1.0, 1.0)
        a5 = np.arccos(cos5)
        ok &= a5 <= self.a5_max
        # away from the wrist and shoulder singularities, for each pose where that leaves any rail position
        clear = ok & (a5 >= WRIST_CLEAR) & (rho >= SHOULDER_CLEAR_M)
        ok = np.where(clear.any(axis=1)[:, None], clear, ok)
        # A1: the turn from the home plane to the plane through w, within its range (either wind)
        turn = np.arctan2(np.einsum("ngi,i->ng", np.cross(self.e_home, e), self.u1), e @ self.e_home)
        a1 = self.a1_home + turn
        lo, hi = self.a1_lim
        two_pi = 2.0 * math.pi
        k = np.ceil((lo - a1) / two_pi)  # the first wind of a1 at or above lo
        return ok & (a1 + k * two_pi <= hi)


def _joint_axis(model, jid: int) -> np.ndarray:
    """The axis of a revolute or prismatic joint in its own frame."""
    j = model.joints[jid]
    for letter, axis in (("X", (1.0, 0.0, 0.0)), ("Y", (0.0, 1.0, 0.0)), ("Z", (0.0, 0.0, 1.0))):
        if j.shortname().endswith(letter):
            return np.array(axis)
    return np.asarray(j.extract().axis, dtype=float)


def _line_distance(o: np.ndarray, u: np.ndarray, x: np.ndarray) -> float:
    u = u / np.linalg.norm(u)
    d = x - o
    return float(np.linalg.norm(d - (d @ u) * u))


def plan_rail(chunks: Iterable[SampleChunk], m: Machine, share: float, ipo_s: float,
              file: str = "<input>") -> RailPlan:
    """The rail plan of a sampled program (module docstring); ``share`` of the rail's
    acceleration the plan may use (the null-space share)."""
    reach = ReachMap(m)
    rail = reach.rail
    grid = np.arange(rail.lower, rail.upper + 0.5 * RAIL_STEP_M, RAIL_STEP_M)
    blocked = None
    if m.cell.given:
        from redundpost.machine.collision import CollisionModel

        joint = next(j for j in range(1, m.model.njoints) if m.model.joints[j].idx_q == rail.q_index)
        blocked = CollisionModel(m).rail_blocked(joint, rail.q_index, grid, m.q_home)
    every = max(1, int(round(EVERY_S / ipo_s)))
    ts, los, his, fixed = [], [], [], []
    prev: tuple[int, int] | None = None
    start_run: np.ndarray | None = None
    last_chunk = None
    for chunk in chunks:
        if chunk.then_posture:
            raise UsageError(f"{file}: --rail plan: a joint move after Cartesian motion starts where the solver "
                             "is then, which the plan cannot know beforehand; use --rail auto for this program")
        n = len(chunk.t)
        if not n:
            continue
        last_chunk = chunk
        pick = (chunk.index0 + np.arange(n)) % every == 0
        if chunk.q is not None:  # both sides of where a joint move ends or begins, exactly
            moving = np.isfinite(chunk.q[:, 0])
            change = np.flatnonzero(moving[1:] != moving[:-1])
            pick[change] = pick[change + 1] = True
            if moving[-1]:
                pick[-1] = True
        idx = np.flatnonzero(pick)
        if not len(idx):
            continue
        joint = None if chunk.q is None else np.isfinite(chunk.q[idx, 0])
        ok = reach.corridor(chunk.p[idx], chunk.R[idx], grid)
        reachable = ok.any(axis=1)
        if blocked is not None:
            ok &= ~blocked[None, :]
        if joint is not None and joint.any():  # a joint move: the rail where the move puts it
            at = np.abs(grid[None, :] - chunk.q[idx][:, rail.q_index][:, None]) <= 0.5 * RAIL_STEP_M
            ok[joint] = at[joint]
        for k in range(len(idx)):
            runs = _runs(ok[k])
            if not runs:
                i = idx[k]
                why = ("every rail position that reaches this pose brings the carriage or the base within "
                       f"{m.cell.min_clearance_mm:g} mm of an obstacle" if reachable[k] else
                       "no rail position reaches this pose with the arm within its ranges")
                raise SolverError(f"--rail plan: {why} (position {np.round(chunk.p[i] * 1000, 1).tolist()} mm)",
                                  line=int(chunk.line[i]), t=float(chunk.t[i]), file=file)
            run = _pick(runs, prev)
            prev = run
            ts.append(float(chunk.t[idx[k]]))
            is_joint = joint is not None and bool(joint[k])
            fixed.append(is_joint)
            if is_joint:  # exactly where the move puts the rail
                los.append(float(chunk.q[idx[k], rail.q_index]))
                his.append(los[-1])
            else:
                los.append(grid[run[0]])
                his.append(grid[run[1]])
    if last_chunk is None or not ts:
        return RailPlan(np.zeros(1), np.array([rail.home]), 0.0, 0.0)
    if ts[-1] < float(last_chunk.t[-1]):  # the last sample too
        ts.append(float(last_chunk.t[-1]))
        los.append(los[-1])
        his.append(his[-1])
        fixed.append(fixed[-1])
    t, lo, hi, held = np.array(ts), np.array(los), np.array(his), np.array(fixed)
    bound, shaped = lo.copy(), lo.copy()
    # each stretch of Cartesian samples on its own, from the joint move before it (if any)
    edges = np.flatnonzero(np.diff(np.concatenate([[True], held, [True]]).astype(np.int8)))
    for a, b in zip(edges[0::2], edges[1::2]):  # free samples a..b-1
        start = float(lo[a - 1]) if a > 0 else None
        bound[a:b] = _lazy(lo[a:b], hi[a:b], start)
        if start is None:
            shaped[a:b] = _plan_stretch(t[a:b], lo[a:b], hi[a:b], None, share * rail.max_acc, rail.home)
        else:  # from the move's end, at rest
            shaped[a:b] = _plan_stretch(t[a - 1:b], lo[a - 1:b], hi[a - 1:b], start, share * rail.max_acc)[1:]
    return RailPlan(t, shaped, float(np.abs(np.diff(bound)).sum()), float(np.abs(np.diff(shaped)).sum()))


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """Connected runs of True: (first, last) indices."""
    if not ok.any():
        return []
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def _pick(runs: list[tuple[int, int]], prev: tuple[int, int] | None) -> tuple[int, int]:
    """The run that overlaps the previous one most (the nearest where none does); the widest first."""
    if prev is None:
        return max(runs, key=lambda r: r[1] - r[0])

    def score(r):
        overlap = min(r[1], prev[1]) - max(r[0], prev[0])
        return (overlap, -abs((r[0] + r[1]) - (prev[0] + prev[1])))
    return max(runs, key=score)


def _lazy(lo: np.ndarray, hi: np.ndarray, start: float | None = None, prefer: float | None = None) -> np.ndarray:
    """The least-travel rail through [lo, hi], clipped into each interval in turn: from ``start``
    (m), or from ``prefer`` (m: the machine's home rail) where it lies in the running intersection
    of the intervals from the first on, else from that intersection's middle."""
    if start is None:
        a, b = lo[0], hi[0]
        for x, y in zip(lo[1:], hi[1:]):
            if max(a, x) > min(b, y):
                break
            a, b = max(a, x), min(b, y)
        start = prefer if prefer is not None and a <= prefer <= b else 0.5 * (a + b)
    r = np.empty(len(lo))
    prev = start
    for i in range(len(lo)):
        prev = r[i] = min(max(prev, lo[i]), hi[i])
    return r


def _plan_stretch(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, start: float | None, acc: float,
                  prefer: float | None = None) -> np.ndarray:
    """The shaped rail of one stretch of free samples (``start``: its first value is fixed, m;
    else from ``prefer``, m, where the rail can stand there: :func:`_lazy`)."""
    inner_lo, inner_hi = lo + CLEARANCE_M, hi - CLEARANCE_M
    narrow = inner_lo > inner_hi
    mid = 0.5 * (lo + hi)
    inner_lo[narrow], inner_hi[narrow] = mid[narrow], mid[narrow]
    if start is not None:
        inner_lo[0] = inner_hi[0] = start
    dt, T = _averaging(t, _lazy(inner_lo, inner_hi, start, prefer), acc)
    # at rest at both ends: the rail stands still over the last T (and the first, where the start
    # is free), in the intersection of the corridors there, where there is one
    for window in [t >= t[-1] - T] + ([] if start is not None else [t <= t[0] + T]):
        _pinch(inner_lo, inner_hi, window)
    lazy = _lazy(inner_lo, inner_hi, start, prefer)
    shaped = _shape(t, lazy, dt, max(T, _averaging(t, lazy, acc)[1]))
    return np.clip(shaped, lo, hi)


def _pinch(lo: np.ndarray, hi: np.ndarray, window: np.ndarray) -> None:
    """Narrow the corridors of ``window``'s samples to their intersection (shortening the window
    from its inner side until there is one)."""
    idx = np.flatnonzero(window)
    while len(idx) > 1:
        a, b = float(lo[idx].max()), float(hi[idx].min())
        if a <= b:
            lo[idx], hi[idx] = a, b
            return
        idx = idx[len(idx) // 4:] if idx[-1] == len(lo) - 1 else idx[:len(idx) - len(idx) // 4]


def _averaging(t: np.ndarray, r: np.ndarray, acc: float) -> tuple[float, float]:
    """(grid step s, averaging time T s) for a rail ``r`` at times ``t``: T in which ``acc`` (m/s^2)
    changes the speed by twice the rail's peak speed."""
    steps = np.diff(t)
    dt = max(float(np.min(steps[steps > 0], initial=EVERY_S)), EVERY_S / 2)
    if len(t) < 3 or acc <= 0:
        return dt, 0.0
    u = np.arange(t[0], t[-1] + dt, dt)
    v_peak = float(np.max(np.abs(np.diff(np.interp(u, t, r))), initial=0.0) / dt)
    return dt, 2.0 * v_peak / acc


def _shape(t: np.ndarray, r: np.ndarray, dt: float, T: float) -> np.ndarray:
    """Two moving averages over T (module docstring) on a uniform grid of ``dt``, back onto ``t``."""
    width = int(math.ceil(T / dt))
    if len(t) < 3 or width < 2 or np.all(r == r[0]):
        return r.copy()
    u = np.arange(t[0], t[-1] + dt, dt)
    ru = np.interp(u, t, r)
    for _ in range(2):
        ru = _box(ru, width)
    return np.interp(t, u, ru)


def _box(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` points, the ends held (the rail at rest beyond)."""
    half = width // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(width - half, x[-1])])
    c = np.concatenate([[0.0], np.cumsum(padded)])
    return (c[width:width + len(x)] - c[:len(x)]) / width
