"""Interpolation models: how a controller moves between the targets a joint program writes.

A joint program writes targets ``y_0 .. y_m`` (output units: mm, deg) and block times ``h_i``
(s, the move from ``y_{i-1}`` to ``y_i``); the controller fills in the motion between them. A
model gives the joint values at fractions ``u`` (0 < u <= 1) of each move's time, so that
``verify`` and convert's emitted check can put the modelled motion through FK and measure it at
the tool tip. Every model is linear in the targets, so it commutes with the affine map between
output units and joint units (``Machine.from_output``): interpolating written values is
interpolating joints.

A *piece* is a run of targets between two points where the controller rests (the program's start,
an exact stop, the end): its first target is where the robot stands, its last where it stops.

- :class:`Chord`: joint-linear, ``y(u) = y_{i-1} + u (y_i - y_{i-1})``, sampled at its midpoint
  ``u = 1/2`` (where a chord strays furthest for a short, evenly curved move). Exact stop on
  every block; the model every dialect had before, kept for any dialect as ``--interpolation chord``.
- :class:`TimeSpline`: a C2 cubic spline in time through the targets of a piece, per axis, with
  knots at the targets' times ``t_i = t_0 + h_1 + .. + h_i``. The moment form: ``M_i = y''(t_i)``
  solves, for the interior knots,
  ``h_i M_{i-1} + 2 (h_i + h_{i+1}) M_i + h_{i+1} M_{i+1} = 6 (d_{i+1} - d_i)``,
  ``d_i = (y_i - y_{i-1}) / h_i``, and per the ``ends`` condition
  ``clamped`` (the default): ``y'(t_0) = v_0``, ``y'(t_m) = v_m`` (0 where the piece starts or ends
  at rest): ``2 h_1 M_0 + h_1 M_1 = 6 (d_1 - v_0)``, ``h_m M_{m-1} + 2 h_m M_m = 6 (v_m - d_m)``;
  ``natural``: ``M_0 = M_m = 0``. On the move ``i`` at ``s = u h_i``:
  ``y = M_{i-1} (h_i - s)^3 / (6 h_i) + M_i s^3 / (6 h_i) + (y_{i-1} / h_i - M_{i-1} h_i / 6) (h_i - s)
  + (y_i / h_i - M_i h_i / 6) s``. Sampled at ``u = 1/9 .. 8/9`` (eight points per move).
  The KRC4 model (``krl``: a ``PTP_SPLINE`` block of timed ``SPTP`` segments, which KUKA
  documents only as "a spline through the points, planned together"); clamped at rest because a
  block starts where the robot stands and ends in an exact stop (no ``C_SPL``), where the axes'
  speed is zero whatever the spline's form inside. A real KRC4 must confirm the form (README).
- :class:`ParabolicBlend`: LinuxCNC's ``G64`` blends. Each move is the chord at its constant
  speed ``w_i = (y_i - y_{i-1}) / h_i``; at a target the controller does not stop at, the two
  chords are joined by a parabola over ``[t_i - tau, t_i + tau]``:
  ``y(t_i + s) = y_i + w_i s + (w_{i+1} - w_i) (s + tau)^2 / (4 tau)``, which leaves the corner by
  ``|w_{i+1} - w_i| tau / 4`` at ``s = 0``. LinuxCNC 2.9's planner makes exactly this blend where A
  B C U V W move (the first block decelerating to rest at half its acceleration while the second
  accelerates, its speed tied to the first one's progress), with ``tau`` the time the block's
  fastest axis takes to stop at its full acceleration, and never more than half of either block:
  so ``tau = min(h_i / 2, h_{i+1} / 2)``, the largest blend it makes, bounds it (the corner's
  deviation grows with ``tau``). With a ``P`` (``G64 P``, as older output wrote it: a bound in
  joint units, each axis in its own), ``tau`` is also at most ``4 P / max_j |w_{i+1,j} - w_{i,j}|``
  (every axis within ``P`` of the corner); LinuxCNC itself does not apply P so (it caps the
  blend's speed only through the angle between the blocks' X Y Z directions). Sampled at
  ``u = 1/4, 1/2, 3/4, 1`` (``u = 1``: at the corner, the blend's furthest point). ``P = 0``
  (``G61``) is the chord.

:func:`modelled` streams a reader's :class:`~redundpost.dialects.base.JointRun` items through a
model, filling each run's ``between`` column: a global model (the spline) holds the blocks of a
piece until its stop, a local one (chord, blend) at most one block.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator
from typing import ClassVar

import numpy as np

from redundpost.dialects.blocks import JointRun, PassThrough

MODELS = ("model", "chord")
"""``--interpolation``: the dialect's own model (the default) or the chord."""


