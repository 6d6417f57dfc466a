"""The machine's collision model: its links' ``<collision>`` shapes, the cell's obstacles, distances.

The links' shapes come from the URDF through Pinocchio (``buildGeomFromUrdf(model, urdf,
COLLISION)``), so a user's URDF with its own meshes is read the same way as the built-in
primitives; the obstacles of the machine's :class:`~redundpost.machine.cell.Cell` are coal shapes
fixed in the world (``frame = "program"``: placed by the machine's program frame). Distances are
closed form where both shapes are capsules or boxes (below), coal's otherwise (``coal.distance``;
``hppfcl`` under Pinocchio 3.3's name).

Pairs checked: two links that do not move together (not on the same joint) and are not adjacent
(a link and the nearest link with shapes up the URDF tree: a link without shapes, like the KR 500's
zero-length ``link_4``, is skipped over), every moving link against every obstacle, minus the
``exclude_pairs`` of the cell and the machine.

Cost (``native/clearance.c``, rp_clearance_scan, one pass per chunk): each shape is covered by
capsules (a sphere's centre, a cylinder's axis, a disc's chords, a box's strips along its longest
axis; a cylinder with a sphere of its radius on each end face, as URDFs write capsules, is that
capsule), a box is its own bound; a pair's bound is the smallest distance of a capsule of the one to
a capsule (closed form) or box (closed form; two boxes: their separating axes) of the other, and
*is* the pair's distance where both shapes are their capsules or boxes (a cylinder: where the
closest point is not on an end cap) and they are apart. Distances are 1-Lipschitz in the joints'
motion: no pair's distance changes by more than sum_q |dq_q| L_q between two samples
(:meth:`CollisionModel._levers`), so a bound at one sample bounds the pair at the next ones by
itself less the joints' travel since, times L. A line's smallest distance is then found by branch
and bound over its pairs and samples: the previous line's closest pair first, then every pair
whose carried bound is under the best so far, its samples bisected down to a few where the bound
of a half is under the best. Only bounds that are not distances (contact, end caps, discs, meshes,
box pairs) and are under a line's best go to coal, in the order of their bounds. The result is the
exact minimum all the same (to :data:`BOUND_TOL_M`), measured at a few samples per pair and line
(``benchmarks/collision.py`` has the figures).
Everything here is SI (m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

try:
    import coal
except ImportError:  # Pinocchio 3.3 ships the same library as hppfcl
    import hppfcl as coal  # type: ignore[no-redef]

from redundpost import native
from redundpost.errors import MachineError
from redundpost.machine.cell import Cell, CellError, Obstacle
from redundpost.machine.reading import stderr_silenced

Transform = getattr(coal, "Transform3s", None) or getattr(coal, "Transform3f")
GJK_TOL = 1e-9
"""Tolerance of coal's GJK and EPA (relative to the shapes' sizes, about metres here)."""
BOUND_TOL_M = 1e-7
"""A bound within this of the best distance found cannot beat it by a written digit (the report
writes clearances to 1 um): the branch and bound stops there."""


@dataclass(frozen=True)
class Clearance:
    """The smallest distance (m; <= 0: contact) over a set of samples, its pair and where."""

    distance_m: float
    pair: tuple[str, str]
    index: int  # the sample (in the samples given)


@dataclass(frozen=True)
class _Shape:
    body: str  # URDF link or obstacle name
    geometry: object  # coal.CollisionGeometry
    joint: int  # Pinocchio joint it moves with (0: fixed in the world)
    R: np.ndarray  # placement in the joint's frame
    p: np.ndarray
    capsules: tuple[tuple[np.ndarray, np.ndarray, float, float], ...]  # covering capsules: a, b (joint frame), radius, kind


class CollisionModel:
    """The machine's shapes and its cell's obstacles, the pairs to check, and their distances."""

    def __init__(self, machine, cell: Cell | None = None) -> None:  # machine: redundpost.machine.model.Machine
        self.m = machine
        self.cell = cell if cell is not None else (machine.cell or Cell())
        model = machine.model
        self.model = model
        self.shapes: list[_Shape] = []
        self._boxes: list[list[float]] = []  # box shapes: joint, rotation, centre, half extents
        gm = _geometry_model(model, Path(machine.urdf_path))
        link_of: dict[int, str] = {}
        for g in gm.geometryObjects:
            body = model.frames[g.parentFrame].name
            link_of[g.parentFrame] = body
            self._add(body, g.geometry, g.parentJoint, g.placement)
        links = set(link_of.values())
        self._end_spheres: set[int] = set()  # spheres that close a capped cylinder (the capsule holds them)
        self.shapes = [self._capsule_of_capped(i) for i in range(len(self.shapes))]
        parent = {body: _geometric_parent(model, fid, set(link_of)) for fid, body in link_of.items()}
        for ob in self.cell.obstacles:
            if ob.name in links or model.existFrame(ob.name):
                raise CellError(f"obstacle {ob.name!r}: a link of the machine has that name", ob.file, ob.line)
            self._add(ob.name, _obstacle_geometry(ob), 0, obstacle_pose(machine, ob))
        # what coal measures: a capped cylinder as the capsule it closes (the scan's exact distance)
        self._measured = [coal.Capsule(float(s.geometry.radius), 2.0 * float(s.geometry.halfLength))
                          if isinstance(s.geometry, coal.Cylinder) and s.capsules[0][3] == CAPSULE_IS_SHAPE
                          else s.geometry for s in self.shapes]
        names = links | {o.name for o in self.cell.obstacles}
        excluded = set()
        for a, b in self.cell.exclude_pairs:
            for n in (a, b):
                if n not in names:
                    raise CellError(f"exclude_pairs: no link with collision shapes or obstacle named {n!r} "
                                    f"(known: {', '.join(sorted(names))})", self.cell.file or str(machine.toml_path))
            excluded.add(frozenset((a, b)))
        obstacles = {o.name for o in self.cell.obstacles}
        pairs = []
        for i, a in enumerate(self.shapes):
            for j in range(i + 1, len(self.shapes)):
                b = self.shapes[j]
                if a.joint == b.joint or a.body == b.body or frozenset((a.body, b.body)) in excluded:
                    continue
                if a.body in obstacles and b.body in obstacles:
                    continue
                if parent.get(a.body) == b.body or parent.get(b.body) == a.body:
                    continue
                pairs.append((i, j))
        self.pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        # pairs with an obstacle (the clearance objective pushes only these)
        self.obstacle_pairs = np.array([k for k, (i, j) in enumerate(pairs)
                                        if self.shapes[i].body in obstacles or self.shapes[j].body in obstacles],
                                       dtype=np.int64)
        # the clearance term's pairs: those, less a capped cylinder's end spheres (its capsule counts once)
        self._push_pairs = np.array([k for k in self.obstacle_pairs
                                     if not {int(x) for x in self.pairs[k]} & self._end_spheres], dtype=np.int64)
        self._obstacle_mask = np.zeros(len(self.pairs), bool)
        self._obstacle_mask[self.obstacle_pairs] = True
        self.min_clearance_m = self.cell.min_clearance_m
        self._chain = _Chain(model)
        caps, first = [], []
        for s in self.shapes:
            first.append(len(caps))
            inside = 1.0 if _primitive(s.geometry) else 0.0  # its segments' mid points lie inside the shape
            caps.extend([s.joint, *a, *b, r, inside, kind] for a, b, r, kind in s.capsules)
        self._C = np.array(caps, dtype=float).reshape(-1, 10)
        cpairs, cstart = [], [0]
        for i, j in self.pairs:
            for u in range(len(self.shapes[i].capsules)):
                for v in range(len(self.shapes[j].capsules)):
                    cpairs.append((first[i] + u, first[j] + v))
            cstart.append(len(cpairs))
        self._cpairs = np.array(cpairs, dtype=np.int64).reshape(-1, 2)
        self._cstart = np.array(cstart, dtype=np.int64)
        self._Bo = np.array(self._boxes, dtype=float).reshape(-1, 16)
        # each shape's size: the radius of a sphere about a point of it holding it all
        self._size = np.array([max(float(np.linalg.norm(b - a)) + r if r >= 0 else
                                   2.0 * float(np.linalg.norm(self._Bo[int(-r) - 1, 13:16]))
                                   for a, b, r, _ in s.capsules) for s in self.shapes])
        self._L = self._levers()
        self._grad = None  # the gradient kernel's arrays (_gradient_arrays), made on first use
        self._grad_anchor = None  # (zone, q, bound of every pushed pair's distance) of the last measure
        # per joint, the most any pushed pair's distance changes per unit of it
        self._push_lever = self._L[self._push_pairs].max(axis=0) if len(self._push_pairs) else np.zeros(model.nq)
        self._cap = 256  # candidates for coal per scan (grown when a scan needs more)
        self._data = model.createData()  # the gradient's Jacobians
        self._P = np.array([[s.joint, *s.R.ravel(), *s.p] for s in self.shapes], dtype=float).reshape(-1, 13)
        self._shape_joint = np.ascontiguousarray(self._P[:, 0])
        self._req = coal.DistanceRequest()
        # GJK/EPA to 1e-9 (coal's default 1e-6 leaves a box-cylinder distance 5e-8 m off): well
        # below the 1 um the report writes, so no rounding of the written figure depends on it
        self._req.gjk_tolerance = self._req.epa_tolerance = GJK_TOL
        self._res = coal.DistanceResult()

    def _add(self, body: str, geometry, joint: int, placement: pin.SE3) -> None:
        R, p = np.array(placement.rotation), np.array(placement.translation)
        if isinstance(geometry, coal.Box):  # a box is its own bound (its index as a negative radius)
            self._boxes.append([joint, *R.ravel(), *p, *np.array(geometry.halfSide, dtype=float)])
            caps = ((p, p, -float(len(self._boxes)), CAPSULE_IS_SHAPE),)
        else:
            caps = tuple((R @ a + p, R @ b + p, r, kind) for a, b, r, kind in _bounding_capsules(geometry))
        self.shapes.append(_Shape(body, geometry, int(joint), R, p, caps))

    def _capsule_of_capped(self, i: int) -> _Shape:
        """Shape i, or where it is a cylinder with a sphere of its radius on each end face's centre
        on the same link (how a URDF without ``<capsule>`` writes a capsule) the cylinder bounded by
        the capsule of its axis as the shape itself: the three together are that capsule, so its
        distance is the link's, exact."""
        s = self.shapes[i]
        if not isinstance(s.geometry, coal.Cylinder):
            return s
        h, r = float(s.geometry.halfLength), float(s.geometry.radius)
        ends = [s.R @ np.array([0.0, 0.0, z]) + s.p for z in (-h, h)]
        caps = [n for n, o in enumerate(self.shapes) if o.body == s.body and o.joint == s.joint
                and isinstance(o.geometry, coal.Sphere) and abs(float(o.geometry.radius) - r) <= 1e-9 * max(r, 1.0)
                and any(np.linalg.norm(o.capsules[0][0] - e) <= 1e-9 for e in ends)]
        if all(any(np.linalg.norm(self.shapes[n].capsules[0][0] - e) <= 1e-9 for n in caps) for e in ends):
            self._end_spheres.update(caps)
            return replace(s, capsules=((ends[0], ends[1], r, CAPSULE_IS_SHAPE),))
        return s

    def _levers(self) -> np.ndarray:
        """Per pair (np, nq): how far, at most, any point of its two shapes moves per unit of each
        joint (m/rad, m/m) relative to the other, in any posture: 1 for a prismatic joint up a
        shape's chain; for a revolute one the distance from its origin to the shape's joint (the
        placements' lengths between them, plus the travel of prismatic joints between) plus the
        shape's extent from its joint (its capsules' and boxes' farthest point); the sum of the
        two shapes', 0 for a joint up both chains."""
        model = self.model
        lo, hi = np.asarray(model.lowerPositionLimit, float), np.asarray(model.upperPositionLimit, float)
        per_shape = np.zeros((len(self.shapes), model.nq))
        for si, sh in enumerate(self.shapes):
            if sh.joint == 0:
                continue
            extent = max((float(max(np.linalg.norm(a), np.linalg.norm(b))) + r if r >= 0 else
                          float(np.linalg.norm(a)) + float(np.linalg.norm(self._Bo[int(-r) - 1, 13:16])))
                         for a, b, r, _ in sh.capsules)
            reach, j = 0.0, sh.joint  # from joint j's origin to the shape's joint's, at most
            while j > 0:
                iq = model.joints[j].idx_q
                prismatic = self._chain.J[j, 1] == 1.0
                per_shape[si, iq] = 1.0 if prismatic else reach + extent
                reach += float(np.linalg.norm(model.jointPlacements[j].translation))
                if prismatic:
                    reach += float(max(abs(lo[iq]), abs(hi[iq])))
                j = model.parents[j]
        if not np.all(np.isfinite(per_shape)):
            raise MachineError("collision shapes: a prismatic joint without finite limits", str(self.m.urdf_path))

        def up(j: int) -> set[int]:  # joint j and the joints up its chain
            out = set()
            while j > 0:
                out.add(j)
                j = model.parents[j]
            return out

        L = np.zeros((len(self.pairs), model.nq))
        for k, (i, j) in enumerate(self.pairs):
            L[k] = per_shape[i] + per_shape[j]
            # a joint up both shapes' chains moves them together: their distance does not change
            for c in up(self.shapes[i].joint) & up(self.shapes[j].joint):
                L[k, model.joints[c].idx_q] = 0.0
        return L

    # --- names ---------------------------------------------------------------------------------
    def pair_names(self, k: int) -> tuple[str, str]:
        i, j = self.pairs[k]
        return self.shapes[i].body, self.shapes[j].body

    @property
    def bodies(self) -> list[str]:
        return list(dict.fromkeys(s.body for s in self.shapes))

    # --- distances -----------------------------------------------------------------------------
    def poses(self, Q: np.ndarray) -> np.ndarray:
        """Every joint's world pose for joint vectors Q (n, nq): (n, njoints, 12), the rotation
        (row-major) then the position (C, ``native/clearance.c``)."""
        Q = np.ascontiguousarray(Q, dtype=float).reshape(-1, self.model.nq)
        return self._chain.poses(Q)

    def joint_poses(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`poses` as R (n, njoints, 3, 3) and p (n, njoints, 3)."""
        X = self.poses(Q)
        return X[..., :9].reshape(X.shape[:2] + (3, 3)), X[..., 9:]

    def bounds(self, X: np.ndarray) -> np.ndarray:
        """(n, pairs): each pair's lower bound of its distance (m) at the poses X (:meth:`poses`):
        the distance of the two shapes' covering capsules and boxes (C, ``native/clearance.c``).
        Where the shapes are apart it is at most their distance; in contact it is at most 0, not
        necessarily below the depth of the contact (so a contact is always found, and the depth
        reported is that of a contact, not necessarily the deepest)."""
        LB = np.empty((len(X), len(self.pairs)))
        work = np.empty(max(1, 12 * len(self._C) + 15 * len(self._Bo)))
        _capsule_bounds(X, len(X), X.shape[1], self._C, len(self._C), self._Bo, len(self._Bo), self.pairs,
                        len(self.pairs), self._cpairs, self._cstart, LB, work)
        return LB

    def shape_poses(self, Xi: np.ndarray) -> np.ndarray:
        """Every shape's world pose (ns, 12: rotation row-major, position) at one sample's joint
        poses Xi (nj, 12) (C, ``native/clearance.c``)."""
        W = np.empty((len(self.shapes), 12))
        _shape_poses(np.ascontiguousarray(Xi), len(Xi), self._P, len(self._P), W)
        return W

    def distance(self, k: int, W: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Pair k's exact distance (m, <= 0 in contact) at the shapes' world poses W
        (:meth:`shape_poses`), and its witness points in the world (on the pair's first and second shape)."""
        i, j = self.pairs[k]
        res = self._res
        res.clear()
        d = coal.distance(self._measured[i], Transform(W[i, :9].reshape(3, 3), W[i, 9:]),
                          self._measured[j], Transform(W[j, :9].reshape(3, 3), W[j, 9:]), self._req, res)
        # deep in contact coal's EPA can fail (-DBL_MAX): no penetration is deeper than both sizes
        d = max(float(d), -(self._size[i] + self._size[j]))
        return d, np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())

    def pair_distance(self, k: int, R: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """:meth:`distance` at one sample's joint poses given as R (nj, 3, 3), p (nj, 3)."""
        Xi = np.concatenate([np.asarray(R).reshape(-1, 9), np.asarray(p).reshape(-1, 3)], axis=1)
        return self.distance(k, self.shape_poses(Xi))

    def minimum(self, Q: np.ndarray) -> Clearance | None:
        """The smallest distance over the samples Q (n, nq) (None: no pair to check)."""
        out = self.minima(Q, np.zeros(len(Q), dtype=np.int64))
        return out[0] if out else None

    def minima(self, Q: np.ndarray, groups: np.ndarray) -> dict[int, Clearance]:
        """Per group of samples (``groups`` (n,): the source line of each sample) its smallest
        distance, exact, by branch and bound over its pairs and samples (module docstring)."""
        Q = np.ascontiguousarray(Q, dtype=float).reshape(-1, self.model.nq)
        if not len(self.pairs) or not len(Q):
            return {}
        groups = np.asarray(groups)
        n, nj, nq, npairs = len(Q), self._chain.nj, self.model.nq, len(self.pairs)
        starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]])
        runs = np.ascontiguousarray(np.r_[starts, n], dtype=np.int64)
        nr = len(starts)
        X, TV, P = np.empty((n, nj, 12)), np.empty((n, nq)), np.empty(npairs)
        best, best_pair, best_sample = np.empty(nr), np.empty(nr, np.int64), np.empty(nr, np.int64)
        while True:
            have = np.zeros(n, np.int64)
            cand, cand_v = np.empty((self._cap, 3), np.int64), np.empty(self._cap)
            count = _scan(self._chain.J, nj, Q, n, nq, self._C, self._Bo, self.pairs, npairs, self._cpairs,
                          self._cstart, self._L, runs, nr, BOUND_TOL_M, SCAN_LEAF, X, have, TV, P,
                          best, best_pair, best_sample, cand, cand_v, self._cap)
            if count <= self._cap:
                break
            self._cap = int(count)
        # the bounds that are not distances, each run's in the order of its bounds: coal's exact
        # distance until a bound reaches the run's best
        cand, cand_v = cand[:count], cand_v[:count]
        order = np.lexsort((cand_v, cand[:, 0]))
        cand, cand_v = cand[order], cand_v[order]
        W_of: dict[int, np.ndarray] = {}
        bounds = np.flatnonzero(np.r_[True, cand[1:, 0] != cand[:-1, 0]]) if count else np.zeros(0, np.int64)
        for a, b in zip(bounds, np.r_[bounds[1:], count]):
            r = int(cand[a, 0])
            for c in range(a, b):
                if cand_v[c] >= best[r] - BOUND_TOL_M:
                    break
                i, k = int(cand[c, 1]), int(cand[c, 2])
                if i not in W_of:
                    W_of[i] = self.shape_poses(X[i])
                d = self.distance(k, W_of[i])[0]
                if d < best[r]:
                    best[r], best_pair[r], best_sample[r] = d, k, i
        out: dict[int, Clearance] = {}
        names: dict[int, tuple[str, str]] = {}
        # plain ints and floats, one run (a source line, nearly always) at a time
        for g, d, k, i in zip(groups[starts].tolist(), best.tolist(), best_pair.tolist(), best_sample.tolist()):
            if k < 0:
                continue
            have_g = out.get(g)
            if have_g is None or d < have_g.distance_m:
                if k not in names:
                    names[k] = self.pair_names(k)
                out[g] = Clearance(d, names[k], i)
        return out

    def rail_blocked(self, rail_joint: int, rail_q_index: int, positions: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Where the shapes whose place depends on the rail position alone come closer than the
        cell's minimum clearance to an obstacle, for rail positions ``positions`` (m; the other
        joints as in ``q``): (n,) bool. Those shapes: the ones that move with the rail (its
        carriage, the robot's base), and those on a revolute joint right below it that its
        rotation leaves in place (:meth:`_turns_in_place`: a column about the A1 axis)."""
        moves_with_rail = [self.shapes[i].joint == rail_joint or
                           (self.model.parents[self.shapes[i].joint] == rail_joint and self._turns_in_place(i))
                           for i in range(len(self.shapes))]
        mask = self._obstacle_mask & np.array([moves_with_rail[i] or moves_with_rail[j] for i, j in self.pairs],
                                              dtype=bool)
        blocked = np.zeros(len(positions), bool)
        if not mask.any():
            return blocked
        Q = np.repeat(np.asarray(q, dtype=float)[None], len(positions), axis=0)
        Q[:, rail_q_index] = positions
        X = self.poses(Q)
        lb = self.bounds(X)
        for i in np.flatnonzero((lb[:, mask] < self.min_clearance_m).any(axis=1)):
            W = self.shape_poses(X[i])
            blocked[i] = any(self.distance(int(k), W)[0] < self.min_clearance_m
                             for k in np.flatnonzero(mask & (lb[i] < self.min_clearance_m)))
        return blocked

    def _turns_in_place(self, i: int) -> bool:
        """Shape i is on a revolute joint and that joint's rotation leaves its volume in place: a
        sphere centred on the joint's axis, a cylinder or capsule along it (to 1e-9 m, 1e-9 rad)."""
        s = self.shapes[i]
        J = self._chain.J[s.joint]
        if s.joint == 0 or J[1] != 0.0:
            return False
        axis = J[2:5] / np.linalg.norm(J[2:5])
        off = s.p - (s.p @ axis) * axis  # the shape's centre from the axis
        if np.linalg.norm(off) > 1e-9:
            return False
        if isinstance(s.geometry, coal.Sphere):
            return True
        if isinstance(s.geometry, (coal.Cylinder, coal.Capsule)):
            return float(np.linalg.norm(np.cross(s.R[:, 2], axis))) <= 1e-9
        return False

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_grad"] = None  # addresses of this process's arrays: a copy takes its own
        state["_grad_anchor"] = None
        return state

    def _gradient_arrays(self) -> tuple[tuple[np.ndarray, ...], tuple[int, ...]]:
        """The gradient kernel's arrays and their addresses, taken once (it runs per sample): the
        model's, each capsule row's bounding sphere (centre in its joint's frame, radius), and the
        work and output arrays."""
        spheres = []
        for row in self._C:
            a, b, r = row[1:4], row[4:7], row[7]
            if r >= 0:
                spheres.append([*(0.5 * (a + b)), 0.5 * float(np.linalg.norm(b - a)) + r])
            else:
                spheres.append([*a, float(np.linalg.norm(self._Bo[int(-r) - 1, 13:16]))])
        arrays = (self._chain.J, self._C, self._Bo, self.pairs, self._cpairs, self._cstart, self._shape_joint,
                  np.array(spheres, dtype=float).reshape(-1, 4), self._push_pairs, np.empty((self._chain.nj, 12)),
                  np.empty((len(self._C), 3)), np.zeros(self.model.nq), np.empty(2),
                  np.empty(len(self._push_pairs), np.int64))
        arrays = tuple(np.ascontiguousarray(a) for a in arrays)
        return arrays, tuple(int(a.ctypes.data) for a in arrays)

    def gradient(self, q: np.ndarray, zone: float) -> tuple[float, np.ndarray]:
        """Ascent direction of the clearance to the obstacles at q: sum over the link-obstacle
        pairs nearer than ``zone`` (m) (a capped cylinder's capsule once, its end spheres not
        again) of
        (zone - d) * dd/dq, dd/dq = n^T (J_1 - J_2) (n the unit vector from the second shape's
        witness point to the first's; J_k the linear Jacobian of the witness point on its body; an
        obstacle's is 0);
        and the smallest distance found (inf: none within the zone). The pairs whose bound is their
        distance (capsules, boxes: ``native/clearance.c``, rp_clearance_gradient) in C; the rest
        (contact, end caps, discs, meshes) by coal's distance, witness points and normal (coal's
        normal points from the first shape to the second, in contact too) and Pinocchio's Jacobians.
        Where the last posture measured bounds every pair's distance, less the most the joints'
        travel since can bring them nearer (:meth:`_levers`), at the zone or more, g is 0 unmeasured."""
        q = np.ascontiguousarray(q, dtype=float)
        if not len(self._push_pairs):
            return math.inf, np.zeros(self.model.nq)
        if self._grad is None:
            self._grad = self._gradient_arrays()
        # no pair can have come within the zone since the last posture measured: its bound of
        # every pair's distance less the most the joints' travel since can bring them nearer
        last = self._grad_anchor
        if last is not None and last[0] == zone and \
                last[2] - float(np.abs(q - last[1]) @ self._push_lever) >= zone:
            return math.inf, np.zeros(self.model.nq)
        arrays, addresses = self._grad
        Xi, g, dmin, rest = arrays[-5], arrays[-3], arrays[-2], arrays[-1]
        pJ, pC, pBo, ppairs, pcpairs, pcstart, pjoint, pSp, pks, pX, pCw, pg, pdmin, prest = addresses
        count = _gradient(pJ, self._chain.nj, native.address(q), self.model.nq, pC, len(self._C), pBo, ppairs,
                          pcpairs, pcstart, pjoint, pSp, pks, len(self._push_pairs), zone, pX, pCw, pg, pdmin, prest)
        g = g.copy()
        best = float(dmin[0])
        self._grad_anchor = (zone, q.copy(), float(dmin[1]))
        if not count:
            return best, g
        W = self.shape_poses(Xi)
        data = self._data
        jacobians = False
        for k in rest[:count]:
            d, w1, w2 = self.distance(int(k), W)
            if d >= zone:
                continue
            if not jacobians:
                pin.computeJointJacobians(self.model, data, q)
                jacobians = True
            best = min(best, d)
            n = -np.array(self._res.normal, dtype=float)
            i, j = self.pairs[k]
            grad = np.zeros(self.model.nq)
            for s, w, sign in ((i, w1, 1.0), (j, w2, -1.0)):
                jt = self.shapes[s].joint
                if jt == 0:
                    continue
                J = pin.getJointJacobian(self.model, data, jt, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                r = w - data.oMi[jt].translation
                # n . (v_o + w x r) = n . v_o + (r x n) . w
                grad += sign * (n @ J[:3] + np.cross(r, n) @ J[3:])
            g += (zone - d) * grad
        return best, g


class _Chain:
    """Joint poses of many samples at once, from the Pinocchio model's placements and axes (packed
    for ``rp_joint_poses``, ``native/clearance.c``: per joint parent, kind, axis, placement, q index)."""

    def __init__(self, model: pin.Model) -> None:
        self.nj = model.njoints
        J = np.zeros((model.njoints, 18))
        for j in range(1, model.njoints):
            jm = model.joints[j]
            S = np.array(jm.createData().S, dtype=float).ravel()  # motion subspace: linear, angular
            revolute = jm.shortname().startswith("JointModelR")
            X = model.jointPlacements[j]
            J[j] = [model.parents[j], 0.0 if revolute else 1.0, *(S[3:] if revolute else S[:3]),
                    *np.array(X.rotation).ravel(), *np.array(X.translation), jm.idx_q]
        self.J = J

    def poses(self, Q: np.ndarray) -> np.ndarray:
        out = np.empty((len(Q), self.nj, 12))
        _joint_poses(self.J, self.nj, Q, len(Q), Q.shape[1], out)
        return out


_joint_poses = native.function("rp_joint_poses", None, native.F64, native.INT, native.F64, native.INT, native.INT,
                               native.F64)
_capsule_bounds = native.function("rp_capsule_bounds", None, native.F64, native.INT, native.INT, native.F64,
                                  native.INT, native.F64, native.INT, native.I64, native.INT, native.I64, native.I64,
                                  native.F64, native.F64)


_shape_poses = native.function("rp_shape_poses", None, native.F64, native.INT, native.F64, native.INT, native.F64)
_scan = native.function("rp_clearance_scan", native.INT, native.F64, native.INT, native.F64, native.INT, native.INT,
                        native.F64, native.F64, native.I64, native.INT, native.I64, native.I64, native.F64,
                        native.I64, native.INT, native.DOUBLE, native.INT, native.F64, native.I64, native.F64,
                        native.F64, native.F64, native.I64, native.I64, native.I64, native.F64, native.INT)
SCAN_LEAF = 4
"""Samples a pair's range in a run is measured at one by one, not bisected further."""
_gradient = native.function("rp_clearance_gradient", native.INT, native.PTR, native.INT, native.PTR, native.INT,
                            native.PTR, native.INT, native.PTR, native.PTR, native.PTR, native.PTR, native.PTR,
                            native.PTR, native.PTR, native.INT, native.DOUBLE, native.PTR, native.PTR, native.PTR,
                            native.PTR, native.PTR)
"""The gradient kernel with its arrays' addresses (:meth:`CollisionModel._gradient_arrays`)."""


def _primitive(geometry) -> bool:
    """A sphere, cylinder, capsule or box: its bounding capsules' segments lie inside it."""
    return isinstance(geometry, (coal.Sphere, coal.Cylinder, coal.Capsule, coal.Box))


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distances between segments p1-q1 and p2-q2 (arrays (..., 3)): the closest points' parameters
    clamped to [0, 1] (Ericson, Real-Time Collision Detection, 5.1.9), degenerate segments (points)
    included."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    tiny = 1e-18
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > tiny, np.clip((b * f - c * e) / np.where(denom > tiny, denom, 1.0), 0.0, 1.0), 0.0)
        # the second segment a point: the first one's point nearest it
        s = np.where(e > tiny, s, np.where(a > tiny, np.clip(-c / np.where(a > tiny, a, 1.0), 0.0, 1.0), 0.0))
        t = np.where(e > tiny, (b * s + f) / np.where(e > tiny, e, 1.0), 0.0)
        # t outside [0, 1]: clamp it and recompute s for the clamped t
        t_c = np.clip(t, 0.0, 1.0)
        s = np.where((t != t_c) & (a > tiny), np.clip((b * t_c - c) / np.where(a > tiny, a, 1.0), 0.0, 1.0),
                     np.where(a > tiny, s, 0.0))
    t = t_c
    diff = r + d1 * s[..., None] - d2 * t[..., None]
    return np.sqrt(np.einsum("...i,...i->...", diff, diff))


MAX_CAPSULES = 8
"""Most capsules one shape's bound is made of (a flat plate: strips of capsules)."""
CAPSULE_IS_SHAPE, CAPSULE_IS_CYLINDER, CAPSULE_COVERS = 0.0, 1.0, 2.0
"""A covering capsule's kind (``native/clearance.c``, rp_clearance_scan): the shape itself (a
sphere, a capsule; a box is its own bound); a cylinder's axis with its radius (the shape wherever
the closest point is not on an end cap); a cover only (a disc's chords, a box's strips of another
shape's local box)."""


def _bounding_capsules(geometry) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """Capsules (segment a-b, radius, in the shape's frame) whose union holds the shape: a sphere's
    centre; a cylinder's or capsule's axis (a disc, radius above half its length: chords across
    it); a box (or any other shape's local box) as strips along its longest axis, as many as its
    middle edge is longer than its shortest (at most :data:`MAX_CAPSULES`), each holding its strip;
    each with its kind (:data:`CAPSULE_IS_SHAPE`)."""
    if isinstance(geometry, coal.Sphere):
        return [(np.zeros(3), np.zeros(3), float(geometry.radius), CAPSULE_IS_SHAPE)]
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        h, r = float(geometry.halfLength), float(geometry.radius)
        if isinstance(geometry, coal.Capsule):
            return [(np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h]), r, CAPSULE_IS_SHAPE)]
        if r <= h:  # its axis: the cylinder wherever the closest point is not on an end cap
            return [(np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h]), r, CAPSULE_IS_CYLINDER)]
        m = min(MAX_CAPSULES, math.ceil(r / h))  # chords along x, the disc cut into m strips across y
        out = []
        for k in range(m):
            y0, y1 = -r + 2 * r * k / m, -r + 2 * r * (k + 1) / m
            y = 0.5 * (y0 + y1)
            half = math.sqrt(max(r * r - min(y0 * y0, y1 * y1) * (y0 * y1 > 0), 0.0))  # the strip's widest chord
            out.append((np.array([-half, y, 0.0]), np.array([half, y, 0.0]), math.hypot(r / m, h), CAPSULE_COVERS))
        return out
    if isinstance(geometry, coal.Box):
        centre, half = np.zeros(3), np.array(geometry.halfSide, dtype=float)
    else:
        geometry.computeLocalAABB()
        box = geometry.aabb_local
        lo, hi = np.array(box.min_, dtype=float), np.array(box.max_, dtype=float)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    i1, i2, i3 = np.argsort(-half, kind="stable")
    m = min(MAX_CAPSULES, max(1, math.ceil(half[i2] / max(half[i3], 1e-12))))
    out = []
    for k in range(m):
        off = np.zeros(3)
        off[i2] = -half[i2] + (2 * k + 1) * half[i2] / m
        axis = np.zeros(3)
        axis[i1] = half[i1]
        out.append((centre + off - axis, centre + off + axis, math.hypot(half[i2] / m, half[i3]), CAPSULE_COVERS))
    return out


