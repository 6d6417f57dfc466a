"""The path layer's compiled kernels (redundpost/native/geometry.c, timelaw.c) against the numpy
expressions they replaced, written out here as the reference: the same bits for every array.

The reference is the vectorised code the sampler ran before the port (rotations.abc_to_matrix,
log3, skew, np.matmul, geometry.arc_geometry, the corner rule, the trapezoid and G93 profiles);
the C code has to match it operation for operation, since golden files depend on every bit. The
tables are random and hold every kind of row: lines, rapids, G93 blocks, dwells, arcs in three
planes with full turns, zero-length blocks, rotation-only blocks, half-turn rotations (log3's
near-pi branch), repeated poses.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from redundpost.path import timelaw
from redundpost.path.geometry import KIND, arc_geometry, block_geometry
from redundpost.path.timelaw import TimeLaw, _Blocks, _junction_limits, _lookahead, _profiles, block_limits
from redundpost.rotations import abc_to_matrix, log3, skew
from redundpost.program import Event

from oracles.timelaw import scurve_profiles, trapezoid_profiles

LAW = TimeLaw(ipo_s=0.004, path_acc=2.0, rapid_speed=1.0, orient_speed=1.0, orient_acc=5.0, corner_angle=0.05)


def random_table(n: int, seed: int) -> np.ndarray:
    """Block table rows (geometry.TABLE) of a chained random program with every kind of row."""
    rng = np.random.default_rng(seed)
    tab = np.zeros((n, 22))
    pose = np.zeros(6)
    for i in range(n):
        r = rng.random()
        end = pose.copy()
        kind = KIND["line"]
        if r < 0.08:
            end[3] += math.pi  # a half turn: log3 near pi
        elif r < 0.14:
            end[3:] = rng.uniform(-math.pi, math.pi, 3)
        elif r < 0.2:
            pass  # repeated pose: zero length, no rotation
        elif r < 0.26:
            end[3:] += rng.normal(0, 0.05, 3)  # rotation only
        elif r < 0.3:
            kind = KIND["dwell"]
        else:
            end += np.concatenate([rng.normal(0, 0.003, 3), rng.normal(0, 0.01, 3)])
        if kind == KIND["line"] and rng.random() < 0.1:
            kind = KIND["arc"]
            end[:3] = pose[:3] + rng.normal(0, 0.01, 3)
            tab[i, 12:15] = pose[:3] + rng.normal(0, 0.01, 3)
            tab[i, 18], tab[i, 19], tab[i, 20] = rng.integers(0, 3), rng.random() < 0.5, rng.integers(0, 2)
        elif kind == KIND["line"] and rng.random() < 0.05:
            kind = KIND["rapid"]
        tab[i, 0:6], tab[i, 6:12] = pose, end
        tab[i, 15] = kind
        tab[i, 16] = np.nan if kind in (KIND["rapid"], KIND["dwell"]) else rng.uniform(0.005, 0.2)
        tab[i, 17] = np.nan
        if kind == KIND["dwell"]:
            tab[i, 17] = rng.choice([0.0, 0.1])
        elif kind in (KIND["line"], KIND["arc"]) and rng.random() < 0.05:
            tab[i, 16], tab[i, 17] = np.nan, rng.uniform(0.01, 0.5)  # G93
        tab[i, 21] = i + 2
        pose = end if kind != KIND["dwell"] else pose
    return tab


def reference_geometry(tab: np.ndarray) -> dict[str, np.ndarray]:
    """The numpy code of the sampler's block preparation before the port."""
    start, end, center = tab[:, 0:6], tab[:, 6:12], tab[:, 12:15]
    kind = tab[:, 15]
    is_dwell, is_arc = kind == KIND["dwell"], kind == KIND["arc"]
    dur = tab[:, 17]
    p0, p1 = start[:, :3], np.where(is_dwell[:, None], start[:, :3], end[:, :3])
    R0 = abc_to_matrix(start[:, 3], start[:, 4], start[:, 5])
    R1 = np.where(is_dwell[:, None, None], R0, abc_to_matrix(end[:, 3], end[:, 4], end[:, 5]))
    w = log3(np.swapaxes(R0, 1, 2) @ R1)
    theta = np.linalg.norm(w, axis=1)
    axis = w / np.where(theta > 0, theta, 1.0)[:, None]
    K = skew(axis)
    RK = R0 @ K
    RKK = RK @ K
    rows = np.flatnonzero(is_arc)
    arc = {k: np.zeros((len(tab), *v.shape[1:])) for k, v in
           arc_geometry(p0[:1], p1[:1], center[:1], np.array([2]), np.array([False]), np.array([0.0])).items()}
    if len(rows):
        sub = arc_geometry(p0[rows], p1[rows], center[rows], tab[rows, 18].astype(np.int64), tab[rows, 19] != 0,
                           tab[rows, 20])
        for k, v in sub.items():
            arc[k][rows] = v
    d = p1 - p0
    line_len = np.linalg.norm(d, axis=1)
    line_dir = d / np.where(line_len > 0, line_len, 1.0)[:, None]
    length = np.where(is_arc, arc["arc_len"], line_len)
    trans = (length > 1e-9) & ~is_dwell
    rot_only = ~trans & (theta > 1e-9) & ~is_dwell
    is_arc = is_arc & trans
    keep = trans | rot_only | (is_dwell & (np.nan_to_num(dur) > 0))
    S = np.where(trans, length, np.where(rot_only, theta, 0.0))
    t_in = np.where(is_arc[:, None], arc["arc_tin"], line_dir)
    t_out = np.where(is_arc[:, None], arc["arc_tout"], line_dir)
    kw = np.where(trans[:, None], (R0 @ w[:, :, None])[:, :, 0] / np.where(S > 0, S, 1.0)[:, None], 0.0)
    return dict(p0=p0, p1=p1, R0=R0, R1=R1, RK=RK, RKK=RKK, theta=theta, S=S, trans=trans, rot_only=rot_only,
                is_arc=is_arc, keep=keep, t_in=t_in, t_out=t_out, kw=kw, kappa=arc["kappa"],
                **{k: arc[k] for k in ("base", "ei", "ej", "r0", "r1", "th0", "dth", "dh", "en")})


