"""Time law: how fast the TCP moves along the programmed path, block by block (SI: m, rad, s).

Time law: per block a trapezoid (triangle when short) in ``s``: accelerate at ``a`` from the entry
speed ``v0``, cruise at ``vc = min(vmax, sqrt((2 a S + v0^2 + v1^2) / 2))``, decelerate to the exit
speed ``v1``. ``vmax`` is the programmed feed F (G94), ``rapid_speed`` (G0), ``S / duration`` (G93),
each lowered by the orientation and arc-curvature caps, so the planned speed never exceeds F.
Junction speeds come from a bounded look-ahead: blocks are buffered ``law.lookahead`` at a time, a
backward pass (``v_j <= sqrt(v_{j+1}^2 + 2 a S)``, speed 0 assumed at the end of the buffer) and a
forward pass from the committed entry speed plan them, then the first half is committed and sampled
(so memory is flat in program length and a committed speed is always one the tool can stop from).

Corner rule: two consecutive blocks carry speed through their junction only if they are the same
kind of motion (G94 feed with G94 feed, G93 with G93, G0 with G0) and the angle between the exit
tangent of the first and the entry tangent of the second is below ``corner_angle``; then the
junction speed is ``min(vmax_1, vmax_2)`` (a feed change decelerates to the lower feed before the
slower block) and also ``<= orient_acc * ipo_s / |k1 - k2|``, where ``k`` is the world angular rate
per metre of path (rad/m), so the TCP angular velocity jumps by at most one IPO cycle of
orient_acc. Every other junction is a stop (v = 0): sharper corners, dwells, rotation-only
blocks, G0 <-> G1 and G93 <-> G94 changes, program end, and the junction before a program stop
(an ``M0``, ``M1``, ``M6`` or ``M60`` event, :func:`redundpost.program.is_stop`: the controller
stops every axis there, so the tool decelerates to rest at the end of the block before it).

G93 (inverse time): the look-ahead plans with ``vmax = S / duration``; then the cruise speed is
solved so the block, with its planned entry/exit speeds, takes exactly ``duration``:
``vc^2 - (a T + v0 + v1) vc + a S + (v0^2 + v1^2) / 2 = 0`` (smaller root). The cruise speed is then
slightly above ``S / duration`` when the block has to accelerate. If no such profile exists within
``path_acc`` (or the orientation cap), the block runs in its minimum time, longer than programmed.

Feed caps (``TimeLaw.caps``, per source line, from :mod:`redundpost.feedlimit`) lower a block's
``vcap`` and ``acc`` before planning, and the speed of the junction into it (``vj``: where the
joint velocity jumps with the tangent or orientation-rate change at a smooth corner), so the
look-ahead slows its neighbours down into it; the geometry is unchanged.

S-curve (``path_jerk`` set): each block's profile is the jerk-limited 7-segment (or reduced)
profile of :mod:`redundpost.path.scurve` between the same junction speeds, planned by the same
look-ahead and corner rule with the jerk-limited reach in place of ``sqrt(v^2 + 2 a S)``. A
block's jerk is ``path_jerk (acc / path_acc)^(3/2)`` (``acc`` its acceleration after the
orientation and feed caps; rotation-only blocks: ``orient_acc`` in place of ``path_acc`` and
``path_jerk orient_acc / path_acc`` in rad/s^3), so a block slowed in time by lambda keeps its
shape (speeds x lambda, accelerations x lambda^2, jerk x lambda^3: the time-scaling argument
of :mod:`redundpost.feedlimit` holds for S-curves too).

Limits come from the machine TOML (:meth:`TimeLaw.from_machine`), the one place they are defaulted.

Compiled (C in ``redundpost/native/timelaw.c``, ``lookahead.c`` and ``scurve.c``, one
call per batch or look-ahead window): the per-block limits (:func:`block_limits`), the corner rule
(:func:`_junction_limits`, around numpy's ``arccos``), the look-ahead passes (:func:`_passes`, and
with the S-curve's reach :data:`_scurve_passes`) and the profiles (:func:`_profiles`; the S-curve's
in :func:`redundpost.path.scurve.profiles`), each the one implementation of its step; their Python
and numpy references are in tests/oracles/timelaw.py (the passes' loops, the reach, the profiles),
which the tests compare them with.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from redundpost.errors import UsageError
from redundpost.rotations import acos
from redundpost.path.scurve import profiles as scurve_profiles
from redundpost import native
from redundpost.program import Event, is_stop

# motion modes for the corner rule; only equal modes below _ORIENT may carry speed
_FEED, _INVERSE, _RAPID, _ORIENT, _DWELL = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class TimeLaw:
    """Machine limits for the time law, SI."""

    ipo_s: float  # IPO clock, s
    path_acc: float  # m/s^2, tangential path acceleration limit (also caps v^2 k on arcs)
    rapid_speed: float  # m/s, G0 path speed
    orient_speed: float  # rad/s, limit of the TCP rotation rate
    orient_acc: float  # rad/s^2
    corner_angle: float  # rad: smoother junctions carry speed, sharper ones stop
    path_jerk: float | None = None  # m/s^3: None = trapezoids; a value = jerk-limited S-curves
    # (redundpost.path.scurve; the machine's [path] jerk_mm_s3 with s_curve or --s-curve / --path-jerk)
    lookahead: int = 4096  # blocks in the look-ahead buffer (the first half is committed per pass);
    # 256 was too short for CAM point clouds: 0.001 mm blocks at F3000 ran at half the feed
    caps: dict | None = None  # source line -> (path speed cap, path acceleration cap, junction
    # speed cap): m/s, m/s^2 (rad/s, rad/s^2 for a rotation-only block) and m/s, set where an axis
    # cannot follow the programmed feed (redundpost.feedlimit); every block of that line is held
    # below the first two, and the junction into it (when it carries speed) below the third

    @classmethod
    def from_machine(cls, m, ipo_s: float | None = None, *, s_curve: bool = False,
                     path_jerk_mm_s3: float | None = None, **overrides) -> "TimeLaw":  # m: Machine
        """The machine file's ``[path]`` limits (``m.defaults.path``) at its IPO clock (``ipo_s``
        overrides it). The S-curve law is on where the file's ``s_curve`` says so, with ``s_curve``
        (``--s-curve``) or with a path jerk given in mm/s^3 (``--path-jerk``, which implies it; one
        that is not a positive finite number is a UsageError). Other keywords override fields."""
        t = m.defaults.path
        jerk = t.path_jerk
        if path_jerk_mm_s3 is not None:
            if not (math.isfinite(path_jerk_mm_s3) and path_jerk_mm_s3 > 0):
                raise UsageError(f"--path-jerk must be a positive number of mm/s^3, got {path_jerk_mm_s3:g}")
            jerk = path_jerk_mm_s3 / 1000.0
        on = t.s_curve or s_curve or path_jerk_mm_s3 is not None
        base = dict(ipo_s=m.ipo_s if ipo_s is None else ipo_s, path_acc=t.path_acc, rapid_speed=t.rapid_speed,
                    orient_speed=t.orient_speed, orient_acc=t.orient_acc, corner_angle=t.corner_angle,
                    path_jerk=jerk if on else None)
        base.update(overrides)
        return cls(**base)

    @property
    def s_curve(self) -> bool:
        """Whether the blocks are jerk-limited S-curves (``path_jerk`` set)."""
        return self.path_jerk is not None


# --------------------------------------------------------------------------------------------
# block table: struct of arrays for a run of consecutive motion blocks


@dataclass
class _Blocks:
    a: dict[str, np.ndarray]
    events: list[list[Event]]

    def __len__(self) -> int:
        return len(self.events)

    def take(self, sl: slice) -> _Blocks:
        return _Blocks({k: v[sl] for k, v in self.a.items()}, self.events[sl])

    @staticmethod
    def concat(parts: list[_Blocks], keys: tuple[str, ...] | None = None) -> _Blocks:
        """The blocks of ``parts`` in order (only the arrays ``keys``, default all); one part is
        returned as it is (no copy)."""
        if len(parts) == 1:
            return parts[0] if keys is None else _Blocks({k: parts[0].a[k] for k in keys}, parts[0].events)
        names = parts[0].a.keys() if keys is None else keys
        return _Blocks({k: np.concatenate([p.a[k] for p in parts]) for k in names}, [e for p in parts for e in p.events])

    @staticmethod
    def split(parts: list[_Blocks], n: int) -> tuple[_Blocks, list[_Blocks]]:
        """The first ``n`` blocks of ``parts`` joined, and the parts after them (views)."""
        head: list[_Blocks] = []
        rest: list[_Blocks] = []
        need = n
        for p in parts:
            if need >= len(p):
                head.append(p)
                need -= len(p)
            elif need > 0:
                head.append(p.take(slice(0, need)))
                rest.append(p.take(slice(need, None)))
                need = 0
            else:
                rest.append(p)
        return _Blocks.concat(head), rest


_limits = native.function("rp_block_limits", None, native.F64, native.INT, *[native.F64] * 3, native.U8, native.INT,
                          native.F64, *[native.DOUBLE] * 4, native.F64, native.I64)


def block_limits(tab: np.ndarray, geom: dict[str, np.ndarray], law: TimeLaw) -> dict[str, np.ndarray]:
    """Speed limits of each block of a block table (:data:`redundpost.path.geometry.TABLE`) with
    its geometry (:func:`redundpost.path.geometry.block_geometry`), per the module docstring:
    ``vcap`` (the orientation cap ``orient_speed S / theta``, the arc cap ``sqrt(path_acc / k)``
    and the feed caps), ``acc`` (``path_acc``, the orientation cap ``orient_acc S / theta``, the
    feed caps), ``vmax`` (F, the rapid speed or ``S / duration``, below ``vcap``; 0 for a dwell),
    ``mode`` (the corner rule's motion kinds), ``dur`` (s; NaN unless G93 or a dwell), ``vj``
    (junction cap into the block) and ``jerk`` (NaN for trapezoids); rotation-only blocks in rad.
    The per-block arithmetic is C (redundpost/native/timelaw.c), the numpy expressions it replaced
    operation for operation."""
    tab = np.ascontiguousarray(tab, dtype=float)
    n = len(tab)
    if law.caps:  # feed held back where an axis cannot follow (redundpost.feedlimit)
        # each block's line looked up among the capped lines at once (sorted keys, binary search)
        keys = np.array(sorted(law.caps), dtype=np.int64)
        table = np.array([[*law.caps[k][:2], law.caps[k][2] if len(law.caps[k]) > 2 else np.inf] for k in keys.tolist()],
                         float).reshape(-1, 3)
        line = tab[:, 21].astype(np.int64)  # int(x) of each line number, as a dict key
        at = np.minimum(np.searchsorted(keys, line), len(keys) - 1)
        hit = keys[at] == line
        rows = np.where(hit[:, None], table[at], np.inf)
        caps = np.ascontiguousarray(rows[:, :2].T)
        vj = np.ascontiguousarray(rows[:, 2])
    else:
        vj = np.full(n, np.inf)  # speed cap of the junction into each block
        caps = vj
    buf, mode = np.empty((4, n)), np.empty(n, np.int64)
    _limits(tab, n, geom["S"], geom["theta"], geom["kappa"], geom["flags"][1:4].view(np.uint8),
            int(bool(law.caps)), caps, law.orient_speed, law.orient_acc, law.path_acc, law.rapid_speed, buf, mode)
    out = dict(vcap=buf[0], acc=buf[1], vmax=buf[2], dur=buf[3], mode=mode)
    if law.path_jerk is not None:  # the block's jerk, scaled with its acceleration (module docstring)
        acc, rot_only = out["acc"], geom["rot_only"]
        o_jerk = law.path_jerk * law.orient_acc / law.path_acc
        # the ratio picked before the power, so the branch not taken cannot overflow (a huge
        # acceleration over orient_acc warned), the same value per block as either branch
        ratio = np.where(rot_only, acc / law.orient_acc, acc / law.path_acc)
        out["jerk"] = np.where(rot_only, o_jerk, law.path_jerk) * ratio ** 1.5
    else:
        out["jerk"] = np.full(n, np.nan)
    out["vj"] = vj
    return out


def uncovered(b: _Blocks, prof: dict[str, np.ndarray]) -> int | None:
    """Index of the first moving block whose planned profile cannot cover its length, or None.

    A profile never runs faster than the largest of its entry, cruise and exit speeds, so it
    covers at most ``max(v0, vc, v1) T``; a block whose bound falls short of ``S`` (or is NaN) was
    planned from degenerate time-law limits: a jerk or an acceleration so small (or a speed so
    low) that the arithmetic underflows (the S-curve's bisection for vc ends at 0, a profile of
    0 s), and sampling it would lose the block's motion without a word."""
    S = b.a["S"]
    peak = np.maximum(prof["vc"], np.maximum(prof["v0"], prof["v1"]))
    short = (S > 0) & ~(peak * prof["T"] >= S * (1.0 - _COVER_REL))
    hit = np.flatnonzero(short)
    return int(hit[0]) if len(hit) else None


_COVER_REL = 1e-9
"""Relative rounding a profile's covered length may fall short of its block's by (a correct
profile covers S to about 1e-15)."""


def limits_text(law: TimeLaw) -> str:
    """The time-law limits in the units of the machine TOML's [path] table, for messages."""
    text = (f"path acceleration {law.path_acc * 1000:g} mm/s^2, rapid speed {law.rapid_speed * 1000:g} mm/s, "
            f"orientation speed {np.degrees(law.orient_speed):g} deg/s, orientation acceleration "
            f"{np.degrees(law.orient_acc):g} deg/s^2")
    if law.path_jerk is not None:
        text += f", path jerk {law.path_jerk * 1000:g} mm/s^3"
    return text


# --------------------------------------------------------------------------------------------
# look-ahead


_junction_cos = native.function("rp_junction_cos", None, native.F64, native.F64, native.INT, native.F64)
_junction = native.function("rp_junction_limits", None, *[native.F64] * 4, native.I64, native.INT, native.DOUBLE,
                            native.DOUBLE, native.F64)


def _junction_limits(b: _Blocks, law: TimeLaw) -> np.ndarray:
    """Speed limit at each inner junction (len(b) - 1): the corner rule of the module docstring
    (compiled, redundpost/native/timelaw.c, around numpy's arccos: the numpy expressions it
    replaced, operation for operation)."""
    a = b.a
    n = len(b)
    if n < 2:
        return np.zeros(0)
    t_out, t_in, kw = (np.ascontiguousarray(a[k], dtype=float) for k in ("t_out", "t_in", "kw"))
    vmax, vj = np.ascontiguousarray(a["vmax"], dtype=float), np.ascontiguousarray(a["vj"], dtype=float)
    mode = np.ascontiguousarray(a["mode"], dtype=np.int64)
    if not (t_out.shape == t_in.shape == kw.shape == (n, 3) and vmax.shape == vj.shape == mode.shape == (n,)):
        raise ValueError("_junction_limits: block arrays do not match")
    ang = np.empty(n - 1)
    _junction_cos(t_out, t_in, n, ang)
    ang = acos(ang)  # redundpost.rotations': not the machine's C library's
    out = np.empty(n - 1)
    _junction(ang, vmax, vj, kw, mode, n, law.corner_angle, law.orient_acc * law.ipo_s, out)
    return out


def _halts(b: _Blocks) -> list[int]:
    """The blocks the controller stops every axis before: an M0, M1, M6 or M60 among the events
    that come before the block (:func:`redundpost.program.is_stop`)."""
    return [j for j, ev in enumerate(b.events) if ev and any(is_stop(e) for e in ev)]


def _plan(b: _Blocks, v_in: float, law: TimeLaw) -> np.ndarray:
    """Junction speeds v[0..n] (v[0] = v_in, v[n] = 0) by a backward then a forward pass; 0 at
    the entry of a block a program stop comes before (:func:`_halts`)."""
    n = len(b)
    halts = _halts(b)
    if law.path_jerk is not None:  # S-curves: the jerk-limited reach (redundpost.path.scurve)
        lim_s = np.concatenate([[v_in], _junction_limits(b, law), [0.0]])
        lim_s[halts] = 0.0
        S, acc, jerk = (np.ascontiguousarray(b.a[k], dtype=float) for k in ("S", "acc", "jerk"))
        if not S.shape == acc.shape == jerk.shape == (n,):
            raise ValueError("_plan: block arrays do not match")
        _scurve_passes(lim_s, S, acc, jerk, n, v_in, 2.0, 3.0, 1.0 / 3.0)
        return lim_s
    lim_a = np.concatenate([[v_in], _junction_limits(b, law), [0.0]])
    lim_a[halts] = 0.0
    reach2 = 2.0 * b.a["acc"] * b.a["S"]  # v_out^2 - v_in^2 bound per block
    _passes(lim_a, reach2, v_in, 2.0, 0.5)
    return lim_a


_scurve_passes = native.function("rp_scurve_passes", None, *[native.F64] * 4, native.INT, *[native.DOUBLE] * 4)
"""rp_scurve_passes(lim, S, acc, jerk, n, v_in, 2.0, 3.0, 1 / 3): the S-curve look-ahead passes in
place on lim (n + 1): :func:`_passes` with the jerk-limited reach of a transition (module docstring
of :mod:`redundpost.path.scurve`) in place of ``sqrt(u^2 + 2 a S)``, each junction lowered only
where its neighbour is slower (redundpost/native/lookahead.c; the exponents are arguments so the
compiler keeps the ``pow`` calls; the Python reference is ``scurve_lookahead_passes`` in
tests/oracles/timelaw.py)."""


_rp_passes = native.function("rp_lookahead_passes", None, native.F64, native.F64, native.INT, native.DOUBLE,
                             native.DOUBLE, native.DOUBLE)


def _passes(lim: np.ndarray, reach2: np.ndarray, v_in: float, two: float, half: float) -> None:
    """The two look-ahead passes of the trapezoid law in place on the float64 arrays ``lim`` (n + 1)
    and ``reach2`` (n): backward ``lim[j] = min(lim[j], sqrt(lim[j + 1]^2 + reach2[j]))`` (the speed
    block j can enter with and still reach lim[j + 1]), then forward from ``v_in``; compiled
    (redundpost/native/lookahead.c; the Python loops are ``lookahead_passes`` in
    tests/oracles/timelaw.py). It calls the C library's ``pow``, which Python's ``**`` calls too, so
    ``x ** 2`` and ``x ** 0.5`` give Python's values to the bit (``x * x`` and ``sqrt`` differ from
    them in the last bit for about 1 value in 1000 here); ``two`` (2.0) and ``half`` (0.5) are
    arguments so the compiler cannot turn ``pow`` into those."""
    if len(lim) != len(reach2) + 1:
        raise ValueError(f"lim needs {len(reach2) + 1} entries, has {len(lim)}")
    _rp_passes(lim, reach2, len(reach2), v_in, two, half)


_PLAN_KEYS = ("mode", "t_out", "t_in", "kw", "vmax", "vj", "acc", "S", "jerk")
"""The block arrays :func:`_plan` reads."""


def _lookahead(stream: Iterator[_Blocks], law: TimeLaw) -> Iterator[tuple[_Blocks, np.ndarray, np.ndarray]]:
    """Yield committed (blocks, v0, v1) batches; the buffer never exceeds about law.lookahead blocks.

    The buffer is the list of batches it holds: the planning arrays of all of them are joined per
    pass, the rest of a block's arrays only once it is committed (a committed half that is one
    batch, as in a program without dropped blocks, is not copied at all)."""
    window = max(2, law.lookahead)
    half = window // 2
    parts: list[_Blocks] = []
    count = 0
    v_in = 0.0
    for new in stream:
        parts.append(new)
        count += len(new)
        while count >= window:
            v = np.array(_plan(_Blocks.concat(parts, _PLAN_KEYS), v_in, law))
            head, parts = _Blocks.split(parts, half)
            count -= half
            yield head, v[:half], v[1:half + 1]
            v_in = float(v[half])
    if count:
        v = np.array(_plan(_Blocks.concat(parts, _PLAN_KEYS), v_in, law))
        yield _Blocks.concat(parts), v[:-1], v[1:]


# --------------------------------------------------------------------------------------------
# the profile of each block


def _profiles(b: _Blocks, v0: np.ndarray, v1: np.ndarray, law: TimeLaw | None = None) -> dict[str, np.ndarray]:
    """Trapezoid per block: cruise speed vc, phase times ta, tc, td, total T (s); with
    ``law.path_jerk`` the S-curve of :func:`redundpost.path.scurve.profiles` (keys Ta, Tc, Td, ...)."""
    a, S, dur = b.a["acc"], b.a["S"], b.a["dur"]
    if law is not None and law.path_jerk is not None:
        timed = ~np.isnan(dur) & (S > 0)
        return scurve_profiles(v0, v1, np.where(timed, b.a["vcap"], b.a["vmax"]), S, a, b.a["jerk"], dur)
    n = len(S)
    cols = [np.ascontiguousarray(x, dtype=float) for x in (b.a["vmax"], b.a["vcap"], a, S, dur, v0, v1)]
    if any(x.shape != (n,) for x in cols):
        raise ValueError("_profiles: block arrays do not match")
    out = np.empty((5, n))
    _trapezoids(*cols, n, out)
    return dict(vc=out[0], ta=out[1], tc=out[2], td=out[3], T=out[4], v0=v0, v1=v1)


_trapezoids = native.function("rp_trapezoid_profiles", None, *[native.F64] * 7, native.INT, native.F64)
"""rp_trapezoid_profiles(vmax, vcap, acc, S, dur, v0, v1, n, out): the trapezoid profiles of
blocks (cruise speed, G93's exact-time speed by the cancellation-free root) in one compiled pass (redundpost/native/timelaw.c, operation for operation; out
(5, n): vc, ta, tc, td, T)."""


