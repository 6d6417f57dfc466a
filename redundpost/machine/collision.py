"""The machine's collision model: its links' ``<collision>`` shapes, the cell's obstacles, distances.

The links' shapes come from the URDF through Pinocchio (``buildGeomFromUrdf(model, urdf,
COLLISION)``), so a user's URDF with its own meshes is read the same way as the built-in
primitives; the obstacles of the machine's :class:`~redundpost.machine.cell.Cell` are coal shapes
fixed in the world (``frame = "program"``: placed by the machine's program frame). Distances are
coal's (``coal.distance``; ``hppfcl`` under Pinocchio 3.3's name).

Pairs checked: two links that do not move together (not on the same joint) and are not adjacent
(a link and the nearest link with shapes up the URDF tree: a link without shapes, like the KR 500's
zero-length ``link_4``, is skipped over), every moving link against every obstacle, minus the
``exclude_pairs`` of the cell and the machine.

Cost: the poses of every joint for a whole run of samples at once, and from them a lower bound of
every pair's distance at every sample, both in C (``native/clearance.c``): each shape is covered by
capsules (a sphere's centre, a cylinder's axis, a disc's chords, a box's strips along its longest
axis: exact for the capsules the built-in machines are made of), and a pair's bound is the
smallest distance between a capsule of the one and a capsule of the other; capsules whose boxes
are farther apart than the closest two capsule mid points (an upper bound of the sample's
smallest distance) are not computed. A line's smallest clearance is then found by branch and
bound: its samples in the order of their smallest bound, each one's exact distance (coal; its
pairs in the order of their bounds, stopping where a bound reaches the best distance found)
until the next sample's bound reaches the line's best. So a line costs a few exact distances,
whatever its sample count, and the result is the exact minimum all the same
(``benchmarks/collision.py`` has the figures).
Everything here is SI (m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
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
    capsules: tuple[tuple[np.ndarray, np.ndarray, float], ...]  # covering capsules: a, b (joint frame), radius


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
        parent = {body: _geometric_parent(model, fid, set(link_of)) for fid, body in link_of.items()}
        for ob in self.cell.obstacles:
            if ob.name in links or model.existFrame(ob.name):
                raise CellError(f"obstacle {ob.name!r}: a link of the machine has that name", ob.file, ob.line)
            self._add(ob.name, _obstacle_geometry(ob), 0, obstacle_pose(machine, ob))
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
        self._obstacle_mask = np.zeros(len(self.pairs), bool)
        self._obstacle_mask[self.obstacle_pairs] = True
        self.min_clearance_m = self.cell.min_clearance_m
        self._chain = _Chain(model)
        caps, first = [], []
        for s in self.shapes:
            first.append(len(caps))
            inside = 1.0 if _primitive(s.geometry) else 0.0  # its segments lie inside the shape
            caps.extend([s.joint, *a, *b, r, inside] for a, b, r in s.capsules)
        self._C = np.array(caps, dtype=float).reshape(-1, 9)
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
                                   for a, b, r in s.capsules) for s in self.shapes])
        self._data = model.createData()  # the gradient's Jacobians
        self._P = np.array([[s.joint, *s.R.ravel(), *s.p] for s in self.shapes], dtype=float).reshape(-1, 13)
        self._req = coal.DistanceRequest()
        # GJK/EPA to 1e-9 (coal's default 1e-6 leaves a box-cylinder distance 5e-8 m off): well
        # below the 1 um the report writes, so no rounding of the written figure depends on it
        self._req.gjk_tolerance = self._req.epa_tolerance = GJK_TOL
        self._res = coal.DistanceResult()

    def _add(self, body: str, geometry, joint: int, placement: pin.SE3) -> None:
        R, p = np.array(placement.rotation), np.array(placement.translation)
        if isinstance(geometry, coal.Box):  # a box is its own bound (its index as a negative radius)
            self._boxes.append([joint, *R.ravel(), *p, *np.array(geometry.halfSide, dtype=float)])
            caps = ((p, p, -float(len(self._boxes))),)
        else:
            caps = tuple((R @ a + p, R @ b + p, r) for a, b, r in _bounding_capsules(geometry))
        self.shapes.append(_Shape(body, geometry, int(joint), R, p, caps))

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
        _capsule_bounds(X, len(X), X.shape[1], self._C, len(self._C), self._Bo, len(self._Bo), self.pairs,
                        len(self.pairs), self._cpairs, self._cstart, LB)
        return LB

    def lower_bounds(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """:meth:`bounds` of poses given as R (n, nj, 3, 3), p (n, nj, 3)."""
        n, nj = p.shape[:2]
        return self.bounds(np.ascontiguousarray(np.concatenate([R.reshape(n, nj, 9), p], axis=2)))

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
        d = coal.distance(self.shapes[i].geometry, Transform(W[i, :9].reshape(3, 3), W[i, 9:]),
                          self.shapes[j].geometry, Transform(W[j, :9].reshape(3, 3), W[j, 9:]), self._req, res)
        # deep in contact coal's EPA can fail (-DBL_MAX): no penetration is deeper than both sizes
        d = max(float(d), -(self._size[i] + self._size[j]))
        return d, np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())

    def pair_distance(self, k: int, R: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """:meth:`distance` at one sample's joint poses given as R (nj, 3, 3), p (nj, 3)."""
        Xi = np.concatenate([np.asarray(R).reshape(-1, 9), np.asarray(p).reshape(-1, 3)], axis=1)
        return self.distance(k, self.shape_poses(Xi))

    def sample_minimum(self, lb: np.ndarray, Xi: np.ndarray, below: float = math.inf) -> tuple[float, int]:
        """The exact smallest distance of one sample (its pairs' bounds ``lb``, its joint poses
        ``Xi``) and its pair, by branch and bound; ``below``: pairs whose bound is at least this
        are not needed ((inf, -1) when none is nearer)."""
        best, arg = below, -1
        W = None
        for k in np.argsort(lb, kind="stable"):
            if lb[k] >= best - BOUND_TOL_M:
                break
            if W is None:
                W = self.shape_poses(Xi)
            d = self.distance(int(k), W)[0]
            if d < best:
                best, arg = d, int(k)
        return best, arg

    def minimum(self, Q: np.ndarray) -> Clearance | None:
        """The smallest distance over the samples Q (n, nq) (None: no pair to check)."""
        out = self.minima(Q, np.zeros(len(Q), dtype=np.int64))
        return out[0] if out else None

    def minima(self, Q: np.ndarray, groups: np.ndarray) -> dict[int, Clearance]:
        """Per group of samples (``groups`` (n,): the source line of each sample) its smallest
        distance, exact, by branch and bound over its samples (module docstring)."""
        Q = np.asarray(Q, dtype=float)
        if not len(self.pairs) or not len(Q):
            return {}
        X = self.poses(Q)
        lb = self.bounds(X)
        low = lb.min(axis=1)
        out: dict[int, Clearance] = {}
        groups = np.asarray(groups)
        order = np.lexsort((low, groups))  # by group, then by bound
        starts = np.flatnonzero(np.r_[True, groups[order][1:] != groups[order][:-1]])
        for a, b in zip(starts, np.r_[starts[1:], len(order)]):
            best, arg, at = math.inf, -1, -1
            for i in order[a:b]:
                if low[i] >= best - BOUND_TOL_M:
                    break
                d, k = self.sample_minimum(lb[i], X[i], best)
                if k >= 0:
                    best, arg, at = d, k, int(i)
            out[int(groups[order[a]])] = Clearance(best, self.pair_names(arg), at)
        return out

    def rail_blocked(self, rail_joint: int, rail_q_index: int, positions: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Where the shapes that move with the rail alone (its carriage, the robot's base: their pose
        depends on the rail position only) come closer than the cell's minimum clearance to an
        obstacle, for rail positions ``positions`` (m; the other joints as in ``q``): (n,) bool."""
        mask = self._obstacle_mask & np.array([rail_joint in (self.shapes[i].joint, self.shapes[j].joint)
                                               for i, j in self.pairs], dtype=bool)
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

    def closest(self, q: np.ndarray, zone: float, obstacles_only: bool = False
                ) -> list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray]]:
        """Every pair nearer than ``zone`` (m) at posture q: (distance, pair, witness points, coal's
        normal from the first shape to the second);
        ``obstacles_only``: the pairs with an obstacle only."""
        X = self.poses(np.asarray(q, dtype=float)[None])
        lb = self.bounds(X)[0]
        out = []
        near = lb < zone
        if obstacles_only:
            near &= self._obstacle_mask
        candidates = np.flatnonzero(near)
        W = self.shape_poses(X[0]) if len(candidates) else None
        for k in candidates:
            d, w1, w2 = self.distance(int(k), W)
            if d < zone:
                out.append((d, int(k), w1, w2, np.array(self._res.normal, dtype=float)))
        return out

    def gradient(self, q: np.ndarray, zone: float) -> tuple[float, np.ndarray]:
        """Ascent direction of the clearance to the obstacles at q: sum over the link-obstacle
        pairs nearer than ``zone`` of
        (zone - d) * dd/dq, dd/dq = n^T (J_1 - J_2) (n the unit vector from the second shape to the
        first, coal's normal reversed, in contact too; J_k the linear Jacobian of the witness point
        on its body; an obstacle's is 0);
        and the smallest distance found (inf: none within the zone)."""
        near = self.closest(q, zone, obstacles_only=True)
        g = np.zeros(self.model.nq)
        if not near:
            return math.inf, g
        data = self._data
        pin.computeJointJacobians(self.model, data, np.asarray(q, dtype=float))
        dmin = math.inf
        for d, k, w1, w2, normal in near:
            dmin = min(dmin, d)
            n = -normal  # coal's normal points from the first shape to the second, in contact too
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
        return dmin, g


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
                                  native.F64)


_shape_poses = native.function("rp_shape_poses", None, native.F64, native.INT, native.F64, native.INT, native.F64)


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


def _bounding_capsules(geometry) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Capsules (segment a-b, radius, in the shape's frame) whose union holds the shape: a sphere's
    centre; a cylinder's or capsule's axis (a disc, radius above half its length: chords across
    it); a box (or any other shape's local box) as strips along its longest axis, as many as its
    middle edge is longer than its shortest (at most :data:`MAX_CAPSULES`), each holding its strip."""
    if isinstance(geometry, coal.Sphere):
        return [(np.zeros(3), np.zeros(3), float(geometry.radius))]
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        h, r = float(geometry.halfLength), float(geometry.radius)
        if isinstance(geometry, coal.Capsule) or r <= h:
            return [(np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h]), r)]
        m = min(MAX_CAPSULES, math.ceil(r / h))  # chords along x, the disc cut into m strips across y
        out = []
        for k in range(m):
            y0, y1 = -r + 2 * r * k / m, -r + 2 * r * (k + 1) / m
            y = 0.5 * (y0 + y1)
            half = math.sqrt(max(r * r - min(y0 * y0, y1 * y1) * (y0 * y1 > 0), 0.0))  # the strip's widest chord
            out.append((np.array([-half, y, 0.0]), np.array([half, y, 0.0]), math.hypot(r / m, h)))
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
        out.append((centre + off - axis, centre + off + axis, math.hypot(half[i2] / m, half[i3])))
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