def reference_limits(tab: np.ndarray, g: dict[str, np.ndarray], law: TimeLaw) -> dict[str, np.ndarray]:
    kind, feed, dur = tab[:, 15], tab[:, 16], tab[:, 17]
    is_dwell, is_rapid = kind == KIND["dwell"], kind == KIND["rapid"]
    trans, rot_only, is_arc, theta, S = g["trans"], g["rot_only"], g["is_arc"], g["theta"], g["S"]
    rot_per_s = theta / np.where(S > 0, S, 1.0)
    with np.errstate(divide="ignore"):
        o_cap_v = np.where(trans & (theta > 0), law.orient_speed / rot_per_s, np.inf)
        o_cap_a = np.where(trans & (theta > 0), law.orient_acc / rot_per_s, np.inf)
        k_cap = np.where(is_arc & (g["kappa"] > 0), np.sqrt(law.path_acc / g["kappa"]), np.inf)
    vcap = np.where(rot_only, law.orient_speed, np.minimum(o_cap_v, k_cap))
    acc = np.where(rot_only, law.orient_acc, np.minimum(law.path_acc, o_cap_a))
    timed = ~np.isnan(dur) & ~is_dwell
    prog_v = np.where(timed, S / np.where(timed, dur, 1.0),
                      np.where(rot_only, np.inf, np.where(is_rapid, law.rapid_speed, feed)))
    vj = np.full(len(tab), np.inf)
    if law.caps:
        capped = [law.caps.get(int(x), (np.inf, np.inf, np.inf)) for x in tab[:, 21]]
        vcap = np.minimum(vcap, np.array([c[0] for c in capped]))
        acc = np.minimum(acc, np.array([c[1] for c in capped]))
        vj = np.array([c[2] if len(c) > 2 else np.inf for c in capped])
    vmax = np.where(is_dwell, 0.0, np.minimum(prog_v, vcap))
    mode = np.where(is_dwell, 4, np.where(rot_only, 3, np.where(is_rapid, 2, np.where(timed, 1, 0))))
    return dict(vcap=vcap, acc=acc, vmax=vmax, vj=vj, mode=mode, dur=np.where(timed | is_dwell, dur, np.nan))


