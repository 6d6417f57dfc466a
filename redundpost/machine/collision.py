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

Cost: the poses of every joint for a whole run of samples at once (numpy, the joint placements
and axes read from the Pinocchio model), from them each shape's bounding capsule, and so a lower
bound of every pair's distance at every sample: the distance between the two shapes' bounding
capsules (a sphere's centre, a cylinder's axis, a box's longest axis; exact for the capsules the
built-in machines are made of). A line's smallest
clearance is found by branch and bound: its samples in the order of their smallest bound, each
one's exact distance (its pairs in the order of their bounds, stopping where a bound exceeds
the best distance found) until the next sample's bound exceeds the line's best. So a line costs a
few exact distances, whatever its sample count; the result is the exact minimum all the same.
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

from redundpost.machine.cell import Cell, CellError, Obstacle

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
    a: np.ndarray  # bounding capsule: segment a-b in the joint's frame, radius
    b: np.ndarray
    radius: float


class CollisionModel:
    """The machine's shapes and its cell's obstacles, the pairs to check, and their distances."""

    def __init__(self, machine, cell: Cell | None = None) -> None:  # machine: redundpost.machine.model.Machine
        self.m = machine
        self.cell = cell if cell is not None else (machine.cell or Cell())
        model = machine.model
        self.model = model
        self.shapes: list[_Shape] = []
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
            pose = _se3(ob.pose)
            if ob.frame == "program":
                pose = machine.world_T_program * pose
            self._add(ob.name, _obstacle_geometry(ob), 0, pose)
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
        self.min_clearance_m = self.cell.min_clearance_m
        self._chain = _Chain(model)
        self._req = coal.DistanceRequest()
        # GJK/EPA to 1e-9 (coal's default 1e-6 leaves a box-cylinder distance 5e-8 m off): well
        # below the 1 um the report writes, so no rounding of the written figure depends on it
        self._req.gjk_tolerance = self._req.epa_tolerance = GJK_TOL
        self._res = coal.DistanceResult()
        self._joint = np.array([s.joint for s in self.shapes], dtype=np.int64)
        self._a = np.array([s.a for s in self.shapes]).reshape(-1, 3)
        self._b = np.array([s.b for s in self.shapes]).reshape(-1, 3)
        self._radius = np.array([s.radius for s in self.shapes])
        # pairs' first and second shapes' fields, gathered once
        self._pa, self._pb = self.pairs[:, 0], self.pairs[:, 1]
        self._rsum = self._radius[self._pa] + self._radius[self._pb]

    def _add(self, body: str, geometry, joint: int, placement: pin.SE3) -> None:
        a, b, r = _bounding_capsule(geometry)
        R, p = np.array(placement.rotation), np.array(placement.translation)
        self.shapes.append(_Shape(body, geometry, int(joint), R, p, R @ a + p, R @ b + p, r))

    # --- names ---------------------------------------------------------------------------------
    def pair_names(self, k: int) -> tuple[str, str]:
        i, j = self.pairs[k]
        return self.shapes[i].body, self.shapes[j].body

    @property
    def bodies(self) -> list[str]:
        return list(dict.fromkeys(s.body for s in self.shapes))

    # --- distances -----------------------------------------------------------------------------
    def joint_poses(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every joint's world pose for joint vectors Q (n, nq): R (n, njoints, 3, 3), p (n, njoints, 3)."""
        return self._chain.poses(np.asarray(Q, dtype=float).reshape(-1, self.model.nq))

    def lower_bounds(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(n, pairs): each pair's lower bound of its distance (m): the distance of the two shapes'
        bounding capsules (segment to segment, minus both radii)."""
        Rs, ps = R[:, self._joint], p[:, self._joint]
        A = np.einsum("nsij,sj->nsi", Rs, self._a) + ps
        B = np.einsum("nsij,sj->nsi", Rs, self._b) + ps
        i, j = self._pa, self._pb
        return segment_distance(A[:, i], B[:, i], A[:, j], B[:, j]) - self._rsum

    def _transform(self, s: int, R: np.ndarray, p: np.ndarray):
        sh = self.shapes[s]
        j = sh.joint
        return Transform(R[j] @ sh.R, R[j] @ sh.p + p[j])

    def pair_distance(self, k: int, R: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Pair k's exact distance (m, <= 0 in contact) at one sample's joint poses (R (nj,3,3), p (nj,3)),
        and its witness points in the world (on the pair's first and second shape)."""
        i, j = self.pairs[k]
        res = self._res
        res.clear()
        d = coal.distance(self.shapes[i].geometry, self._transform(i, R, p), self.shapes[j].geometry,
                          self._transform(j, R, p), self._req, res)
        return float(d), np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())

    def sample_minimum(self, lb: np.ndarray, R: np.ndarray, p: np.ndarray,
                       below: float = math.inf) -> tuple[float, int]:
        """The exact smallest distance of one sample (its pairs' bounds ``lb``) and its pair, by
        branch and bound; ``below``: pairs whose bound is at least this are not needed ((inf, -1)
        when none is nearer)."""
        best, arg = below, -1
        for k in np.argsort(lb, kind="stable"):
            if lb[k] >= best - BOUND_TOL_M:
                break
            d = self.pair_distance(int(k), R, p)[0]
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
        R, p = self.joint_poses(Q)
        lb = self.lower_bounds(R, p)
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
                d, k = self.sample_minimum(lb[i], R[i], p[i], best)
                if k >= 0:
                    best, arg, at = d, k, int(i)
            out[int(groups[order[a]])] = Clearance(best, self.pair_names(arg), at)
        return out

    def closest(self, q: np.ndarray, zone: float, obstacles_only: bool = False
                ) -> list[tuple[float, int, np.ndarray, np.ndarray]]:
        """Every pair nearer than ``zone`` (m) at posture q: (distance, pair, witness points);
        ``obstacles_only``: the pairs with an obstacle only."""
        R, p = self.joint_poses(np.asarray(q, dtype=float)[None])
        lb = self.lower_bounds(R, p)[0]
        out = []
        candidates = np.flatnonzero(lb < zone)
        if obstacles_only:
            candidates = np.intersect1d(candidates, self.obstacle_pairs)
        for k in candidates:
            d, w1, w2 = self.pair_distance(int(k), R[0], p[0])
            if d < zone:
                out.append((d, int(k), w1, w2))
        return out

    def gradient(self, q: np.ndarray, zone: float) -> tuple[float, np.ndarray]:
        """Ascent direction of the clearance to the obstacles at q: sum over the link-obstacle
        pairs nearer than ``zone`` of
        (zone - d) * dd/dq, dd/dq = n^T (J_1 - J_2) (n the unit vector between the witness
        points, J_k the linear Jacobian of the witness point on its body; an obstacle's is 0);
        and the smallest distance found (inf: none within the zone)."""
        near = self.closest(q, zone, obstacles_only=True)
        g = np.zeros(self.model.nq)
        if not near:
            return math.inf, g
        data = self.model.createData() if not hasattr(self, "_data") else self._data
        self._data = data
        pin.computeJointJacobians(self.model, data, np.asarray(q, dtype=float))
        dmin = math.inf
        for d, k, w1, w2 in near:
            dmin = min(dmin, d)
            n = w1 - w2
            norm = np.linalg.norm(n)
            if norm < 1e-12:
                continue
            n = n / norm if d >= 0 else -n / norm  # in contact coal's witness points swap sides
            i, j = self.pairs[k]
            grad = np.zeros(self.model.nq)
            for s, w, sign in ((i, w1, 1.0), (j, w2, -1.0)):
                jt = self.shapes[s].joint
                if jt == 0:
                    continue
                J = pin.getJointJacobian(self.model, data, jt, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                r = w - data.oMi[jt].translation
                Jp = J[:3] - np.cross(r[None, :], J[3:].T).T  # v_point = v_o + w x r
                grad += sign * (n @ Jp)
            g += (zone - d) * grad
        return dmin, g


class _Chain:
    """Joint poses of many samples at once, from the Pinocchio model's placements and axes."""

    def __init__(self, model: pin.Model) -> None:
        self.parents = [int(model.parents[j]) for j in range(model.njoints)]
        self.X = [(np.array(model.jointPlacements[j].rotation), np.array(model.jointPlacements[j].translation))
                  for j in range(model.njoints)]
        self.kind: list[tuple[str, np.ndarray, int]] = [("fixed", np.zeros(3), 0)]
        for j in range(1, model.njoints):
            jm = model.joints[j]
            S = np.array(jm.createData().S, dtype=float).ravel()  # motion subspace: linear, angular
            revolute = jm.shortname().startswith("JointModelR")
            self.kind.append(("revolute" if revolute else "prismatic", S[3:] if revolute else S[:3], jm.idx_q))

    def poses(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, nj = len(Q), len(self.parents)
        R = np.empty((n, nj, 3, 3))
        p = np.empty((n, nj, 3))
        R[:, 0], p[:, 0] = np.eye(3), 0.0
        for j in range(1, nj):
            kind, a, iq = self.kind[j]
            XR, Xp = self.X[j]
            par = self.parents[j]
            RX = R[:, par] @ XR
            pX = p[:, par] + R[:, par] @ Xp
            qj = Q[:, iq]
            if kind == "revolute":
                K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
                s, c = np.sin(qj)[:, None, None], np.cos(qj)[:, None, None]
                Rj = np.eye(3) + s * K + (1 - c) * (K @ K)
                R[:, j], p[:, j] = RX @ Rj, pX
            else:
                R[:, j], p[:, j] = RX, pX + (RX @ a) * qj[:, None]
        return R, p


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


def _bounding_capsule(geometry) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (segment a-b, radius, in the shape's frame) holding the shape: a sphere's centre, a
    cylinder's or capsule's axis, a box's (or any other shape's local box's) longest axis with
    the half diagonal of its cross-section."""
    if isinstance(geometry, coal.Sphere):
        return np.zeros(3), np.zeros(3), float(geometry.radius)
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        h, r = float(geometry.halfLength), float(geometry.radius)
        if isinstance(geometry, coal.Cylinder) and r > h:  # a disc: its sphere is the closer bound
            return np.zeros(3), np.zeros(3), math.hypot(r, h)
        return np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h]), r
    if isinstance(geometry, coal.Box):
        centre, half = np.zeros(3), np.array(geometry.halfSide, dtype=float)
    else:
        geometry.computeLocalAABB()
        box = geometry.aabb_local
        lo, hi = np.array(box.min_, dtype=float), np.array(box.max_, dtype=float)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    k = int(np.argmax(half))
    axis = np.zeros(3)
    axis[k] = half[k]
    return centre - axis, centre + axis, float(np.hypot(*np.delete(half, k)))


def _geometry_model(model: pin.Model, urdf: Path) -> pin.GeometryModel:
    """The URDF's collision shapes (meshes found relative to the URDF's folder)."""
    from redundpost.machine.model import MachineError, _stderr_silenced

    try:
        with _stderr_silenced():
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


def _se3(pose: tuple[float, ...]) -> pin.SE3:
    """x y z (m) a b c (rad, KUKA ABC: R = Rz(a) Ry(b) Rx(c)) -> SE3."""
    x, y, z, a, b, c = pose
    return pin.SE3(pin.rpy.rpyToMatrix(c, b, a), np.array([x, y, z]))
