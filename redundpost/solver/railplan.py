"""The rail planned before the arm (``--rail plan``): a corridor of reachable rail positions per
path sample, the least-travel rail through it, shaped to the rail's speed, acceleration and jerk,
at rest wherever the program stops.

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
intersection below) is taken. A sample whose corridor is empty only because of the margins is
given the relaxed corridor: the joints' full ranges and the reach map over them not eroded (the
arm near, but within, its ranges, as with the rail at the end of its stroke; a cell at the edge
of the reach may hold poses up to a cell beyond it, which the run then finds out of reach); the
rail rests through such samples (their corridors are too narrow to keep the shaped rail off
their edges), and the run warns where the plan relaxed them. A sample with an empty relaxed
corridor stops the plan with an error naming its line and the pose.

**Least travel.** The lazy rail ``r_i = clip(r_{i-1}, lo_i, hi_i)`` moves only where the
corridor forces it, and only as far as it must: its travel is the least of any rail inside the
corridor from the same start (every move it makes is forced by a boundary), so its travel in the
full corridor is the corridor's lower bound on travel (reported beside the planned rail's). It
starts in the running intersection of the corridors from the first sample on (a program one rail
position can reach: the rail never moves): at the machine's home rail value where that lies in
it, else in its middle. The plan draws it in the corridor narrowed on each side by the largest of
:data:`CLEARANCE_M`, its half, quarter and eighth (0 at last) that adds at most
:data:`TRAVEL_SLACK` of the least travel (at least :data:`TRAVEL_SLACK_M`): off the corridor's
edges where that costs little travel (a corridor narrower than twice the margin: its middle).

**Rests.** The rail is at rest wherever the tool is: at the program's start and end, at every
sample where the planned path speed and turn rate are 0 (stop junctions, dwells, an ``M0``,
``M1`` or ``M6`` where the time law stops the tool), and at both ends of every joint move. (A
rest where the tool moves on would have the arm take the rail's part of the motion and the
corridor push the rail on at once.) These cut each stretch of Cartesian samples into segments,
each shaped on its own from where the one before left the rail, at rest at both ends.

**Shaping** (per segment). The lazy rail is drawn within a speed ``V`` (a backward pass narrows
each corridor to where the later ones stay reachable at ``V``, so the lazy rail never moves
faster), from the lazy rail's own sustained speed (over :data:`SUSTAIN_S`) up, by half again,
until the rests below fit, at most ``share * max_speed``. Two moving averages over
``T = max(2 V / A, 2 A / J)`` (``A``, ``J``: ``share`` of the rail's acceleration and jerk
limits) then bound the acceleration by ``2 V / T <= A`` (a full reversal from V to -V) and the
jerk by ``2 V / T^2 <= J / 2``, and never raise the speed. At rest at both ends: before the lazy rail is drawn, the narrowed
corridors of the last T (and two knots) of the segment and of the first are replaced by their
intersection (the full corridors' where the narrowed ones have none, kept off its edges as far
as it allows), so the lazy rail stands still there and the averages (which hold the ends) end at
rest; where the corridor moves too fast for that, the window shortens until an intersection
exists, and a fixed start is then met by a smoothstep correction over T rather than a jump. The
result, on knots :data:`KNOT_S` apart and clipped to the full corridor, is a cubic Hermite curve
with slopes that never overshoot the knots (0 at rests).

**Joint moves.** A joint move after Cartesian motion starts from the solver's posture there,
which is not known before the run: the plan is made stretch by stretch, as the run gets there
(:class:`RailPlan`). The stretch before such a move ends at rest where the plan puts the rail
(the CLIK holds it there), so the move starts from it; the stretch after is planned from the
move's end once the run has resolved the move.

**Windows.** A stretch longer than :data:`WINDOW` corridor samples is planned a window at a time,
so the memory the plan takes does not grow with the program: once :data:`WINDOW` samples and
:data:`LOOKAHEAD` more are read, the window is cut at a sample of the look-ahead where the rail
stands still anyway (a rest sample of the program, else the middle of the longest run over which
the least-travel rail of the look-ahead does not move; never a held or relaxed sample or one next
to them), planned as a stretch that ends at rest there, and the samples after the cut go on with the next
window, planned from where the rail stands at the cut as after a joint move. What is planned up to a
cut depends on nothing beyond the look-ahead; a stretch of up to :data:`WINDOW` + :data:`LOOKAHEAD`
samples is planned at once, as before. The corridor's lower bound on travel runs on through the cuts.
Knots and corridor samples the run has passed go to an unnamed temporary file
(:class:`_Spool`) and are read back only where asked for (the html page's corridor).

**Obstacles.** With a cell, rail positions where the carriage or the robot's base (the shapes
that move with the rail alone) would come closer than the cell's ``min_clearance_mm`` to an
obstacle are taken out of every corridor (:meth:`redundpost.machine.collision.CollisionModel.rail_blocked`).
The arm's own links are not: their pose at a rail position needs the arm's posture there, which
the corridor does not solve; the clearance check and, under ``--rail auto``, the clearance term
see to them.

The CLIK then holds the rail on the plan (a prescribed rail: :mod:`redundpost.solver.rail`):
the arm follows the tool with the paper's loop, its gains K and its Lyapunov report unchanged.
"""

from __future__ import annotations