def reference_junctions(a: dict[str, np.ndarray], law: TimeLaw) -> np.ndarray:
    m0, m1 = a["mode"][:-1], a["mode"][1:]
    cosang = np.clip((a["t_out"][:-1] * a["t_in"][1:]).sum(1), -1.0, 1.0)
    smooth = np.arccos(cosang) < law.corner_angle
    dk = np.linalg.norm(a["kw"][:-1] - a["kw"][1:], axis=1)
    with np.errstate(divide="ignore"):
        lim_o = np.where(dk > 0, law.orient_acc * law.ipo_s / dk, np.inf)
    v = np.minimum(np.minimum(np.minimum(a["vmax"][:-1], a["vmax"][1:]), lim_o), a["vj"][1:])
    return np.where((m0 == m1) & (m0 < 3) & smooth, v, 0.0)


def same(x: np.ndarray, y: np.ndarray) -> bool:
    x, y = np.asarray(x), np.asarray(y)
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()


@pytest.mark.parametrize("seed", range(6))
def test_block_geometry_and_limits_equal_the_numpy_code(seed: int) -> None:
    tab = random_table(3000, seed)
    caps = {k: (0.01 + 0.001 * (k % 7), 0.5 + 0.1 * (k % 3), 0.005 * (k % 4)) for k in range(3, 3000, 5)}
    g, ref = block_geometry(tab), reference_geometry(tab)
    assert ref["keep"].sum() < len(tab) and ref["is_arc"].any() and (ref["theta"] > 3.14).any()
    for key, want in ref.items():
        got = g[key]
        if key in ("kappa",) or key in ("base", "ei", "ej", "r0", "r1", "th0", "dth", "dh", "en"):
            rows = tab[:, 15] == KIND["arc"]  # only arc rows are defined (and read)
            got, want = got[rows], want[rows]
        assert same(got, want), key
    for law in (LAW, replace(LAW, caps=caps)):
        lim, want = block_limits(tab, g, law), reference_limits(tab, ref, law)
        for key in want:
            assert same(lim[key], want[key]), key


@pytest.mark.parametrize("seed", range(4))
def test_junction_limits_and_profiles_equal_the_numpy_code(seed: int) -> None:
    tab = random_table(2500, 10 + seed)
    g = block_geometry(tab)
    a = dict(g, **block_limits(tab, g, LAW))
    keep = a.pop("keep")
    a = {k: v[keep] for k, v in a.items() if k != "flags"}
    b = _Blocks(a, [()] * int(keep.sum()))
    assert same(_junction_limits(b, LAW), reference_junctions(a, LAW))
    rng = np.random.default_rng(seed)
    v = rng.random(len(b) + 1) * np.minimum(a["vmax"].max(), 0.3)
    v[rng.random(len(v)) < 0.3] = 0.0
    v0, v1 = v[:-1], v[1:]
    assert (~np.isnan(a["dur"]) & (a["S"] > 0)).any()  # G93 rows: the inverse-time root
    got, want = _profiles(b, v0, v1), trapezoid_profiles(b, v0, v1)
    for key in ("vc", "ta", "tc", "td", "T"):
        assert same(got[key], want[key]), key


def old_lookahead(stream, law):
    """The look-ahead before the port: one joined buffer, every array copied on each pass."""
    window = max(2, law.lookahead)
    half = window // 2
    buf, v_in = None, 0.0

    def join(x, y):
        if x is None or len(x) == 0:
            return y
        return _Blocks({k: np.concatenate([x.a[k], y.a[k]]) for k in x.a}, x.events + y.events)

    for new in stream:
        buf = join(buf, new)
        while len(buf) >= window:
            v = np.array(timelaw._plan(buf, v_in, law))
            yield buf.take(slice(0, half)), v[:half], v[1:half + 1]
            v_in = float(v[half])
            buf = buf.take(slice(half, None))
    if buf is not None and len(buf):
        v = np.array(timelaw._plan(buf, v_in, law))
        yield buf, v[:-1], v[1:]


@pytest.mark.parametrize("lookahead", [7, 64, 1000])
def test_lookahead_over_a_list_of_batches_equals_one_joined_buffer(lookahead: int) -> None:
    """Batches of unequal length (dropped blocks), windows that cut them anywhere: the same
    committed blocks and junction speeds as the joined buffer of before."""
    law = replace(LAW, lookahead=lookahead)
    batches = []
    for seed in range(8):
        tab = random_table(700, 20 + seed)
        g = block_geometry(tab)
        a = dict(g, **block_limits(tab, g, law), line=tab[:, 21].astype(np.int64))
        keep = a.pop("keep")
        del a["flags"], a["kappa"]
        a = {k: v[keep] for k, v in a.items()}
        batches.append(_Blocks(a, [[Event("comment", f"batch {seed}", 0)]] * int(keep.sum())))
    new, old = list(_lookahead(iter(batches), law)), list(old_lookahead(iter(batches), law))
    assert len(new) == len(old) > 8
    for (b1, v0, v1), (b2, w0, w1) in zip(new, old):
        assert same(v0, w0) and same(v1, w1) and b1.events == b2.events
        assert set(b1.a) == set(b2.a) and all(same(b1.a[k], b2.a[k]) for k in b2.a)