class Interpolation(ABC):
    """One controller's motion between written targets (module docstring)."""

    name: ClassVar[str]
    global_: ClassVar[bool] = False  # a move depends on the whole piece (else on its neighbours only)

    @property
    @abstractmethod
    def fractions(self) -> np.ndarray:
        """The fractions ``u`` (S,) of a move's time it is sampled at, 0 < u <= 1, increasing."""

    @abstractmethod
    def piece(self, y: np.ndarray, h: np.ndarray, v0: np.ndarray | None = None,
              v1: np.ndarray | None = None) -> np.ndarray:
        """The modelled values (m, S, n) inside the m moves of a piece: targets ``y`` (m + 1, n),
        move times ``h`` (m,) s; ``v0`` / ``v1`` (n,) the speed (units/s) the piece starts / ends
        with (None: at rest)."""

    def describe(self) -> str:
        return self.name


class Chord(Interpolation):
    """Joint-linear moves, each sampled at its midpoint (module docstring)."""

    name = "chord"

    @property
    def fractions(self) -> np.ndarray:
        return np.array([0.5])

    def piece(self, y, h, v0=None, v1=None):
        return (0.5 * (y[:-1] + y[1:]))[:, None, :]


class TimeSpline(Interpolation):
    """A C2 cubic spline in time through a piece's targets (module docstring); ``ends``
    ``"clamped"`` (the given end speeds, 0 at rest) or ``"natural"`` (no curvature at the ends)."""

    name = "spline"
    global_ = True

    def __init__(self, ends: str = "clamped", samples: int = 8) -> None:
        if ends not in ("clamped", "natural"):
            raise ValueError(f"spline ends: clamped or natural, not {ends!r}")
        self.ends = ends
        self._u = np.arange(1, samples + 1) / (samples + 1.0)

    @property
    def fractions(self) -> np.ndarray:
        return self._u

    def describe(self) -> str:
        return f"cubic spline in time ({self.ends} ends)"

    def moments(self, y: np.ndarray, h: np.ndarray, v0: np.ndarray | None = None,
                v1: np.ndarray | None = None) -> np.ndarray:
        """The second derivatives ``M`` (m + 1, n) at the knots (units/s^2): the tridiagonal system
        of the module docstring by the Thomas algorithm (diagonally dominant: no pivoting)."""
        m, n = len(h), y.shape[1]
        d = np.diff(y, axis=0) / h[:, None]  # (m, n) chord speeds
        lower = np.zeros(m + 1)
        diag = np.ones(m + 1)
        upper = np.zeros(m + 1)
        rhs = np.zeros((m + 1, n))
        lower[1:m], diag[1:m], upper[1:m] = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
        rhs[1:m] = 6.0 * (d[1:] - d[:-1])
        if self.ends == "clamped":
            a = np.zeros(n) if v0 is None else v0
            b = np.zeros(n) if v1 is None else v1
            diag[0], upper[0], rhs[0] = 2.0 * h[0], h[0], 6.0 * (d[0] - a)
            lower[m], diag[m], rhs[m] = h[-1], 2.0 * h[-1], 6.0 * (b - d[-1])
        c = np.empty(m + 1)
        r = np.empty((m + 1, n))
        c[0], r[0] = upper[0] / diag[0], rhs[0] / diag[0]
        for i in range(1, m + 1):
            den = diag[i] - lower[i] * c[i - 1]
            c[i] = upper[i] / den
            r[i] = (rhs[i] - lower[i] * r[i - 1]) / den
        M = np.empty((m + 1, n))
        M[m] = r[m]
        for i in range(m - 1, -1, -1):
            M[i] = r[i] - c[i] * M[i + 1]
        return M

    def evaluate(self, y: np.ndarray, h: np.ndarray, M: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The spline (m, S, n) at fractions ``u`` (S,) of each move (module docstring's form)."""
        hh = h[:, None, None]
        s = u[None, :, None] * hh
        r = hh - s
        a, b = M[:-1, None, :], M[1:, None, :]
        ya, yb = y[:-1, None, :], y[1:, None, :]
        return (a * r ** 3 + b * s ** 3) / (6.0 * hh) + (ya / hh - a * hh / 6.0) * r + (yb / hh - b * hh / 6.0) * s

    def piece(self, y, h, v0=None, v1=None):
        return self.evaluate(y, h, self.moments(y, h, v0, v1), self._u)

    def at(self, y: np.ndarray, h: np.ndarray, seg: np.ndarray, u: np.ndarray, v0: np.ndarray | None = None,
           v1: np.ndarray | None = None) -> np.ndarray:
        """The spline of a piece (as :meth:`piece`) at fraction ``u[j]`` of move ``seg[j]``
        (0-based), (len(seg), n): the same form, one point per entry."""
        M = self.moments(y, h, v0, v1)
        hh = h[seg][:, None]
        s = u[:, None] * hh
        r = hh - s
        a, b = M[seg], M[seg + 1]
        return (a * r ** 3 + b * s ** 3) / (6.0 * hh) + (y[seg] / hh - a * hh / 6.0) * r + (y[seg + 1] / hh - b * hh / 6.0) * s


class ParabolicBlend(Interpolation):
    """Chords joined by parabolic blends at every target but the piece's ends, within ``P`` (joint
    units; ``math.inf``: no P, half of the shorter block) (module docstring)."""

    name = "blend"

    def __init__(self, p_tol: float) -> None:
        self.p = float(p_tol)

    @property
    def fractions(self) -> np.ndarray:
        return np.array([0.25, 0.5, 0.75, 1.0])

    def describe(self) -> str:
        if math.isinf(self.p):
            return "chords blended by G64 (parabolic, the largest blend: half of the shorter block at each corner)"
        return f"chords blended within G64 P{self.p:g} (parabolic, the largest blend P allows)"

    def taus(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        """The blend half-times (m - 1,) s at the m - 1 inner targets (0: no blend)."""
        if len(h) < 2 or self.p <= 0:
            return np.zeros(max(len(h) - 1, 0))
        dw = np.max(np.abs(w[1:] - w[:-1]), axis=1)
        with np.errstate(divide="ignore"):
            tau = np.where(dw > 0, 4.0 * self.p / np.where(dw > 0, dw, 1.0), np.inf)
        return np.minimum(tau, 0.5 * np.minimum(h[:-1], h[1:]))

    def piece(self, y, h, v0=None, v1=None):
        """``v0`` / ``v1`` here: the chord speed of the move before / after the piece where the
        controller blends into / out of it (None: at rest there)."""
        w = np.diff(y, axis=0) / h[:, None]
        ww = np.concatenate([w[:1] if v0 is None else v0[None], w, w[-1:] if v1 is None else v1[None]])
        hh = np.concatenate([h[:1], h, h[-1:]])
        tau = self.taus(ww, hh)  # (m + 1,): at the piece's start, its inner targets, its end
        if v0 is None:
            tau[0] = 0.0
        if v1 is None:
            tau[-1] = 0.0
        u = self.fractions
        s = u[None, :] * h[:, None]  # (m, S) time into the move
        out = y[:-1, None, :] + s[:, :, None] * w[:, None, :]
        # the end of move i within tau[i + 1] of its target: the blend into move i + 1
        te = tau[1:, None]
        se = s - h[:, None]  # <= 0: time relative to the move's end target
        into = (se > -te) & (te > 0)
        dw_end = (ww[2:] - ww[1:-1])[:, None, :]
        blend_end = np.where(te > 0, (se + te) ** 2 / (4.0 * np.where(te > 0, te, 1.0)), 0.0)
        out = out + np.where(into[:, :, None], dw_end * blend_end[:, :, None], 0.0)
        # the start of move i within tau[i] of its first target: the blend out of move i - 1
        ts = tau[:-1, None]
        outof = (s < ts) & (ts > 0)
        dw_start = (ww[1:-1] - ww[:-2])[:, None, :]
        blend_start = np.where(ts > 0, (s - ts) ** 2 / (4.0 * np.where(ts > 0, ts, 1.0)), 0.0)
        out = out + np.where(outof[:, :, None], dw_start * blend_start[:, :, None], 0.0)
        return out


def _rests(run: JointRun) -> np.ndarray:
    """Where a run's blocks end at rest: their stops and the rapids (the approach)."""
    return run.stops() | run.rapid


class ModelStream:
    """Runs in, the same runs out with their ``between`` column filled by ``model`` (the values
    inside the move that ends at each block, (k, S, n); a block with no move before it, the
    program's first or a rapid, repeats its own values). Blocks are held until their piece is
    known: up to the next stop for a global model; for a local one ``hold`` blocks at most, the
    last of them held back until the move after it gives its blend."""

    def __init__(self, model: Interpolation, hold: int = 4096) -> None:
        self.model, self.hold = model, hold
        self.held: list[JointRun] = []
        self.prev: np.ndarray | None = None  # the last target emitted (the next piece's start)
        self.prev_rest = True  # the controller rests at prev
        self.prev_speed: np.ndarray | None = None  # the chord speed into prev

    def feed(self, run: JointRun) -> list[JointRun]:
        """The runs complete once ``run`` is known (possibly none)."""
        if not len(run):
            return []
        self.held.append(run)
        run = JointRun.join(self.held)
        if self.model.global_:
            rest = _rests(run)
            if not rest.any():
                self.held = [run]
                return []
            last = int(np.flatnonzero(rest)[-1])  # the pieces up to the last stop are complete
            out = self._emit(run[:last + 1], len(run[:last + 1]))
            self.held = [run[last + 1:]] if last + 1 < len(run) else []
            return [out]
        if len(run) < self.hold:
            self.held = [run]
            return []
        out = self._emit(run, len(run) - 1)
        self.held = [run[len(run) - 1:]]
        return [out]

    def finish(self) -> list[JointRun]:
        """The blocks still held (the program's end is a rest)."""
        if not self.held:
            return []
        run = JointRun.join(self.held)
        self.held = []
        return [self._emit(run, len(run))]

    def _emit(self, run: JointRun, keep: int) -> JointRun:
        """The first ``keep`` blocks of ``run`` with their modelled moves (the blocks after them
        give only the blend at the last one)."""
        model = self.model
        S = len(model.fractions)
        between = np.repeat(run.values[:, None, :], S, axis=1)
        rest = _rests(run)
        y, h = run.values, np.where(np.isfinite(run.time_s), run.time_s, 0.0)
        a = 0
        while a < keep:
            if run.rapid[a] or self.prev is None:  # no modelled move into a rapid (from an unknown posture)
                self.prev, self.prev_rest, self.prev_speed = y[a], True, None
                a += 1
                continue
            b = a  # the piece's moves end at blocks a..b (b the first at rest, or the last known)
            while b < len(run) - 1 and not rest[b] and h[b + 1] > 0 and not run.rapid[b + 1]:
                b += 1
            end = min(b, keep - 1)
            ys = np.concatenate([self.prev[None], y[a:b + 1]])
            hs = h[a:b + 1]
            if not np.all(hs > 0):  # a block without time (none is written): the chords
                between[a:b + 1] = np.repeat(Chord().piece(ys, hs), S, axis=1)
            else:
                v1 = None
                if not rest[b] and b + 1 < len(run) and not run.rapid[b + 1] and h[b + 1] > 0:
                    v1 = (y[b + 1] - y[b]) / h[b + 1]
                between[a:b + 1] = model.piece(ys, hs, None if self.prev_rest else self.prev_speed, v1)
            start = self.prev if end == a else y[end - 1]
            self.prev_speed = (y[end] - start) / h[end] if h[end] > 0 else None
            self.prev, self.prev_rest = y[end], bool(rest[end]) or self.prev_speed is None
            a = end + 1
        return JointRun(run.line[:keep], run.number[:keep], run.rapid[:keep], run.values[:keep], run.time_s[:keep],
                        None if run.stop is None else run.stop[:keep], between[:keep])


def modelled(items: Iterator[JointRun | PassThrough], model: Interpolation,
             hold: int = 4096) -> Iterator[JointRun | PassThrough]:
    """A reader's items with each run's ``between`` column filled (:class:`ModelStream`);
    pass-through items come after the runs before them (the runs held back hold them back)."""
    stream = ModelStream(model, hold)
    waiting: list[PassThrough] = []
    for item in items:
        if isinstance(item, PassThrough):
            if stream.held:
                waiting.append(item)
            else:
                yield item
            continue
        done = stream.feed(item)
        yield from done
        if done and not stream.held:
            yield from waiting
            waiting = []
    yield from stream.finish()
    yield from waiting