import hashlib
import math
import pickle
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from redundpost.rotations import atan2, sin_cos
from redundpost import native
from redundpost.cachedir import load_bytes, store_bytes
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
"""The planned rail keeps up to this far inside the corridor (m), where that costs little travel
(:data:`TRAVEL_SLACK`)."""
WRIST_CLEAR = math.radians(10.0)
"""Away from the wrist singularity: |A5| at least this (rad) where any rail position gives it."""
SHOULDER_CLEAR_M = 0.2
"""Away from the shoulder singularity: the wrist centre at least this far from the A1 axis (m)."""
EVERY_S = 0.05
"""The corridor is evaluated on samples about this far apart in time (s; at 250 mm/s the tool moves
12 mm, well inside the clearance), where a joint move begins and ends, and at the last one."""
KNOT_S = EVERY_S / 2
"""The shaped rail's knots are this far apart at most (s)."""
TRAVEL_SLACK = 0.05
"""The narrowed corridor may cost this share of the least travel more (at least TRAVEL_SLACK_M)."""
TRAVEL_SLACK_M = 0.02
"""... and at least this much more travel (m)."""
SUSTAIN_S = 0.25
"""The least-travel rail's speed is measured over windows this long (s)."""
GRID_STEP = math.radians(0.4)
"""A2 x A3 grid of the reach map (rad): 9 mm at the end of the KR 500's 1.3 m upper arm, under a cell."""
WINDOW = 1 << 14
"""A stretch longer than this many corridor samples (about 14 min of motion at EVERY_S) is planned
in windows of at least this many (module docstring, "Windows")."""
LOOKAHEAD = 1 << 12
"""... with this many corridor samples (about 3.4 min) read beyond each window, where it is cut."""
HELD_ROWS = 1 << 15
"""Knots and corridor samples kept in memory before the older ones go to a temporary file."""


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
        Rt = np.ascontiguousarray(np.asarray(T.rotation).T)  # products by element: no BLAS kernel's sums
        self.w_tcp = _rotate(Rt, (w - T.translation)[None])[0]
        self.a6_tcp = _rotate(Rt, (u6 / np.linalg.norm(u6))[None])[0]
        # the arm's plane at home: radial direction from the A1 axis to the wrist centre
        v = w - o1
        vh = v - (v @ self.u1) * self.u1
        self.e_home = vh / np.linalg.norm(vh)
        a1, a5 = arm[0], arm[4]
        self.a5_max = min(abs(a5.lower), abs(a5.upper)) - JOINT_MARGIN * (a5.upper - a5.lower)
        self.a5_full = min(abs(a5.lower), abs(a5.upper))
        span = a1.upper - a1.lower
        self.a1_home, self.a1_lim = float(q[a1.q_index]), (a1.lower + JOINT_MARGIN * span, a1.upper - JOINT_MARGIN * span)
        self.a1_full = (a1.lower, a1.upper)
        self._build(q)

    def _build(self, q: np.ndarray) -> None:
        """Sample A2 x A3 (elbow on the home side) into the cells' reach and forearm angle: the
        map within the ranges less their margins, eroded (``reach``); the relaxed map over the
        full ranges, not eroded, is built from these samples when first needed (:meth:`_relaxed`:
        the strict grid carried on by its step to the ranges' ends, the ends themselves among them)."""
        a2, a3 = self.arm[1], self.arm[2]
        lim = []
        for a in (a2, a3):
            span = a.upper - a.lower
            lim.append((a.lower + JOINT_MARGIN * span, a.upper - JOINT_MARGIN * span))
        g2 = np.arange(lim[0][0], lim[0][1] + 1e-12, GRID_STEP)
        g3 = np.arange(lim[1][0], lim[1][1] + 1e-12, GRID_STEP)
        key = self._cache_key(q, g2, g3)
        built = _cache_load(key)
        if built is None:
            rho, h, a6 = self._wrist(q, np.repeat(g2, len(g3)), np.tile(g3, len(g2)))
            # elbow side: the home posture's side of the stretched arm (the A3 of the largest reach)
            dist = np.hypot(rho, h).reshape(len(g2), len(g3))
            a3_straight = g3[int(np.argmax(dist.mean(axis=0)))]
            side = np.sign(q[a3.q_index] - a3_straight) or 1.0
            keep = np.tile(np.sign(g3 - a3_straight) == side, len(g2))
            rho, h, a6 = rho[keep], h[keep], a6[keep]
            built = (self._cells(rho, h, a6, erode=True), (a3_straight, side, rho, h, a6))
            _cache_store(key, built)
        (self.rho0, self.h0, self.reach, self.alpha), (a3_straight, side, rho, h, a6) = built
        self._strict_samples = (q, g2, g3, a3_straight, side, rho, h, a6)
        self._full: tuple[float, float, np.ndarray, np.ndarray] | None = None
        self._kernel_maps: dict[bool, tuple] = {}  # strict / relaxed: the maps as the corridor kernel reads them

    def _cache_key(self, q: np.ndarray, g2: np.ndarray, g3: np.ndarray) -> str | None:
        """The name of this map's entry in the per-user cache: a digest of everything the map is
        computed from (the packed chain and program frame the batch FK reads, the home posture,
        the grids, the wrist and plane vectors, the cell size, this module's source, the compiled
        library and numpy's version), or None where the FK is not the compiled chain."""
        fk = compiled_fk(self.m)
        if fk.chain is None:
            return None
        digest = hashlib.sha256()
        for part in (fk.chain, fk._Rpw, fk._tpw, self.m.world_T_program.homogeneous, q, g2, g3, self.w_tcp,
                     self.a6_tcp, self.o, self.d, self.u1, self.e_home,
                     np.array([CELL_M, self.rail.q_index, self.arm[1].q_index, self.arm[2].q_index], dtype=float)):
            digest.update(np.ascontiguousarray(part, dtype=np.float64).tobytes())
        for path in (Path(__file__), native.library_path()):
            digest.update(b"\0" if path is None else path.read_bytes())
        digest.update(np.__version__.encode())
        return digest.hexdigest()[:32]

    def _relaxed(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """The relaxed map (rho0, h0 m, reached, alpha rad), built on first use (a plan whose
        corridors are never empty does without it): the strict map's samples and those of its
        grids carried on to the full ranges, on the same elbow side."""
        if self._full is None:
            q, g2, g3, a3_straight, side, rho, h, a6 = self._strict_samples
            a2, a3 = self.arm[1], self.arm[2]
            f2, f3 = _carried(g2, a2.lower, a2.upper), _carried(g3, a3.lower, a3.upper)
            F2, F3 = np.repeat(f2, len(f3)), np.tile(f3, len(f2))
            extra = ~(np.isin(F2, g2) & np.isin(F3, g3)) & (np.sign(F3 - a3_straight) == side)
            xr, xh, xa = self._wrist(q, F2[extra], F3[extra])
            self._full = self._cells(np.concatenate([rho, xr]), np.concatenate([h, xh]),
                                     np.concatenate([a6, xa]), erode=False)
        return self._full

    def _wrist(self, q: np.ndarray, q2: np.ndarray, q3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The wrist centre (rho, h: m) and the A6 axis (world) at the home rail and A1, A2 = q2 and
        A3 = q3 (rad), the wrist as at home (A4 .. A6 = 0)."""
        a2, a3 = self.arm[1], self.arm[2]
        Q = np.repeat(q[None], len(q2), axis=0)
        Q[:, a2.q_index] = q2
        Q[:, a3.q_index] = q3
        # the home rail and A1: wrist centres in world, then in the home plane's coordinates
        w, a6 = self._world_wrist(*compiled_fk(self.m).fk_batch(Q))
        o1 = self.o + q[self.rail.q_index] * self.d
        v = w - o1
        return _dot(v, self.e_home), _dot(v, self.u1), a6

    def _world_wrist(self, p: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The wrist centre (m) and the A6 axis in world of TCP poses ``p`` (n, 3), ``R`` (n, 3, 3)
        in the program frame. The products are written out element by element (no BLAS kernel,
        whose sums the CPU picks at run time), so the map and the corridors have the same bits on
        every machine, and a cached map is the one any machine computes."""
        Tw = self.m.world_T_program
        T = np.asarray(Tw.rotation)
        pw = _rotate(T, p) + Tw.translation
        Rw = np.stack([_rotate(T, R[:, :, j]) for j in range(3)], axis=2)  # Tw R per pose
        return pw + _apply(Rw, self.w_tcp), _apply(Rw, self.a6_tcp)

    def pose_terms(self, p: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the corridor test takes per program-frame pose: the wrist centre along the rail from
        the A1 axis at the rail's zero (m), its horizontal offset square to the rail (n, 3: constant
        in the rail position), its height on the A1 axis (m), and the A6 axis in world (n, 3)."""
        w, a6 = self._world_wrist(p, R)
        v0 = w - self.o
        h = _dot(v0, self.u1)
        vh0 = v0 - h[:, None] * self.u1
        along = _dot(vh0, self.d)
        return along, vh0 - along[:, None] * self.d, h, a6

    def _cells(self, rho: np.ndarray, h: np.ndarray, a6: np.ndarray, erode: bool
               ) -> tuple[float, float, np.ndarray, np.ndarray]:
        """The cells (origin rho0, h0 m; reached; forearm angle alpha rad) of wrist centres (rho, h)
        with A6 axes a6; ``erode``: a cell counts only where its four neighbours are reached too."""
        alpha = atan2(_dot(a6, self.u1), _dot(a6, self.e_home))  # forearm direction in the plane (A5 = 0)
        rho0, h0 = float(rho.min()) - 2 * CELL_M, float(h.min()) - 2 * CELL_M
        i = np.floor((rho - rho0) / CELL_M).astype(np.int64)
        j = np.floor((h - h0) / CELL_M).astype(np.int64)
        shape = (int(i.max()) + 3, int(j.max()) + 3)
        count = np.zeros(shape)
        cs, sn = np.zeros(shape), np.zeros(shape)
        np.add.at(count, (i, j), 1.0)
        s_al, c_al = sin_cos(alpha)
        np.add.at(cs, (i, j), c_al)
        np.add.at(sn, (i, j), s_al)
        reach = count > 0
        if erode:  # a cell counts where it and its four neighbours are reached
            inner = reach.copy()
            inner[1:-1, 1:-1] &= reach[:-2, 1:-1] & reach[2:, 1:-1] & reach[1:-1, :-2] & reach[1:-1, 2:]
            inner[[0, -1], :] = False
            inner[:, [0, -1]] = False
            reach = inner
        return rho0, h0, reach, atan2(sn, cs)

    def _tables(self, relaxed: bool) -> tuple[float, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The strict or relaxed map as the corridor kernel reads it: rho0, h0 (m), the cells
        (for their shape), reached (uint8), cos and sin of the forearm angle (computed once per map)."""
        if relaxed not in self._kernel_maps:
            rho0, h0, cells, alpha = self._relaxed() if relaxed else (self.rho0, self.h0, self.reach, self.alpha)
            self._kernel_maps[relaxed] = (rho0, h0, cells, np.ascontiguousarray(cells, dtype=np.uint8),
                                          np.ascontiguousarray(sin_cos(alpha)[1]), np.ascontiguousarray(sin_cos(alpha)[0]))
        return self._kernel_maps[relaxed]

    def corridor(self, p: np.ndarray, R: np.ndarray, grid: np.ndarray, relaxed: bool = False) -> np.ndarray:
        """Feasible rail positions: (n, len(grid)) bool for program-frame poses p (n, 3), R (n, 3, 3).
        ``relaxed``: the joints' full ranges and the map not eroded (the arm near, but within, its
        ranges and reach; a cell at the reach's edge may hold poses up to a cell beyond it).

        Per pose (numpy): the wrist centre and the A6 axis in the A1 axis' frame at the rail's zero;
        per pose and rail position (compiled, :data:`_corridor`): the reach map's cell, the A5
        angle of the forearm there, the A1 turn, the singularities (module docstring)."""
        rho0, h0, cells, reach, cos_al, sin_al = self._tables(relaxed)
        along, across, h, a6 = self.pose_terms(p, R)
        j = np.floor((h - h0) / CELL_M).astype(np.int64)
        grid = np.ascontiguousarray(grid, dtype=float)
        ok = np.empty((len(p), len(grid)), np.uint8)
        lo, hi = self.a1_full if relaxed else self.a1_lim
        c = np.ascontiguousarray
        _corridor(c(along, dtype=float), c(across, dtype=float), c(j), c(a6, dtype=float), len(p), grid, len(grid),
                  rho0, CELL_M, reach, cos_al, sin_al, cells.shape[0], cells.shape[1],
                  c(self.d, dtype=float), c(self.u1, dtype=float), c(self.e_home, dtype=float),
                  self.a5_full if relaxed else self.a5_max, WRIST_CLEAR, SHOULDER_CLEAR_M, self.a1_home, lo, hi, ok)
        return ok.view(bool)


_corridor = native.function("rp_rail_corridor", None, native.F64, native.F64, native.I64, native.F64, native.INT,
                            native.F64, native.INT, native.DOUBLE, native.DOUBLE, native.U8, native.F64, native.F64,
                            native.INT, native.INT, native.F64, native.F64, native.F64, native.DOUBLE, native.DOUBLE,
                            native.DOUBLE, native.DOUBLE, native.DOUBLE, native.DOUBLE, native.U8)
"""rp_rail_corridor(along, across, jj, a6, n, grid, g, rho0, cell_m, reach, cos_al, sin_al, ni, nj, d, u1,
e_home, a5_lim, wrist_clear, shoulder_clear, a1_home, a1_lo, a1_hi, ok): the corridor of n poses
on g rail positions (redundpost/native/corridor.c; its numpy reference: tests/oracles/railplan.py)."""


def reach_map(m: Machine) -> ReachMap:
    """The machine's :class:`ReachMap`, built once per machine object (every run of a conversion,
    the feed plan's and the default's fallback among them, plans with it) and again where its TCP,
    program frame, home posture or axis ranges changed. Its cells and samples (0.25 s of batch FK
    and numpy on the KR 500) are stored in the per-user cache (:mod:`redundpost.cachedir`, under
    a digest of what they are computed from), so a later run of the same machine loads them."""
    key = (m.tcp_fid, m.world_T_program.homogeneous.tobytes(), np.asarray(m.q_home).tobytes(),
           tuple((a.q_index, a.lower, a.upper) for a in m.axes))
    cached = m.cache.get("reach_map")
    if cached is None or cached[0] != key:
        cached = (key, ReachMap(m))
        m.cache["reach_map"] = cached
    return cached[1]


def _dot(x: np.ndarray, e: np.ndarray) -> np.ndarray:
    """x (n, 3) . e (3,) per row, summed in index order."""
    return x[:, 0] * e[0] + x[:, 1] * e[1] + x[:, 2] * e[2]


def _rotate(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M (3, 3) x_i for the rows x_i of x (n, 3), summed in index order."""
    return np.stack([_dot(x, M[i]) for i in range(3)], axis=1)


def _apply(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A_i x (3,) for the matrices A_i of A (n, 3, 3), summed in index order."""
    return np.stack([A[:, i, 0] * x[0] + A[:, i, 1] * x[1] + A[:, i, 2] * x[2] for i in range(3)], axis=1)


def _cache_load(key: str | None) -> Any:
    """The reach map's cells and samples stored under ``key`` (:meth:`ReachMap._cache_key`), or None
    (none stored, or unreadable: built again)."""
    data = None if key is None else load_bytes("reach", f"{key}.pickle")
    if data is None:
        return None
    try:
        built = pickle.loads(data)
        (rho0, h0, reach, alpha), (a3_straight, side, rho, h, a6) = built
        if not (isinstance(reach, np.ndarray) and isinstance(a6, np.ndarray) and a6.shape == (len(rho), 3)):
            return None
        return built
    except Exception:  # a damaged or foreign file: the map is built again (and stored over it)
        return None


def _cache_store(key: str | None, built: Any) -> None:
    """Store the map under ``key`` (:func:`redundpost.cachedir.store_bytes`: whole, where writable)."""
    if key is not None:
        store_bytes("reach", f"{key}.pickle", pickle.dumps(built, protocol=pickle.HIGHEST_PROTOCOL))


def _carried(g: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """The grid ``g`` (its step GRID_STEP) carried on by its step down to ``lower`` and up to
    ``upper`` (rad), the two ends themselves added."""
    below = g[0] - GRID_STEP * np.arange(1, int((g[0] - lower) / GRID_STEP) + 1)
    above = g[-1] + GRID_STEP * np.arange(1, int((upper - g[-1]) / GRID_STEP) + 1)
    full = np.concatenate([[lower], below[::-1], g, above, [upper]])
    return np.unique(full[(full >= lower) & (full <= upper)])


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


class RailPlan:
    """The planned rail (module docstring), planned stretch by stretch as the solver gets there.

    ``chunks_of(postures)``: the program sampled once more, with the clock and feed caps of the run
    the plan is for; ``postures`` (:class:`~redundpost.path.postures.Postures` or None) is that
    run's, given by :meth:`bind` before the run starts. A stretch ends at a joint move after
    Cartesian motion (the sampler's chunk marked ``then_posture``), whose start is the run's solved
    posture there: the rail stands still at the end of the stretch before, where the plan put it,
    and the stretch after the move is planned only when the solver asks for a time beyond the plan
    so far, by which time the run has resolved the move (its record is what the sampling here
    replays). A program without such moves is one stretch, planned before the first sample is
    solved (an empty corridor stops the run before it solves anything).

    :meth:`at` gives the rail (m) at any time (s): a cubic Hermite curve through the knots of the
    shaped rail (:data:`KNOT_S` apart at most; the slopes of the cubic spline through them, limited
    so the curve never overshoots them: :func:`_slopes`), held beyond them.
    ``bound_travel_m`` / ``travel_m``: the corridor's lower bound on travel and the planned
    rail's, over what is planned so far (the whole program once the run is done)."""

    def __init__(self, chunks_of: Callable[[Any], Iterable[SampleChunk]], m: Machine, share: float,
                 ipo_s: float, file: str = "<input>") -> None:
        self.reach = reach_map(m)
        self.m, self.file, self.rail = m, file, self.reach.rail
        rail = self.rail
        self.grid = np.arange(rail.lower, rail.upper + 0.5 * RAIL_STEP_M, RAIL_STEP_M)
        self.blocked = None
        if m.cell.given:
            from redundpost.machine.collision import CollisionModel

            joint = next(j for j in range(1, m.model.njoints) if m.model.joints[j].idx_q == rail.q_index)
            self.blocked = CollisionModel(m).rail_blocked(joint, rail.q_index, self.grid, m.q_home)
        self.every = max(1, int(round(EVERY_S / ipo_s)))
        self.share = share
        self.acc = share * rail.max_acc
        self.jerk = share * rail.jerk_limit
        self._chunks_of = chunks_of
        self._chunks: Iterator[SampleChunk] | None = None
        self._done = False
        self._run: tuple[int, int] | None = None  # the corridor run of the last corridor sample
        self._knots = _Spool(3)  # (t s, r m, dr/dt m/s)
        self._corridor = _Spool(3)  # (t s, lo m, hi m)
        self._pending: list[list] | None = None  # the samples after a window's cut, for the next window
        self._continues = False  # the last window was cut inside its stretch: the next one goes on from it
        # where the corridor's least-travel rail stands at the last sample planned (m), or, where
        # it has not moved yet in the stretch, the running intersection of its corridors (m, m)
        self._bound_last: float | tuple[float, float] = 0.0
        self.bound_travel_m = 0.0
        self.travel_m = 0.0
        self.relaxed: list[tuple[int, float]] = []  # (line, t s) of corridor samples with the margins relaxed

    def relaxed_note(self) -> str | None:
        """The warning where the plan relaxed the margins (None where it did not): the first line
        and how many corridor samples."""
        if not self.relaxed:
            return None
        lines = sorted({line for line, _ in self.relaxed})
        where = f"line {lines[0]}" if len(lines) == 1 else f"lines {lines[0]} .. {lines[-1]}"
        return (f"{self.file}:{lines[0]}: --rail plan: no rail position reaches the pose with the arm "
                f"{JOINT_MARGIN * 100:g} % inside its joint ranges on {where}: the plan relaxes the margins "
                f"there ({len(self.relaxed)} corridor samples; the arm near, but within, its ranges and reach)")

    def bind(self, postures: Any) -> None:
        """Sample the program with the run's ``postures`` (before the run's first solve)."""
        if self._chunks is None:
            self._chunks = iter(self._chunks_of(postures))

    @property
    def t(self) -> np.ndarray:
        """The knots' times (s), at least the first stretch's."""
        return self._arrays()[0]

    @property
    def r(self) -> np.ndarray:
        """The rail at the knots (m), at least the first stretch's."""
        return self._arrays()[1]

    def corridor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The corridor at its samples so far: times (s), lowest and highest rail position (m) that
        reaches the pose (a joint move: the rail where it puts it)."""
        if not self._corridor:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        return tuple(np.ascontiguousarray(col) for col in self._corridor.all().T)  # type: ignore[return-value]

    def at(self, t: np.ndarray) -> np.ndarray:
        """The planned rail at times ``t`` (s), planning the stretches up to the latest of them."""
        t = np.asarray(t, dtype=float)
        if not len(t):
            return np.zeros(0)
        latest, earliest = float(np.max(t)), float(np.min(t))
        while not self._done and (not self._knots or latest > float(self._knots.last()[0])):
            self._extend()
        if not self._knots:
            tk, rk, vk = self._arrays()
        else:  # the knots held in memory, unless a time before them is asked (then all of them)
            rows = self._knots.held()
            tk, rk, vk = (rows if earliest >= rows[0, 0] else self._knots.all()).T
        out = _hermite(tk, rk, vk, t)
        self._knots.spill(before=earliest)  # the run has passed the knots before these times
        return out

    def finish(self) -> "RailPlan":
        """Plan the rest of the program (every joint move in it resolved); ``self``."""
        while not self._done:
            self._extend()
        return self

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self._knots and not self._done:
            self._extend()
        if not self._knots:
            return np.zeros(1), np.array([self.rail.home]), np.zeros(1)
        return tuple(np.ascontiguousarray(col) for col in self._knots.all().T)  # type: ignore[return-value]

    def _extend(self) -> None:
        """Plan the next stretch (the samples up to the next joint move after Cartesian motion), or
        of a long one its next window (module docstring, "Windows")."""
        if self._chunks is None:
            self.bind(None)
        assert self._chunks is not None
        cols: list[list] = self._pending or [[], [], [], [], [], []]  # t, lo, hi, held, rest, relaxed
        self._pending = None
        count, check = sum(len(c) for c in cols[0]), WINDOW + LOOKAHEAD
        cut = None
        while True:
            chunk = next(self._chunks, None)
            if chunk is None:
                self._done = True
                break
            pieces = len(cols[0])
            self._corridor_of(chunk, cols)
            if chunk.then_posture:
                break
            count += sum(len(c) for c in cols[0][pieces:])
            if count >= check:  # a window and its look-ahead: cut where the rail can stand still
                cols = [[np.concatenate(c)] for c in cols]
                held, relaxed = cols[3][0].astype(bool), cols[5][0].astype(bool)
                cut = _cut(cols[0][0], cols[1][0], cols[2][0], held, relaxed, WINDOW, self._rest_span())
                if cut is not None:
                    break
                check = count + LOOKAHEAD  # nowhere to stand still yet: read on
        if not cols[0] or not sum(len(c) for c in cols[0]):
            return
        t, lo, hi = (np.concatenate(c) for c in cols[:3])
        held, rest, relaxed = (np.concatenate(c).astype(bool) for c in cols[3:])
        if cut is not None:  # the samples after the cut go to the next window, their rests found again there
            self._pending = [[a[cut + 1:]] for a in (t, lo, hi, held, rest, relaxed)]
        rest = rest | _rest_around(lo, hi, relaxed, held)  # over the look-ahead too
        if cut is not None:
            t, lo, hi, held, rest = t[:cut + 1], lo[:cut + 1], hi[:cut + 1], held[:cut + 1], rest[:cut + 1]
        self._corridor.append(t, lo, hi)
        self._corridor.spill()
        joined = bool(self._knots)
        free = not joined and not held.any()  # the bound's start not fixed yet: the running intersection
        if joined:  # from where the rail stands at the end of the plan so far (at rest there)
            t0, r0 = (float(x) for x in self._knots.last()[:2])
            t, lo, hi = np.concatenate([[t0], t]), np.concatenate([[r0], lo]), np.concatenate([[r0], hi])
            held, rest = np.concatenate([[True], held]), np.concatenate([[True], rest])
        carried = self._bound_last if self._continues else None
        pieces, bound = self._plan(t, lo, hi, held, rest, carried)
        self._continues = cut is not None
        tk, rk, vk = (np.concatenate(col) for col in zip(*pieces))
        if joined:  # the join's own knot is the plan's last one already
            tk, rk, vk = tk[1:], rk[1:], vk[1:]
        if len(tk):
            previous = [self._knots.last()[1:2]] if self._knots else []
            self.travel_m += float(np.abs(np.diff(np.concatenate(previous + [rk]))).sum())
            self._knots.append(tk, rk, vk)
        self.bound_travel_m += float(np.abs(np.diff(bound)).sum())
        self._bound_last = float(bound[-1])
        if cut is not None and (free or (isinstance(carried, tuple) and not held[1:].any())):
            a, b, broken = _running(lo[1:] if joined else lo, hi[1:] if joined else hi,
                                    carried if isinstance(carried, tuple) else None)
            if not broken:  # the least-travel rail has not had to move: where it starts is still open
                self._bound_last = (a, b)

    def _rest_span(self) -> float:
        """How long the rail must be able to stand still about a window's cut (s): both windows'
        rest windows at the longest averaging time the shaping may take (the rail's share of its
        speed), two knots each."""
        v_max = self.share * self.rail.max_speed
        T = max(2.0 * v_max / self.acc, 2.0 * self.acc / self.jerk)
        return 2.0 * (T + 3 * KNOT_S)

    def _corridor_of(self, chunk: SampleChunk, cols: list[list]) -> None:
        """The corridor at the chunk's corridor samples, appended to ``cols`` (t, lo, hi, held, rest)."""
        n = len(chunk.t)
        if not n:
            return
        pick = (chunk.index0 + np.arange(n)) % self.every == 0
        pick[-1] = True
        cartesian = np.ones(n, bool) if chunk.q is None else ~np.isfinite(chunk.q[:, 0])
        if chunk.q is not None:  # both sides of where a joint move ends or begins, exactly
            change = np.flatnonzero(cartesian[1:] != cartesian[:-1])
            pick[change] = pick[change + 1] = True
        # the tool at rest (a dwell, a stop junction, an M0/M1/M6 the time law stops at, the start)
        omega = chunk.omega if len(chunk.omega) == n else np.zeros(n)
        still = cartesian & (chunk.v == 0.0) & (omega == 0.0)
        edges = np.flatnonzero(np.diff(np.concatenate([[False], still, [False]]).astype(np.int8)))
        pick[edges[0::2]] = True  # the first and the last sample of each run of rest
        pick[edges[1::2] - 1] = True
        idx = np.flatnonzero(pick)
        joint = ~cartesian[idx]
        ok = self.reach.corridor(chunk.p[idx], chunk.R[idx], self.grid)
        if self.blocked is not None:
            ok &= ~self.blocked[None, :]
        # an empty corridor: the arm near, but within, its ranges and reach (the margins relaxed)
        tight = np.flatnonzero(~ok.any(axis=1) & ~joint)
        reachable = np.ones(len(idx), bool)
        relaxed = np.zeros(len(idx), bool)
        if len(tight):
            loose = self.reach.corridor(chunk.p[idx[tight]], chunk.R[idx[tight]], self.grid, relaxed=True)
            reachable[tight] = loose.any(axis=1)
            if self.blocked is not None:
                loose &= ~self.blocked[None, :]
            ok[tight] = loose
            relaxed[tight] = ok[tight].any(axis=1)
            for k in np.flatnonzero(relaxed).tolist():
                self.relaxed.append((int(chunk.line[idx[k]]), float(chunk.t[idx[k]])))
        j = self.rail.q_index
        lo, hi = np.empty(len(idx)), np.empty(len(idx))
        # every row's connected runs at once: row k's are first[span[k]:span[k + 1]] .. last[...]
        edge = np.diff(np.pad(ok.astype(np.int8), ((0, 0), (1, 1))), axis=1)
        rows_of, first = np.nonzero(edge == 1)
        last = np.nonzero(edge == -1)[1] - 1
        span = np.concatenate([[0], np.cumsum(np.bincount(rows_of, minlength=len(idx)))]).tolist()
        first, last = first.tolist(), last.tolist()
        for k in range(len(idx)):
            if joint[k]:  # exactly where the move puts the rail
                lo[k] = hi[k] = float(chunk.q[idx[k], j])
                at = np.abs(self.grid - lo[k]) <= 0.5 * RAIL_STEP_M
                runs = _runs(at)
                self._run = runs[0] if runs else self._run
                continue
            runs = list(zip(first[span[k]:span[k + 1]], last[span[k]:span[k + 1]]))
            if not runs:
                i = idx[k]
                why = ("every rail position that reaches this pose brings the carriage or the base within "
                       f"{self.m.cell.min_clearance_mm:g} mm of an obstacle" if reachable[k] else
                       "no rail position reaches this pose with the arm within its ranges")
                raise SolverError(f"--rail plan: {why} (position {np.round(chunk.p[i] * 1000, 1).tolist()} mm)",
                                  line=int(chunk.line[i]), t=float(chunk.t[i]), file=self.file)
            self._run = run = runs[0] if len(runs) == 1 else _pick(runs, self._run)
            lo[k], hi[k] = self.grid[run[0]], self.grid[run[1]]
        for col, values in zip(cols, (chunk.t[idx].astype(float), lo, hi, joint, still[idx], relaxed)):
            col.append(values)

    def _plan(self, t: np.ndarray, lo: np.ndarray, hi: np.ndarray, held: np.ndarray, rest: np.ndarray,
              lazy_from: float | tuple[float, float] | None = None
              ) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray]:
        """Knot pieces (t, r, dr/dt) of a stretch's corridor samples, in order, and the corridor's
        least-travel rail at them. Held samples (joint moves) are knots at their rail value; each
        run of free samples is shaped from where the sample before it left the rail (the program's
        start: :func:`_free_start`), at rest at its ends and its rest samples. ``lazy_from``: the
        window before was cut inside the stretch (its knot is the first sample here), and the
        least-travel rail goes on from its value there (m), not from the planned rail, or, where it
        has not moved yet, from the running intersection of the corridors so far (lo, hi m)."""
        n = len(t)
        pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        bound = lo.copy()
        i = 0
        while i < n:
            if held[i]:
                pieces.append((t[i:i + 1], lo[i:i + 1], np.zeros(1)))
                i += 1
                continue
            b = i
            while b < n and not held[b]:
                b += 1
            start = float(lo[i - 1]) if i > 0 else None
            if lazy_from is not None and i == 1:  # the window before's least-travel rail goes on
                bound[i:b] = _lazy(lo[i:b], hi[i:b], None, None, lazy_from) if isinstance(lazy_from, tuple) \
                    else _lazy(lo[i:b], hi[i:b], lazy_from)
                bound[0] = bound[1] if isinstance(lazy_from, tuple) else lazy_from
            else:
                bound[i:b] = _lazy(lo[i:b], hi[i:b], start)
            first = i - 1
            if start is None:  # the program's start: where the whole stretch's least travel can begin
                start, first = _free_start(*_narrowed(lo[i:b], hi[i:b], None, None), self.rail.home), i
                pieces.append((t[i:i + 1], np.array([start]), np.zeros(1)))
            at_rest = rest[first:b].copy()
            at_rest[[0, -1]] = True
            if b - first > 1:
                u, ru, vu = self._segment(t[first:b], lo[first:b], hi[first:b], start, at_rest)
                pieces.append((u[1:], ru[1:], vu[1:]))
            i = b
        return pieces, bound

    def _segment(self, t: np.ndarray, lo: np.ndarray, hi: np.ndarray, start: float, rest: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The shaped rail of one run of free samples (module docstring, "Shaping"): knots (t s,
        r m, dr/dt m/s) from t[0] to t[-1], from ``start`` (m), at rest at the samples of ``rest``
        (the ends among them)."""
        ilo, ihi = _narrowed(lo, hi, start, None)
        flo, fhi = lo.copy(), hi.copy()
        flo[0] = fhi[0] = start
        v_max = self.share * self.rail.max_speed
        speed = min(max(_sustained_speed(t, _lazy(ilo, ihi, start)), 1e-3), v_max)
        count = max(2, int(math.ceil((t[-1] - t[0]) / KNOT_S - 1e-9)) + 1)
        u = np.linspace(t[0], t[-1], count)
        du = (t[-1] - t[0]) / (count - 1)
        while True:
            T = max(2.0 * speed / self.acc, 2.0 * self.acc / self.jerk)
            width = int(math.ceil(T / du - 1e-9)) if du > 0 else 0
            hold = (width + 2) * du  # the averages reach ``width`` knots; two more at rest
            plo, phi = ilo.copy(), ihi.copy()
            for c0, c1, ta, tb in _rest_windows(t, rest, hold):
                _pinch(plo, phi, flo, fhi, t, c0, c1, ta, tb)
            pinched = plo.copy(), phi.copy()
            if _within_speed(plo, phi, t, speed, start):
                break
            if speed >= v_max:  # not even at the rail's share of its speed: the rests as they fit
                plo, phi = pinched
                break
            speed = min(1.5 * speed, v_max)
        lazy = _lazy(plo, phi, start)
        ru = np.interp(u, t, lazy)
        if width >= 2 and not np.all(ru == ru[0]):
            for _ in range(2):
                ru = _box(ru, width)
        if ru[0] != start:  # a rest window the corridor did not allow: no jump
            ru += (start - ru[0]) * _fade(u, t[0], T)
        ru = np.clip(ru, np.interp(u, t, lo), np.interp(u, t, hi))
        ru[0] = start
        return u, ru, _slopes(u, ru)


class _Spool:
    """Rows of float64 columns in time order (column 0 the time, s): the latest pieces in memory,
    the older ones, once more than :data:`HELD_ROWS` rows are held, in an unnamed temporary file
    (the operating system's page cache, not the process' memory), read back only where all rows
    are asked for. The last piece stays in memory."""

    def __init__(self, width: int) -> None:
        self.width = width
        self._pieces: list[np.ndarray] = []  # (n, width) in memory
        self._rows = 0  # rows in memory
        self._filed = 0  # rows in the file, before those in memory
        self._file: Any = None
        self._joined: np.ndarray | None = None

    def __bool__(self) -> bool:
        return self._rows + self._filed > 0

    def append(self, *cols: np.ndarray) -> None:
        piece = np.column_stack([np.asarray(c, dtype=float) for c in cols])
        if len(piece):
            self._pieces.append(piece)
            self._rows += len(piece)
            self._joined = None

    def last(self) -> np.ndarray:
        """The last row."""
        return self._pieces[-1][-1]

    def held(self) -> np.ndarray:
        """The rows in memory (n, width), joined once per change."""
        if self._joined is None:
            self._joined = self._pieces[0] if len(self._pieces) == 1 else np.concatenate(self._pieces)
        return self._joined

    def all(self) -> np.ndarray:
        """Every row: the file's, then those in memory."""
        held = self.held() if self._pieces else np.zeros((0, self.width))
        if not self._filed:
            return held
        self._file.seek(0)
        filed = np.frombuffer(self._file.read(self._filed * self.width * 8), dtype=np.float64)
        return np.concatenate([filed.reshape(-1, self.width), held])

    def spill(self, before: float = math.inf) -> None:
        """While more than HELD_ROWS rows are in memory, the first piece to the file if all its
        times are before ``before`` (s), never the last piece."""
        moved = False
        while self._rows > HELD_ROWS and len(self._pieces) > 1 and self._pieces[0][-1, 0] < before:
            if self._file is None:
                self._file = tempfile.TemporaryFile()
            first = self._pieces.pop(0)
            self._file.seek(self._filed * self.width * 8)
            self._file.write(np.ascontiguousarray(first).tobytes())
            self._filed += len(first)
            self._rows -= len(first)
            moved = True
        if moved:
            self._joined = None


def _cut(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, held: np.ndarray, relaxed: np.ndarray, first: int,
         span_s: float) -> int | None:
    """Where to cut a window (module docstring, "Windows"), from sample ``first`` on: in the longest
    run over which the least-travel rail through the corridors from ``first`` on (m: lo, hi) keeps
    one value, if it lasts at least ``span_s`` (s), the sample nearest its middle in time, at least
    ``span_s / 2`` from both of its ends, neither held nor relaxed nor next to such a sample (the
    rail rests there, as the two windows' rest windows have it, and the corridors allow it over
    that time); else None."""
    if len(t) - first < 3:
        return None
    bad = held | relaxed
    bad = bad | np.concatenate([[False], bad[:-1]]) | np.concatenate([bad[1:], [False]])
    tt = t[first:]
    still = _lazy(lo[first:], hi[first:])
    edges = np.flatnonzero(still[1:] != still[:-1]) + 1
    starts, ends = np.concatenate([[0], edges]), np.concatenate([edges - 1, [len(still) - 1]])
    for k in np.argsort(-(tt[ends] - tt[starts]), kind="stable").tolist():
        a, b = int(starts[k]), int(ends[k])
        if tt[b] - tt[a] < span_s:
            return None
        mid = 0.5 * (tt[a] + tt[b])
        inner = np.arange(a, b + 1)
        inner = inner[(tt[inner] - tt[a] >= 0.5 * span_s) & (tt[b] - tt[inner] >= 0.5 * span_s)
                      & ~bad[first + inner] & (first + inner < len(t) - 1)]
        if len(inner):
            return first + int(inner[np.argmin(np.abs(tt[inner] - mid))])
    return None


def plan_rail(chunks: Iterable[SampleChunk], m: Machine, share: float, ipo_s: float,
              file: str = "<input>", postures: Any = None) -> RailPlan:
    """The whole rail plan of a sampled program at once (module docstring); ``share`` of the
    rail's acceleration and jerk the plan may use (the null-space share)."""
    plan = RailPlan(lambda _: chunks, m, share, ipo_s, file)
    plan.bind(postures)
    return plan.finish()


def _rest_around(lo: np.ndarray, hi: np.ndarray, relaxed: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Where the rail rests about each run of corridor samples with the margins relaxed (m: lo,
    hi): those corridors are too narrow to keep the plan off their edges (the arm near its ranges
    takes the motion, as at the stroke's end), so the rail stands still through the run at their
    intersection, and on either side up to the nearest sample whose corridor holds the
    intersection so far with CLEARANCE_M to spare (the rail's shaping rounds its corners inside
    that), as long as the intersection is not empty."""
    rest = np.zeros(len(lo), bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[False], relaxed, [False]]).astype(np.int8)))
    for c0, c1 in zip(edges[0::2].tolist(), (edges[1::2] - 1).tolist()):
        a, b = float(lo[c0:c1 + 1].max()), float(hi[c0:c1 + 1].min())
        if a > b:  # the corridor moves through the run: no one place to rest at
            continue
        rest[c0:c1 + 1] = True
        for order in (range(c0 - 1, -1, -1), range(c1 + 1, len(lo))):
            for k in order:
                na, nb = max(a, float(lo[k])), min(b, float(hi[k]))
                if held[k] or na > nb:
                    break
                rest[k] = True
                a, b = na, nb
                if lo[k] <= a - CLEARANCE_M or hi[k] >= b + CLEARANCE_M:
                    break
    return rest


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


def _running(lo: np.ndarray, hi: np.ndarray, within: tuple[float, float] | None = None
             ) -> tuple[float, float, bool]:
    """The running intersection of the intervals [lo, hi] from the first on (from ``within``, the
    intersection of the intervals before these, where given), up to the first interval that
    would empty it: (its ends m, whether one did)."""
    if within is None:
        a, b = lo[0], hi[0]
        lo, hi = lo[1:], hi[1:]
    else:
        a, b = within
    for x, y in zip(lo.tolist(), hi.tolist()):
        if max(a, x) > min(b, y):
            return float(a), float(b), True
        a, b = max(a, x), min(b, y)
    return float(a), float(b), False


def _lazy(lo: np.ndarray, hi: np.ndarray, start: float | None = None, prefer: float | None = None,
          within: tuple[float, float] | None = None) -> np.ndarray:
    """The least-travel rail through [lo, hi], clipped into each interval in turn: from ``start``
    (m), or from ``prefer`` (m: the machine's home rail) where it lies in the running intersection
    of the intervals from the first on (from ``within``, that of the intervals before these:
    :func:`_running`), else from that intersection's middle."""
    if start is None:
        a, b, _ = _running(lo, hi, within)
        start = prefer if prefer is not None and a <= prefer <= b else 0.5 * (a + b)
    out = []
    prev = start
    for x, y in zip(lo.tolist(), hi.tolist()):  # plain floats: a tenth of numpy scalars' cost
        prev = min(max(prev, x), y)
        out.append(prev)
    return np.array(out, dtype=float)


def _free_start(lo: np.ndarray, hi: np.ndarray, home: float) -> float:
    """Where the rail starts a stretch with no joint move before it (``lo``/``hi``: its narrowed
    corridors): in the running intersection of its corridors from the first on (from anywhere in
    it the least travel is the same), at the machine's home rail where that lies in it kept
    CLEARANCE_M off its edges as far as it allows, else the nearest such point."""
    a, b = lo[0], hi[0]
    for x, y in zip(lo[1:].tolist(), hi[1:].tolist()):
        if max(a, x) > min(b, y):
            break
        a, b = max(a, x), min(b, y)
    c = min(CLEARANCE_M, 0.5 * (b - a))
    return float(min(max(home, a + c), b - c))


def _narrowed(lo: np.ndarray, hi: np.ndarray, start: float | None, home: float | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """The corridor narrowed by the largest of CLEARANCE_M, its half, quarter, eighth (0 at last)
    whose least-travel rail travels at most TRAVEL_SLACK (share, at least TRAVEL_SLACK_M m) more
    than the full corridor's: off the corridor's edges where that costs little travel. Where a
    corridor is narrower than twice the margin, its middle."""
    least = float(np.abs(np.diff(_lazy(lo, hi, start, home))).sum())
    for c in (CLEARANCE_M, CLEARANCE_M / 2, CLEARANCE_M / 4, CLEARANCE_M / 8, 0.0):
        ilo, ihi = lo + c, hi - c
        narrow = ilo > ihi
        mid = 0.5 * (lo + hi)
        ilo[narrow], ihi[narrow] = mid[narrow], mid[narrow]
        if start is not None:
            ilo[0] = ihi[0] = start
        travel = float(np.abs(np.diff(_lazy(ilo, ihi, start, home))).sum())
        if travel <= least + max(TRAVEL_SLACK * least, TRAVEL_SLACK_M):
            return ilo, ihi
    return ilo, ihi


def _rest_windows(t: np.ndarray, rest: np.ndarray, hold: float) -> list[tuple[int, int, float, float]]:
    """The windows the rail stands still in: each run of rest samples (first and last index c0,
    c1) widened by ``hold`` (s) on both sides (times ta, tb), overlapping ones merged."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], rest, [False]]).astype(np.int8)))
    out: list[tuple[int, int, float, float]] = []
    for c0, c1 in zip(edges[0::2].tolist(), (edges[1::2] - 1).tolist()):
        ta, tb = float(t[c0]) - hold, float(t[c1]) + hold
        if out and ta <= out[-1][3]:
            out[-1] = (out[-1][0], c1, out[-1][2], tb)
        else:
            out.append((c0, c1, ta, tb))
    return out


def _pinch(lo: np.ndarray, hi: np.ndarray, full_lo: np.ndarray, full_hi: np.ndarray, t: np.ndarray,
           c0: int, c1: int, ta: float, tb: float) -> None:
    """Narrow the corridors of the samples in [ta, tb] (s) to their intersection, so the rail
    stands still there: of the narrowed corridors ``lo``/``hi``, else of the full ones
    ``full_lo``/``full_hi`` kept off their edges by up to CLEARANCE_M; shortening the window
    towards its rest samples c0 .. c1 until there is one."""
    for _ in range(24):
        # the samples in [ta, tb] and c0 .. c1, in order (np.union1d's result, without the numpy.ma
        # import its unique costs a start)
        i = np.arange(len(t))
        idx = np.flatnonzero(((t >= ta) & (t <= tb)) | ((i >= c0) & (i <= c1)))
        a, b = float(lo[idx].max()), float(hi[idx].min())
        if a <= b:
            lo[idx], hi[idx] = a, b
            return
        a, b = float(full_lo[idx].max()), float(full_hi[idx].min())
        if a <= b:
            c = min(CLEARANCE_M, 0.5 * (b - a))
            lo[idx], hi[idx] = a + c, b - c
            return
        if len(idx) <= c1 - c0 + 1:
            return
        ta, tb = t[c0] - 0.75 * (t[c0] - ta), t[c1] + 0.75 * (tb - t[c1])


def _sustained_speed(t: np.ndarray, r: np.ndarray) -> float:
    """The rail's peak speed (m/s) over windows of SUSTAIN_S (the corridor's steps of one grid
    cell averaged out)."""
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    u = np.arange(t[0], t[-1] + SUSTAIN_S, SUSTAIN_S)
    return float(np.max(np.abs(np.diff(np.interp(u, t, r))), initial=0.0) / SUSTAIN_S)


def _within_speed(lo: np.ndarray, hi: np.ndarray, t: np.ndarray, speed: float, start: float | None) -> bool:
    """Narrow ``lo``/``hi`` in place to where a rail moving at most ``speed`` (m/s) can still
    reach every later corridor (a backward pass); whether that leaves every corridor (and the
    start) non-empty. Then the least-travel rail through them (:func:`_lazy`) moves at most
    ``speed``: from inside one narrowed corridor the next lies within ``speed * dt``."""
    dt = np.diff(t)
    for i in range(len(lo) - 2, -1, -1):
        lo[i] = max(lo[i], lo[i + 1] - speed * dt[i])
        hi[i] = min(hi[i], hi[i + 1] + speed * dt[i])
        if lo[i] > hi[i]:
            return False
    return start is None or lo[0] <= start <= hi[0]


def _box(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` points, the ends held (the rail at rest beyond)."""
    half = width // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(width - half, x[-1])])
    c = np.concatenate([[0.0], np.cumsum(padded)])
    return (c[width:width + len(x)] - c[:len(x)]) / width


def _fade(u: np.ndarray, t0: float, T: float) -> np.ndarray:
    """1 at t0 falling to 0 at t0 + T, with zero slope at both (a smoothstep; 0 after)."""
    if T <= 0:
        return (u == t0).astype(float)
    x = np.clip((u - t0) / T, 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def _clamped_spline_slopes(u: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The slopes at the interior knots of the cubic spline through (u, r) with zero slope at both
    ends: the tridiagonal system of its continuous second derivative,
    ``h_i m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_{i-1} m_{i+1} = 3 (h_i d_{i-1} + h_{i-1} d_i)``
    (``h`` the knot steps, ``d`` the secants, ``m_0 = m_n = 0``), by the Thomas algorithm (the
    matrix is diagonally dominant: no pivoting needed)."""
    h = np.diff(u)
    d = np.diff(r) / h
    n = len(u) - 2  # interior knots
    lower, diag, upper = h[1:], 2.0 * (h[:-1] + h[1:]), h[:-1]
    rhs = 3.0 * (h[1:] * d[:-1] + h[:-1] * d[1:])
    c, g = np.empty(n), np.empty(n)
    c[0], g[0] = upper[0] / diag[0], rhs[0] / diag[0]
    for i in range(1, n):
        w = diag[i] - lower[i] * c[i - 1]
        c[i] = upper[i] / w
        g[i] = (rhs[i] - lower[i] * g[i - 1]) / w
    m = np.empty(n)
    m[-1] = g[-1]
    for i in range(n - 2, -1, -1):
        m[i] = g[i] - c[i] * m[i + 1]
    return m


def _slopes(u: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Slopes at the knots (u, r) for the Hermite curve through them: those of the cubic spline at
    rest at both ends (zero slope; continuous in acceleration), limited so the curve never
    overshoots the knots (0 where the rail turns or rests, at most three times either secant:
    Hyman's filter of the Fritsch-Carlson condition)."""
    m = np.zeros(len(u))
    if len(u) < 3:
        return m
    spline = _clamped_spline_slopes(u, r)
    d = np.diff(r) / np.diff(u)
    limit = 3.0 * np.minimum(np.abs(d[:-1]), np.abs(d[1:]))
    m[1:-1] = np.where(d[:-1] * d[1:] > 0, np.sign(spline) * np.minimum(np.abs(spline), limit), 0.0)
    m[1:-1] = np.where(np.sign(spline) == np.sign(d[1:]), m[1:-1], 0.0)
    return m


def _hermite(tk: np.ndarray, rk: np.ndarray, vk: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The cubic Hermite curve through knots (tk, rk) with slopes vk at times t, held beyond."""
    if len(tk) == 1:
        return np.full(len(t), float(rk[0]))
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
    h = tk[i + 1] - tk[i]
    s = np.clip((t - tk[i]) / h, 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    # r_i + (r_i+1 - r_i) h01 + h (v_i h10 + v_i+1 h11): exactly r_i where the rail rests
    return rk[i] + (rk[i + 1] - rk[i]) * (3 * s2 - 2 * s3) + h * (vk[i] * (s3 - 2 * s2 + s) + vk[i + 1] * (s3 - s2))