@pytest.mark.parametrize("seed", range(4))
def test_scurve_profiles_equal_the_numpy_code(seed: int) -> None:
    """The jerk-limited profiles (bisections, G93 timing, dwells) against their numpy version."""
    from redundpost.path.scurve import profiles

    rng = np.random.default_rng(40 + seed)
    n = 3000
    S = rng.choice([0.0, 1e-6, 1e-3, 0.01, 0.3], n) * rng.random(n)
    v0, v1 = (rng.random(n) * rng.choice([0.0, 0.01, 0.2], n) for _ in range(2))
    vmax = np.maximum(np.maximum(v0, v1), rng.random(n) * 0.3) * rng.choice([1.0, np.inf], n, p=[0.9, 0.1])
    a, j = rng.uniform(0.5, 3.0, n), rng.uniform(5.0, 40.0, n)
    dur = np.where(rng.random(n) < 0.2, rng.uniform(1e-3, 2.0, n), np.nan)
    got, want = profiles(v0, v1, vmax, S, a, j, dur), scurve_profiles(v0, v1, vmax, S, a, j, dur)
    assert (~np.isnan(dur) & (S > 0)).any() and (S == 0).any()
    assert set(got) == set(want)
    for key in want:
        assert same(got[key], want[key]), key


@pytest.mark.parametrize("seed", range(4))
def test_scurve_lookahead_passes_equal_the_python_loops(seed: int) -> None:
    """The compiled S-curve look-ahead (the reach per junction, both branches of it) against the
    Python loops of tests/oracles/timelaw.py, within a relative 1e-12 (stops and infinite caps
    exact), on random limits with stops, infinite caps and short and long blocks."""
    from oracles.timelaw import scurve_lookahead_passes
    from redundpost.path.timelaw import _scurve_passes

    rng = np.random.default_rng(60 + seed)
    n = 2000
    lim = np.concatenate([[0.1], rng.random(n - 1) * rng.choice([1e-3, 0.1, 1.0, np.inf], n - 1), [0.0]])
    lim[rng.random(n + 1) < 0.2] = 0.0
    S = rng.random(n) * rng.choice([0.0, 1e-7, 1e-4, 1e-2, 1.0], n)
    acc, jerk = rng.uniform(0.5, 3.0, n), rng.uniform(5.0, 40.0, n)
    expected = np.array(scurve_lookahead_passes(lim.tolist(), S.tolist(), acc.tolist(), jerk.tolist(), 0.1))
    _scurve_passes(lim, S, acc, jerk, n, 0.1, 2.0, 3.0, 1.0 / 3.0)
    np.testing.assert_allclose(lim, expected, rtol=1e-12, atol=0.0)
    assert np.array_equal(lim == 0.0, expected == 0.0) and np.array_equal(np.isinf(lim), np.isinf(expected))
    assert 0 < np.count_nonzero((0 < expected) & (expected < 1))


def test_compiled_scurve_samples_equal_the_numpy_evaluation(monkeypatch) -> None:
    """The S-curve pieces through the compiled kernels against the numpy evaluation (scurve.evaluate
    and the pose arithmetic): the same bytes for every array, on a program with every kind of block."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_sampling import _mixed_program, sample_all

    from redundpost.path import sampler

    items = _mixed_program()
    law = replace(LAW, lookahead=512, path_jerk=20.0)
    monkeypatch.setattr(sampler, "COMPILED_MIN_SAMPLES", 0)
    compiled = sample_all(items, law)
    monkeypatch.setattr(sampler, "COMPILED_MIN_SAMPLES", 1 << 60)
    reference = sample_all(items, law)
    assert len(compiled) > 20000
    for key in ("t", "p", "R", "line", "v", "block_end", "omega"):
        assert same(getattr(compiled, key), getattr(reference, key)), key