def _geometry_model(model: pin.Model, urdf: Path) -> pin.GeometryModel:
    """The URDF's collision shapes (meshes found relative to the URDF's folder)."""
    try:
        with stderr_silenced():
            return pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, package_dirs=[str(urdf.parent)])
    except (ValueError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise MachineError(f"collision shapes: {first}", str(urdf)) from None


def _geometric_parent(model: pin.Model, fid: int, with_shapes: set[int]) -> str | None:
    """The nearest link with shapes up the URDF tree from link frame ``fid`` (None: none)."""
    f = model.frames[fid].parentFrame
    seen = 0
    while seen < model.nframes:
        frame = model.frames[f]
        if frame.type == pin.FrameType.BODY and f in with_shapes:
            return frame.name
        if frame.parentFrame == f:
            return None
        f = frame.parentFrame
        seen += 1
    return None


def _obstacle_geometry(ob: Obstacle):
    if ob.shape == "box":
        return coal.Box(*ob.size)  # type: ignore[misc]
    if ob.shape == "sphere":
        return coal.Sphere(ob.radius)
    if ob.shape == "cylinder":
        return coal.Cylinder(ob.radius, ob.length)
    tri = np.asarray(ob.triangles, dtype=float).reshape(-1, 3)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(tri) // 3, len(tri))
    bvh.addVertices(tri)
    bvh.addTriangles(np.arange(len(tri), dtype=np.int32).reshape(-1, 3))
    bvh.endModel()
    return bvh


def obstacle_pose(machine, ob: Obstacle) -> pin.SE3:
    """An obstacle's pose in the world (its ``frame = "program"``: placed by the program frame)."""
    pose = _se3(ob.pose)
    return machine.world_T_program * pose if ob.frame == "program" else pose


def _se3(pose: tuple[float, ...]) -> pin.SE3:
    """x y z (m) a b c (rad, KUKA ABC: R = Rz(a) Ry(b) Rx(c)) -> SE3."""
    x, y, z, a, b, c = pose
    return pin.SE3(pin.rpy.rpyToMatrix(c, b, a), np.array([x, y, z]))
