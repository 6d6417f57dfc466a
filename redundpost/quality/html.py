"""The visual report (``convert --html`` / ``verify --html``): one self-contained HTML page.

What the page shows, and where each number comes from:

- at the top the verdict and the report's numbers (convert: the JSON report's; verify: the
  verify result's) with the failed checks, the joint program's header, the written poses over
  tolerance (verify: joint line; source line, time, deviation), and what was decimated;
- a 3D view (world frame, mm) of the machine playing the program: every prismatic joint of the
  TCP's chain as a rail (its travel between the joint limits, the joints before it at home) with
  a carriage box at its position; the arm as a polyline through the joint origins of the TCP's
  kinematic chain (Pinocchio ``oMi`` of each joint from the root to the TCP frame's parent joint,
  then the TCP frame, ``forwardKinematics`` at each displayed sample's joint values); the tool as
  the last segment, from the last joint origin to the TCP; the program frame as an x/y/z triad;
  the written path (FK of the joint program's blocks and of the joint-linear midpoints between
  them: convert's emitted check, verify's path check) coloured by its distance to the programmed
  path, on a scale from 0 to the verdict's path tolerance (red at or above it; a button rescales
  to the largest deviation), the five worst places marked, the poses over tolerance as red
  crosses; play / pause, a time slider and a speed factor;
- plots over time: every axis (output units) with its limits (the rail is the first prismatic
  axis), the rail plan's corridor (``--rail plan``, convert: the band of rail positions from which
  the arm reaches each pose, :mod:`redundpost.solver.railplan`) with the rail's path through it, the CLIK path error (the paper's Fig. 3: e_x, e_y, e_z and the norm; convert only), the
  written program's position and orientation deviation with the tolerance, V-dot (the paper's
  Fig. 4: eq. 14 measured, eq. 16 model; convert only: verify has no CLIK run), and the feed:
  the programmed F of each source block against the planned path speed of the time law
  (convert) or the achieved mean TCP speed between displayed poses (verify), mm/min.

Long runs are decimated by a :class:`~redundpost.quality.trace.Trace` (peaks of the error columns
kept, poses real samples); the 3D animation uses at most :data:`MAX_FRAMES` of the displayed
samples. Everything (plotly.js, the page's own script, the data) is inline: the page opens from a
file share or an e-mail without network. Deterministic: the same run gives the same bytes.

Needs plotly (``pip install 'redundpost[html]'``); :func:`require_plotly` says so (exit 2).
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pinocchio as pin

from redundpost.errors import UsageError
from redundpost.files import written
from redundpost.machine.model import Machine
from redundpost.pipeline import InputOptions, read_program
from redundpost.program import Event, Segment
from redundpost.quality.trace import Recording, Trace

MAX_FRAMES = 4096  # 3D animation frames at most (each: the arm's points as float32)
BUDGET = 8192  # trace buckets at most (plots and path)
WORST = 5  # worst points marked in the 3D view


def require_plotly() -> None:
    """UsageError (exit 2) with the install hint when plotly is missing; checked before a run."""
    try:
        import plotly  # noqa: F401
    except ImportError:
        raise UsageError("--html needs plotly: pip install 'redundpost[html]'") from None


def check_target(target: Path, inputs: Iterable[str | Path]) -> None:
    """Before a run: plotly is there, ``target`` is not a folder and not one of the ``inputs``."""
    require_plotly()
    if Path(target).is_dir():
        raise UsageError(f"--html {target} is a folder, not a file")
    for other in inputs:
        if Path(target).resolve() == Path(other).resolve():
            raise UsageError(f"--html {target} would overwrite {other}")


def convert_trace(m: Machine, budget: int = BUDGET) -> Trace:
    """Columns a conversion records: t s, source line, q (model order, SI), desired position m
    (program frame), planned speed m/s, position error norm mm and angle deg (max), e_x e_y e_z mm
    (largest magnitude), V' measured and model, and the worst sample's position, line and time."""
    return Trace({"t": (0, "first"), "line": (0, "first"), "q": (m.model.nq, "first"), "p": (3, "first"),
                  "v": (0, "first"), "err": (0, "max"), "ang": (0, "max"), "e": (3, "absmax"),
                  "vdot_meas": (0, "absmax"), "vdot_model": (0, "absmax"),
                  "pw": (3, "at:err"), "lw": (0, "at:err"), "tw": (0, "at:err")}, budget)


def verify_trace(m: Machine, budget: int = BUDGET) -> Trace:
    """Columns verify records per pose (blocks and midpoints): t s, joint line, source line, q,
    FK position m, deviation mm and deg (max), and the worst pose's position, lines and time."""
    return Trace({"t": (0, "first"), "line": (0, "first"), "src": (0, "first"), "q": (m.model.nq, "first"),
                  "p": (3, "first"), "err": (0, "max"), "ang": (0, "max"),
                  "pw": (3, "at:err"), "lw": (0, "at:err"), "sw": (0, "at:err"), "tw": (0, "at:err")}, budget)


# --- geometry ---------------------------------------------------------------------------------


class _Skeleton:
    """The TCP's joint chain of a machine and its points in the world frame (mm) for joint values q."""

    def __init__(self, m: Machine) -> None:
        self.m = m
        self.data = m.model.createData()
        j, chain = m.model.frames[m.tcp_fid].parentJoint, []
        while j > 0:
            chain.append(j)
            j = m.model.parents[j]
        self.chain = chain[::-1]
        self.rails = [j for j in self.chain if m.model.joints[j].shortname().startswith("JointModelP")]

    def points(self, q: np.ndarray) -> np.ndarray:
        """(len(chain) + 1, 3) mm: each chain joint's origin, then the TCP."""
        model, data = self.m.model, self.data
        pin.forwardKinematics(model, data, q)
        tcp = pin.updateFramePlacement(model, data, self.m.tcp_fid).translation
        return np.array([data.oMi[j].translation for j in self.chain] + [tcp]) * 1000.0

    def rail_ends(self, j: int) -> np.ndarray:
        """(2, 3) mm: a prismatic joint's origin at its lower and upper limit (the others at home)."""
        qi = self.m.model.joints[j].idx_q
        axis = next(ax for ax in self.m.axes if ax.q_index == qi)  # every joint has an axis (machine loader)
        out = []
        for value in (axis.lower, axis.upper):
            q = self.m.q_home.copy()
            q[qi] = value
            out.append(self.points(q)[self.chain.index(j)])
        return np.array(out)


def _world(m: Machine, p_m: np.ndarray) -> np.ndarray:
    """Program-frame positions (n, 3) m -> world frame mm."""
    T = m.world_T_program
    return (p_m @ T.rotation.T + T.translation) * 1000.0


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def _frames(n: int) -> np.ndarray:
    """Indices of the displayed samples the animation shows (all, or MAX_FRAMES evenly spread,
    first and last included)."""
    if n <= MAX_FRAMES:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, MAX_FRAMES)).astype(np.int64))


def _worst(err: np.ndarray, pos: np.ndarray, k: int = WORST) -> np.ndarray:
    """Indices of the k largest errors (buckets) at distinct places, largest first (ties: the
    earliest): after each pick, buckets within 1/40 of the run on either side, or within 1 % of
    the path's extent (at least 1 mm) of a picked place, are not picked."""
    order = np.lexsort((np.arange(len(err)), -err))
    gap = max(1, len(err) // 40)
    extent = float(np.max(np.ptp(pos, axis=0))) if len(pos) else 0.0
    near = max(1.0, 0.01 * extent)  # mm
    taken: list[int] = []
    for i in order:
        if len(taken) == k or not err[i] > 0:
            break
        if all(abs(int(i) - j) > gap and np.linalg.norm(pos[i] - pos[j]) > near for j in taken):
            taken.append(int(i))
    return np.array(taken, dtype=np.int64)


# --- figures ----------------------------------------------------------------------------------


def _f32(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def _scene(m: Machine, sk: _Skeleton, a: dict[str, np.ndarray], pa: dict[str, np.ndarray], tol_mm: float,
           kind: str, failing: list[dict[str, Any]], clearance: dict[int, float] | None = None
           ) -> tuple[Any, dict[str, Any]]:
    """The 3D figure (world frame, mm) and the animation data for the page's script: ``a`` the
    rows the animation plays, ``pa`` the written poses (path, colours, worst points)."""
    import plotly.graph_objects as go

    frames = _frames(len(a["t"]))
    pts = np.stack([sk.points(q) for q in a["q"][frames]])  # (F, P, 3)
    path = _world(m, pa["p"])
    err = pa["err"]
    fig = go.Figure()
    for j in sk.rails:
        ends = sk.rail_ends(j)
        fig.add_trace(go.Scatter3d(x=ends[:, 0], y=ends[:, 1], z=ends[:, 2], mode="lines", name="rail",
                                   line=dict(color="#555555", width=14), hoverinfo="skip"))
    # the program frame: x red, y green, z blue, 400 mm
    T = m.world_T_program
    o = T.translation * 1000.0
    for k, colour in enumerate(("#d62728", "#2ca02c", "#1f77b4")):
        tip = o + T.rotation[:, k] * 400.0
        fig.add_trace(go.Scatter3d(x=[o[0], tip[0]], y=[o[1], tip[1]], z=[o[2], tip[2]], mode="lines",
                                   line=dict(color=colour, width=6), showlegend=k == 0,
                                   name=f"program frame ({m.program_frame})", hoverinfo="skip"))
    if kind == "verify":
        hover = [f"line {int(ln)} (source line {int(sl)})<br>{e:.4g} mm, {g:.4g} deg"
                 for ln, sl, e, g in zip(pa["line"], pa["src"], err, pa["ang"])]
    else:
        hover = [f"source line {int(sl)}<br>{e:.4g} mm, {g:.4g} deg" for sl, e, g in zip(pa["src"], err, pa["ang"])]
    fig.add_trace(go.Scatter3d(x=_f32(path[:, 0]), y=_f32(path[:, 1]), z=_f32(path[:, 2]), mode="lines",
                               name="written path: deviation from the programmed path", text=hover,
                               hoverinfo="text",
                               line=dict(width=6, color=_f32(err), cmin=0.0, cmax=tol_mm,
                                         colorscale=[[0, "#1a9850"], [0.5, "#fee08b"], [1, "#d73027"]],
                                         colorbar=dict(title=dict(text="mm"), len=0.6, x=1.0))))
    path_index = len(fig.data) - 1
    clear_index = _clearance_path(fig, m, path, pa["src"], clearance or {})
    if clear_index is not None and m.cell.given:  # with a cell the clearance colours the path first
        fig.data[path_index].visible = "legendonly"
    _obstacles(fig, m)
    worst = _worst(err, _world(m, pa["pw"]))
    if len(worst):
        pw = _world(m, pa["pw"][worst])
        fig.add_trace(go.Scatter3d(
            x=pw[:, 0], y=pw[:, 1], z=pw[:, 2], mode="markers+text", name="worst points",
            marker=dict(size=6, color="#000000", symbol="diamond"),
            text=[f"#{i + 1}" for i in range(len(worst))], textposition="top center",
            hovertext=[f"#{i + 1}: {'line' if kind == 'verify' else 'source line'} {int(pa['lw'][w])}, "
                       f"t {pa['tw'][w]:.3f} s, {err[w]:.4g} mm"
                       for i, w in enumerate(worst)], hoverinfo="text"))
    if failing:
        pf = _world(m, np.array([f["p"] for f in failing]))
        fig.add_trace(go.Scatter3d(
            x=pf[:, 0], y=pf[:, 1], z=pf[:, 2], mode="markers", name="over tolerance",
            marker=dict(size=5, color="#d73027", symbol="x"), hoverinfo="text",
            hovertext=[(f"line {f['line']} (source line {f['source_line']})" if kind == "verify"
                        else f"source line {f['source_line']}")
                       + f", t {f['t']:.3f} s: {f['position_mm']:.4g} mm, {f['orientation_deg']:.4g} deg"
                       for f in failing]))
    # carriage boxes, arm, tool: moved by the page's script
    box = np.array([[dx, dy, dz] for dz in (-150.0, 0.0) for dy in (-300.0, 300.0) for dx in (-300.0, 300.0)])
    carriage_idx = []
    ii = [0, 0, 4, 4, 0, 0, 2, 2, 0, 0, 1, 1]
    jj = [1, 2, 5, 6, 1, 4, 3, 6, 2, 4, 3, 5]
    kk = [3, 3, 7, 7, 5, 5, 7, 7, 6, 6, 7, 7]
    for j in sk.rails:
        c = pts[0, sk.chain.index(j)] + box
        fig.add_trace(go.Mesh3d(x=c[:, 0], y=c[:, 1], z=c[:, 2], i=ii, j=jj, k=kk, color="#7f7f7f",
                                opacity=1.0, name="carriage", hoverinfo="skip", flatshading=True))
        carriage_idx.append((len(fig.data) - 1, sk.chain.index(j)))
    arm = pts[0, :-1]
    fig.add_trace(go.Scatter3d(x=arm[:, 0], y=arm[:, 1], z=arm[:, 2], mode="lines+markers", name="arm",
                               line=dict(color="#ff7f0e", width=12), marker=dict(size=4, color="#333333"),
                               hoverinfo="skip"))
    arm_index = len(fig.data) - 1
    tool = pts[0, -2:]
    fig.add_trace(go.Scatter3d(x=tool[:, 0], y=tool[:, 1], z=tool[:, 2], mode="lines+markers", name="tool",
                               line=dict(color="#17becf", width=8), marker=dict(size=[2, 5], color="#17becf"),
                               hoverinfo="skip"))
    tool_index = len(fig.data) - 1
    shape_traces, chain = _link_shapes(fig, m)
    if shape_traces:  # the first frame's posture until the script moves them
        from redundpost.machine.collision import CollisionModel

        X = CollisionModel(m, cell=type(m.cell)()).poses(a["q"][frames[:1]])[0]  # (njoints, 12), m
        for index, joint, local in shape_traces:
            R, p = X[joint, :9].reshape(3, 3), X[joint, 9:] * 1000.0
            w = local @ R.T + p
            fig.data[index].update(x=_f32(w[:, 0]), y=_f32(w[:, 1]), z=_f32(w[:, 2]))
    emax = float(err.max()) if len(err) else 0.0
    fig.update_layout(
        template="plotly_white", height=620, margin=dict(l=0, r=0, t=30, b=0),
        title=dict(text="machine playing the program (world frame, mm)", x=0.01),
        scene=dict(aspectmode="data", xaxis_title="x mm", yaxis_title="y mm", zaxis_title="z mm",
                   camera=dict(eye=dict(x=0.35, y=-1.35, z=0.7))),
        legend=dict(x=0.0, y=1.0, bgcolor="rgba(255,255,255,0.7)"),
        updatemenus=[dict(type="buttons", direction="left", x=0.99, xanchor="right", y=1.0, buttons=[
            dict(label="colour: 0 .. tolerance", method="restyle",
                 args=[{"line.cmax": [tol_mm]}, [path_index]]),
            dict(label="colour: 0 .. largest error", method="restyle",
                 args=[{"line.cmax": [emax if emax > 0 else tol_mm]}, [path_index]])]
            + ([] if clear_index is None else [
                dict(label="colour: clearance", method="restyle",
                     args=[{"visible": [True, "legendonly"]}, [clear_index, path_index]]),
                dict(label="colour: deviation", method="restyle",
                     args=[{"visible": ["legendonly", True]}, [clear_index, path_index]])]))])
    anim = {"t": _b64(a["t"][frames]), "n": int(len(frames)), "points": int(pts.shape[1]),
            "pts": _b64(pts.reshape(-1)), "arm": arm_index, "tool": tool_index,
            "carriages": [[i, c] for i, c in carriage_idx], "box": box.round(3).tolist(),
            "chain": chain, "q": _b64(a["q"][frames].reshape(-1)) if shape_traces else "",
            "nq": int(m.model.nq),
            "shapes": [[index, joint, _b64(local.reshape(-1))] for index, joint, local in shape_traces]}
    return fig, anim


def _cursor() -> dict[str, Any]:
    return dict(type="line", xref="x", yref="paper", x0=0, x1=0, y0=0, y1=1,
                line=dict(color="#444444", width=1, dash="dot"))


def _axes_figure(m: Machine, a: dict[str, np.ndarray]) -> Any:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    n = len(m.axes)
    values = m.to_output(a["q"])
    t = _f32(a["t"])
    fig = make_subplots(rows=n, cols=1, shared_xaxes=True, vertical_spacing=0.025,
                        subplot_titles=[f"{ax.name} ({ax.unit})" for ax in m.axes])
    span = [float(a["t"][0]), float(a["t"][-1])]
    for k, ax in enumerate(m.axes):
        lo, hi = sorted((ax.sign * ax.lower * ax.scale + ax.offset, ax.sign * ax.upper * ax.scale + ax.offset))
        fig.add_trace(go.Scatter(x=t, y=_f32(values[:, k]), name=ax.name, mode="lines",
                                 line=dict(width=1.5)), row=k + 1, col=1)
        for label, lim in (("min", lo), ("max", hi)):
            fig.add_trace(go.Scatter(x=span, y=[lim, lim], mode="lines", name=f"{ax.name} {label}",
                                     line=dict(color="#d62728", width=1, dash="dash"), showlegend=False,
                                     hovertemplate=f"{ax.name} {label} {lim:g} {ax.unit}<extra></extra>"),
                          row=k + 1, col=1)
    fig.update_layout(template="plotly_white", height=110 * n + 60, showlegend=False,
                      margin=dict(l=60, r=20, t=50, b=40), shapes=[_cursor()],
                      title=dict(text="axes with their limits (dashed), output units", x=0.01))
    fig.update_xaxes(title_text="t in s", row=n, col=1)
    return fig


def _rail_figure(m: Machine, a: dict[str, np.ndarray], corridor: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Any:
    """The rail plan's corridor over time (the band of rail positions from which the arm reaches
    the pose; a joint move: where it puts the rail) and the rail's path through it, in the rail's
    output units."""
    import plotly.graph_objects as go

    ax = next(x for x in m.axes if x.kind == "prismatic")
    k = m.axes.index(ax)
    t_c, lo, hi = corridor
    ends = np.sort(np.stack([ax.sign * lo * ax.scale + ax.offset, ax.sign * hi * ax.scale + ax.offset]), axis=0)
    path = m.to_output(a["q"])[:, k]
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=_f32(t_c), y=_f32(ends[0]), mode="lines", name="corridor: lowest",
                             line=dict(width=0.5, color="#9ecae1")))
    fig.add_trace(go.Scatter(x=_f32(t_c), y=_f32(ends[1]), mode="lines", name="corridor: highest",
                             line=dict(width=0.5, color="#9ecae1"), fill="tonexty",
                             fillcolor="rgba(158, 202, 225, 0.35)"))
    fig.add_trace(go.Scatter(x=_f32(a["t"]), y=_f32(path), mode="lines", name=f"{ax.name} (planned rail)",
                             line=dict(width=1.6, color="#08519c")))
    fig.update_layout(template="plotly_white", height=330, margin=dict(l=70, r=20, t=50, b=40),
                      title=dict(text="rail plan: the corridor of rail positions that reach each pose, and the "
                                      "rail's path through it", x=0.01),
                      xaxis_title="t in s", yaxis_title=f"{ax.name} in {ax.unit}", shapes=[_cursor()],
                      legend=dict(orientation="h", y=1.02, x=1, xanchor="right", yanchor="bottom"))
    return fig


def _time_figure(t: np.ndarray, curves: list[tuple], title: str, ylabel: str) -> Any:
    """Curves ``(name, y, style)`` over ``t``, or ``(name, y, style, x)`` over their own times."""
    import plotly.graph_objects as go

    fig = go.Figure()
    for name, y, style, *x in curves:
        fig.add_trace(go.Scatter(x=_f32(x[0] if x else t), y=np.asarray(y, dtype=np.float64), name=name,
                                 mode="lines", line=dict(width=1.2, **style)))
    fig.update_layout(template="plotly_white", height=330, margin=dict(l=70, r=20, t=50, b=40),
                      title=dict(text=title, x=0.01), xaxis_title="t in s", yaxis_title=ylabel,
                      shapes=[_cursor()], legend=dict(orientation="h", y=1.02, x=1, xanchor="right",
                                                      yanchor="bottom"))
    return fig


def programmed_feeds(items: Iterable[Segment | Event], lines: Iterable[int]) -> dict[int, float]:
    """Programmed feed F (mm/min) of the source blocks at ``lines`` (G94 feed moves only)."""
    wanted = set(int(x) for x in lines)
    return {s.line: s.feed * 60000.0 for s in items
            if isinstance(s, Segment) and s.line in wanted and s.feed is not None}


def _feed_curve(feeds: dict[int, float], lines: np.ndarray) -> np.ndarray:
    return np.array([feeds.get(int(ln), math.nan) for ln in lines])


# --- the page ---------------------------------------------------------------------------------


@dataclass
class Page:
    """The page's text parts (already formatted numbers, as the report states them)."""

    title: str
    ok: bool
    verdict: str  # the one-line statement
    numbers: list[tuple[str, str]]
    problems: list[str]


def convert_page(report: dict[str, Any], source: str) -> Page:
    """Title, verdict and numbers of a convert report (the JSON report's keys)."""
    r = report
    err, ly, rail, em, v = r["error"], r["lyapunov"], r["rail_mm"], r["emitted"], r["verdict"]
    numbers = [
        ("IPO samples / duration", f"{r['samples']:,} / {r['duration_s']:.3f} s (ipo {r['ipo_s']:g} s)"),
        ("mode / orientation error", f"{r['mode']} / {r['orientation_error']}"),
        ("gains K (1/s)", " ".join(f"{k:g}" for k in r["gains"])),
        ("CLIK position error max / rms", f"{err['position_mm']['max']:.4g} / {err['position_mm']['rms']:.4g} mm"),
        ("CLIK orientation error max / rms",
         f"{err['orientation_deg']['max']:.4g} / {err['orientation_deg']['rms']:.4g} deg"),
        ("Lyapunov", f"{'stable' if ly['stable'] else 'NOT stable'}; V' model max {ly['vdot_model_max']:.3g}, "
                     f"V' measured max {ly['vdot_measured_max']:.3g}, negative {ly['negative_fraction']:.1%}"),
        ("rail", f"{rail['min']:.1f} .. {rail['max']:.1f} mm (travel {rail['travel']:.1f} mm)"),
        ("rail strategy", rail_text(r.get("rail", {}))),
        ("written program: blocks", f"{em.get('blocks', 0):,}"),
        ("written program: deviation max",
         f"{em.get('position_dev_mm_max', 0.0):.4g} mm (line {em.get('position_dev_max_line', 0)}) / "
         f"{em.get('orientation_dev_deg_max', 0.0):.4g} deg"),
        ("tolerance", f"{v['path_tol_mm']:g} mm / {v['path_tol_deg']:g} deg"),
        ("limit violations / singular intervals",
         f"{len(r['limits']['violations'])} / {len(r['singular_intervals'])}"),
    ]
    if r.get("clearance"):
        numbers.append(("clearance", clearance_text(r["clearance"])))
    verdict = "OK" if v["ok"] else "FAIL"
    return Page(f"redundpost convert: {source}", bool(v["ok"]), verdict, numbers, list(v["problems"]))


def rail_text(rail: dict[str, Any]) -> str:
    """The report's ``rail`` table in a line: strategy, travel, reversals, moving share, and the
    corridor's own lower bound on travel where the rail was planned."""
    if not rail:
        return ""
    text = (f"{rail.get('strategy', '?')}: travel {rail.get('travel_mm', 0.0):.1f} mm, "
            f"{rail.get('reversals', 0)} reversals, moving {rail.get('moving_fraction', 0.0):.0%} of the time")
    if "corridor_travel_mm" in rail:
        text += f"; the corridor's least travel {rail['corridor_travel_mm']:.1f} mm"
    return text


def clearance_text(c: dict[str, Any]) -> str:
    """``88.133 mm (line 5, t 1.234 s: link_3 - link_6; cell part.toml, 3 obstacles, min 10 mm)``"""
    if c.get("min_mm") is None:
        return "no pair checked"
    cell = f"cell {c['cell']}, {c['obstacles']} obstacles" if c.get("cell") else "no cell: self-collision"
    return (f"{c['min_mm']:.3f} mm (line {c['line']}, t {c['time_s']:.3f} s: {c['pair'][0]} - {c['pair'][1]}; "
            f"{cell}, min {c['min_clearance_mm']:g} mm)")


def verify_page(result: Any) -> Page:
    """Title, verdict and numbers of a :class:`~redundpost.quality.verify.VerifyResult`."""
    r = result
    numbers = [
        ("joint program / source", f"{r.joint_file} / {r.source_file}"),
        ("poses checked", f"{r.blocks:,} blocks + {r.midpoints:,} {r.between}"),
        ("position deviation max", f"{r.position_max_mm:.4g} mm (line {r.position_line}, "
                                   f"source line {r.position_source_line})"),
        ("orientation deviation max", f"{r.orientation_max_deg:.4g} deg (line {r.orientation_line}, "
                                      f"source line {r.orientation_source_line})"),
        ("tolerance", f"{r.tol_mm:g} mm / {r.tol_deg:g} deg"),
        ("over tolerance", f"{r.position_over} position, {r.orientation_over} orientation"),
        ("block ends reached", f"{r.ends_reached} of {r.block_ends}"),
        ("time", f"{r.time_s:.3f} s (planned {r.planned_s:.3f} s at ipo {r.ipo_s:g} s)"),
        ("events", f"{r.events} of {r.source_events} match"),
    ]
    if r.clearance:
        numbers.append(("clearance", clearance_text(r.clearance)))
    problems = [part.strip() for part in r.line().split(";") if "FAIL" in part and not part.strip().endswith(": FAIL")]
    if not r.path_ok:
        problems.insert(0, f"path: {r.position_over} position and {r.orientation_over} orientation poses over "
                           "tolerance")
    return Page(f"redundpost verify: {r.joint_file}", bool(r.passed), "PASS" if r.passed else "FAIL", numbers,
                problems)


def save_verify_page(target: Path, m: Machine, result: Any, rec: Recording, source: str | Path,
                     inputs: InputOptions | None = None) -> None:
    """The verify page at ``target`` (written to a temporary file, renamed when complete); the
    source is read again (as ``inputs`` say) for its programmed feeds."""
    feeds = programmed_feeds(read_program(source, None, m, inputs), np.unique(rec.trace.arrays()["src"]))
    with written(target) as fh:
        write_html(fh, m, verify_page(result), rec, "verify", result.tol_mm, result.tol_deg, feeds)


def _clearance_path(fig: Any, m: Machine, path: np.ndarray, src: np.ndarray, clearance: dict[int, float]) -> int | None:
    """The written path again, coloured by the smallest clearance of each pose's source line
    (mm: red at or below the cell's min_clearance_mm, green from ten times it); its trace index,
    None without clearance figures."""
    import plotly.graph_objects as go

    if not clearance or not len(path):
        return None
    limit = m.cell.min_clearance_mm
    top = 10.0 * limit if limit > 0 else max(clearance.values())
    values = np.array([clearance.get(int(s), math.nan) for s in src], dtype=float)
    known = np.isfinite(values)
    values = np.where(known, values, top)
    hover = [f"source line {int(s)}<br>clearance {v:.3f} mm" if k else f"source line {int(s)}"
             for s, v, k in zip(src, values, known)]
    fig.add_trace(go.Scatter3d(x=_f32(path[:, 0]), y=_f32(path[:, 1]), z=_f32(path[:, 2]), mode="lines",
                               name="written path: clearance of its line", text=hover, hoverinfo="text",
                               visible=True if m.cell.given else "legendonly",
                               line=dict(width=6, color=_f32(values), cmin=0.0, cmax=top,
                                         colorscale=[[0, "#d73027"], [min(limit / top, 1.0) if top else 0.1, "#d73027"],
                                                     [min(2 * limit / top, 1.0) if top else 0.2, "#fee08b"],
                                                     [1, "#1a9850"]],
                                         colorbar=dict(title=dict(text="clearance mm"), len=0.6, x=1.08))))
    return len(fig.data) - 1


def _obstacles(fig: Any, m: Machine) -> None:
    """The cell's obstacles (world frame, mm): each the convex hull of its outline's points, drawn
    half transparent (a mesh: of its vertices, the hull of the part)."""
    import plotly.graph_objects as go

    from redundpost.machine.collision import obstacle_pose

    for ob in m.cell.obstacles:
        pts = _outline(ob)
        T = obstacle_pose(m, ob)
        world = (pts @ T.rotation.T + T.translation) * 1000.0
        fig.add_trace(go.Mesh3d(x=_f32(world[:, 0]), y=_f32(world[:, 1]), z=_f32(world[:, 2]), alphahull=0,
                                color="#8c564b", opacity=0.35, name=f"obstacle {ob.name}", showlegend=True,
                                hovertext=f"{ob.name} ({ob.shape})", hoverinfo="text", flatshading=True))


def _link_shapes(fig: Any, m: Machine) -> tuple[list[tuple[int, int, np.ndarray]], list[list[float]]]:
    """The machine's collision shapes (its URDF's ``<collision>`` elements: there are no licensed
    visual meshes of the built-in machines), each the convex hull of its outline, half
    transparent: those fixed in the world drawn where they are, the moving ones as traces the
    page's script places per frame from the joint values (its forward kinematics of the chain's
    joint table, :class:`redundpost.machine.collision._Chain`, translations in mm). Returns
    (trace index, joint, outline points in the joint's frame mm) per moving shape, and the table."""
    import plotly.graph_objects as go
    from scipy.spatial import ConvexHull, QhullError

    from redundpost.machine.collision import CollisionModel

    cm = CollisionModel(m, cell=type(m.cell)())  # the links only: the obstacles are drawn by _obstacles
    out: list[tuple[int, int, np.ndarray]] = []
    drawn = 0
    for s in cm.shapes:
        pts = _shape_outline(s.geometry)
        local = (pts @ s.R.T + s.p) * 1000.0  # in the joint's frame, mm
        try:
            hull = ConvexHull(local)
        except (QhullError, ValueError):  # flat or degenerate: not drawn
            continue
        i, j, k = hull.simplices.T
        fixed = s.joint == 0
        fig.add_trace(go.Mesh3d(x=_f32(local[:, 0]), y=_f32(local[:, 1]), z=_f32(local[:, 2]), i=i, j=j, k=k,
                                color="#9ecae1", opacity=0.25, name="collision shapes", legendgroup="shapes",
                                showlegend=not drawn, hovertext=s.body, hoverinfo="text", flatshading=True))
        drawn += 1
        if not fixed:
            out.append((len(fig.data) - 1, s.joint, local))
    chain = cm._chain.J.copy()
    chain[:, 14:17] *= 1000.0  # placements' translations in mm
    chain[:, 1] = [0.0 if kind == 0.0 else 1000.0 for kind in chain[:, 1]]  # prismatic: m -> mm per unit
    return out, chain.round(12).tolist()


def _shape_outline(geometry: Any) -> np.ndarray:
    """Points of a collision shape's outline in its own frame (m): a box's corners, a cylinder's
    or capsule's rims (a capsule's caps as meridians), a sphere's meridians, a mesh's vertices
    (at most 2000, evenly picked)."""
    from redundpost.machine.collision import coal

    ring = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
    lat = np.linspace(-math.pi / 2, math.pi / 2, 7)
    if isinstance(geometry, coal.Box):
        hx, hy, hz = (float(v) for v in geometry.halfSide)
        return np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
    if isinstance(geometry, coal.Sphere):
        r = float(geometry.radius)
        return np.array([[r * math.cos(b) * math.cos(a), r * math.cos(b) * math.sin(a), r * math.sin(b)]
                         for b in lat for a in ring])
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        r, h = float(geometry.radius), float(geometry.halfLength)
        c, sn = r * np.cos(ring), r * np.sin(ring)
        rims = np.concatenate([np.stack([c, sn, np.full_like(c, z)], axis=1) for z in (-h, h)])
        if isinstance(geometry, coal.Capsule):
            caps = np.array([[r * math.cos(b) * math.cos(a), r * math.cos(b) * math.sin(a),
                              r * math.sin(b) + (h if b > 0 else -h)] for b in lat for a in ring])
            rims = np.concatenate([rims, caps])
        return rims
    geometry.computeLocalAABB()
    try:
        v = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    except (AttributeError, TypeError):  # a shape without vertices: its local box
        lo, hi = np.array(geometry.aabb_local.min_), np.array(geometry.aabb_local.max_)
        v = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return v[:: max(1, len(v) // 2000)]


def _outline(ob: Any) -> np.ndarray:
    """Points of an obstacle's outline in its own frame (m): a box's corners, a cylinder's two rims,
    a sphere's meridians, a mesh's vertices (at most 2000 of them, evenly picked)."""
    ring = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
    if ob.shape == "box":
        hx, hy, hz = (0.5 * s for s in ob.size)
        return np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
    if ob.shape == "cylinder":
        c, s = ob.radius * np.cos(ring), ob.radius * np.sin(ring)
        return np.concatenate([np.stack([c, s, np.full_like(c, z)], axis=1) for z in (-ob.length / 2, ob.length / 2)])
    if ob.shape == "sphere":
        lat = np.linspace(-math.pi / 2, math.pi / 2, 9)
        return np.array([[ob.radius * math.cos(b) * math.cos(a), ob.radius * math.cos(b) * math.sin(a),
                          ob.radius * math.sin(b)] for b in lat for a in ring])
    v = np.asarray(ob.triangles, dtype=float).reshape(-1, 3)
    return v[:: max(1, len(v) // 2000)]


def write_html(out: TextIO, m: Machine, page: Page, rec: Recording, kind: str, tol_mm: float,
               tol_deg: float, feeds: dict[int, float],
               corridor: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
    """The page for a convert (``kind="convert"``) or verify (``"verify"``) run onto ``out``;
    ``corridor``: the rail plan's (times s, lowest and highest rail value m, joint values), drawn
    with the rail's path through it."""
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    a = rec.trace.arrays()
    if not len(a["t"]):
        raise UsageError("--html: the run has no samples to show")
    pa = rec.path.arrays() if rec.path.rows else a
    sk = _Skeleton(m)
    src_lines = a["line"] if kind == "convert" else a["src"]
    scene, anim = _scene(m, sk, a, pa, tol_mm, kind, rec.failing, rec.clearance)
    figs: list[tuple[str, Any]] = [("scene", scene), ("axes", _axes_figure(m, a))]
    if corridor is not None and len(corridor[0]):
        figs.append(("rail", _rail_figure(m, a, corridor)))
    t = a["t"]
    deviation = [("written program: position deviation (mm)", pa["err"], {}, pa["t"]),
                 ("written program: orientation deviation (deg)", pa["ang"], {}, pa["t"]),
                 ("tolerance (mm)", [tol_mm, tol_mm], dict(color="#d62728", dash="dash"), [t[0], t[-1]])]
    if kind == "convert":
        e = a["e"]
        figs.append(("error", _time_figure(t, [("e_x", e[:, 0], {}), ("e_y", e[:, 1], {}), ("e_z", e[:, 2], {}),
                                               ("|e|", a["err"], dict(color="#444444", dash="dot"))],
                                           "CLIK path error e of the TCP position (cf. the paper's Fig. 3)", "mm")))
        figs.append(("deviation", _time_figure(t, deviation, "deviation of the written program (blocks and "
                                               "midpoints) from the programmed path", "mm / deg")))
        figs.append(("vdot", _time_figure(t, [("V' measured (eq. 14)", a["vdot_meas"], {}),
                                              ("V' model -e^T K K e (eq. 16)", a["vdot_model"], {})],
                                          "time derivative of the Lyapunov function (cf. Fig. 4)", "dV/dt")))
        achieved = ("planned path speed (time law)", a["v"] * 60000.0)
    else:
        figs.append(("deviation", _time_figure(t, deviation, "deviation of the written program (blocks and "
                                               "midpoints) from the programmed path", "mm / deg")))
        dp = np.linalg.norm(np.diff(a["p"], axis=0), axis=1) * 60000.0
        dt = np.diff(t)
        speed = np.concatenate([[0.0], np.where(dt > 0, dp / np.where(dt > 0, dt, 1.0), math.nan)])
        achieved = ("achieved mean TCP speed between shown poses", speed)
    figs.append(("feed", _time_figure(t, [(achieved[0], achieved[1], {}),
                                          ("programmed F", _feed_curve(feeds, src_lines),
                                           dict(shape="hv", color="#333333", dash="dash"))],
                                      "feed: programmed against " + ("planned" if kind == "convert" else "achieved"),
                                      "mm/min")))
    plots = {name: json.loads(pio.to_json(fig, validate=False)) for name, fig in figs}
    if kind == "convert":
        decimation = (f"IPO samples: {rec.trace.describe()}; written poses (blocks and midpoints): "
                      f"{rec.path.describe()}; 3D animation: {anim['n']:,} frames")
    else:
        decimation = f"poses (blocks and midpoints): {rec.trace.describe()}; 3D animation: {anim['n']:,} frames"
    out.write(_document(page, rec, kind, decimation, plots, anim, get_plotlyjs(), tol_deg))


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _document(page: Page, rec: Recording, kind: str, decimation: str, plots: dict[str, Any],
              anim: dict[str, Any], plotlyjs: str, tol_deg: float) -> str:
    rows = "\n".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in page.numbers)
    problems = "".join(f"<li>{_esc(p)}</li>" for p in page.problems)
    header = "\n".join(_esc(line) for line in rec.header)
    if rec.failing_total:
        joint = kind == "verify"  # convert's poses have source lines only
        body = "\n".join("<tr>" + (f"<td>{f['line']}</td>" if joint else "") + f"<td>{f['source_line']}</td>"
                         f"<td>{f['t']:.3f}</td><td>{f['position_mm']:.4g}</td><td>{f['orientation_deg']:.4g}</td></tr>"
                         for f in rec.failing)
        more = (f"<p>first {len(rec.failing)} of {rec.failing_total:,} shown</p>"
                if rec.failing_total > len(rec.failing) else "")
        failing = (f"<h2>poses over tolerance ({rec.failing_total:,})</h2>{more}<table class='fail' id='failing'><tr>"
                   + ("<th>joint line</th>" if joint else "") + "<th>source line</th><th>t s</th><th>position mm</th>"
                   f"<th>orientation deg</th></tr>{body}</table>")
    else:
        failing = "<h2>poses over tolerance</h2><p>none</p>"
    data = json.dumps({"plots": plots, "anim": anim}, separators=(",", ":"), sort_keys=True)
    data = data.replace("</", "<\\/")  # never close the script element early
    status = "ok" if page.ok else "fail"
    vdot_note = ("" if kind == "convert" else
                 "<p class='note'>CLIK error and V-dot: convert only (verify has no CLIK run).</p>")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{_esc(page.title)}</title>
<style>{_CSS}</style>
<script>{plotlyjs}</script>
</head><body>
<h1>{_esc(page.title)} <span class="verdict {status}" id="verdict">{_esc(page.verdict)}</span></h1>
<ul class="problems">{problems}</ul>
<div class="top"><table class="numbers">{rows}</table>
<div><h2>joint program header</h2><pre id="header">{header}</pre>
<p class="note" id="decimation">{_esc(decimation)}</p></div></div>
{failing}
<div id="scene" class="plot"></div>
<div class="controls"><button id="play">play</button>
<input id="slider" type="range" min="0" max="{anim['n'] - 1}" value="0" step="1">
<span id="time">t = 0.000 s</span>
<label>speed <select id="speed"><option>0.25</option><option selected>1</option><option>4</option>
<option>16</option><option>64</option></select> x</label></div>
<div id="axes" class="plot"></div>
<div id="rail" class="plot"></div>
<div id="error" class="plot"></div>
<div id="deviation" class="plot"></div>
{vdot_note}<div id="vdot" class="plot"></div>
<div id="feed" class="plot"></div>
<script id="report-data" type="application/json">{data}</script>
<script>{_JS}</script>
</body></html>
"""


_CSS = """
body { font-family: sans-serif; margin: 12px 20px; color: #222; }
h1 { font-size: 20px; margin: 4px 0; } h2 { font-size: 15px; margin: 8px 0 4px; }
.verdict { padding: 2px 10px; border-radius: 4px; color: white; }
.verdict.ok { background: #1a9850; } .verdict.fail { background: #d73027; }
.problems { color: #d73027; margin: 4px 0; }
.top { display: flex; gap: 24px; flex-wrap: wrap; align-items: flex-start; }
table { border-collapse: collapse; font-size: 13px; }
th, td { text-align: left; padding: 2px 8px; border-bottom: 1px solid #eee; vertical-align: top; }
table.fail td { font-family: monospace; }
pre { font-size: 12px; background: #f6f6f6; padding: 6px; margin: 0; }
.note { font-size: 12px; color: #555; }
.plot { width: 100%; }
.controls { display: flex; gap: 12px; align-items: center; margin: 4px 0 12px; font-size: 13px; }
#slider { flex: 1; }
"""

_JS = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("report-data").textContent);
  function f32(b64) {
    var s = atob(b64), u = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return new Float32Array(u.buffer);
  }
  var A = D.anim, T = f32(A.t), P = f32(A.pts), NP = A.points;
  var Q = A.q ? f32(A.q) : null, SL = A.shapes.map(function (sh) { return f32(sh[2]); });
  function mul(a, b) {  // 3x3 row-major
    var c = [];
    for (var r = 0; r < 3; r++)
      for (var k = 0; k < 3; k++) c.push(a[3 * r] * b[k] + a[3 * r + 1] * b[3 + k] + a[3 * r + 2] * b[6 + k]);
    return c;
  }
  function pose(f) {  // every joint's world pose at frame f (rotation row-major, position mm)
    var X = [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0];
    for (var j = 1; j < A.chain.length; j++) {
      var P = A.chain[j], o = P[0] * 12, par = X.slice(o, o + 12), a = P.slice(2, 5);
      var RX = mul(par, P.slice(5, 14)), t = P.slice(14, 17), p = [], q = Q[f * A.nq + P[17]], M, R;
      for (var r = 0; r < 3; r++) p.push(par[9 + r] + par[3 * r] * t[0] + par[3 * r + 1] * t[1] + par[3 * r + 2] * t[2]);
      if (P[1] === 0) {  // revolute about a: Rodrigues
        var s = Math.sin(q), c = 1 - Math.cos(q), K = [0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0], K2 = mul(K, K);
        M = [];
        for (var k = 0; k < 9; k++) M.push((k % 4 === 0 ? 1 : 0) + s * K[k] + c * K2[k]);
        R = mul(RX, M);
      } else {  // prismatic along a (m, shown in mm)
        R = RX;
        for (var r2 = 0; r2 < 3; r2++) p[r2] += P[1] * q * (RX[3 * r2] * a[0] + RX[3 * r2 + 1] * a[1] + RX[3 * r2 + 2] * a[2]);
      }
      X = X.concat(R, p);
    }
    return X;
  }
  var names = ["scene", "axes", "rail", "error", "deviation", "vdot", "feed"];
  names.forEach(function (name) {
    var fig = D.plots[name], div = document.getElementById(name);
    if (!fig) { div.style.display = "none"; return; }
    Plotly.newPlot(div, fig.data, fig.layout, {responsive: true, displaylogo: false});
  });
  var slider = document.getElementById("slider"), label = document.getElementById("time");
  var current = -1;
  function pt(f, p, c) { return P[(f * NP + p) * 3 + c]; }
  function show(f) {
    f = Math.max(0, Math.min(A.n - 1, f | 0));
    if (f === current) return;
    current = f;
    var arm = [[], [], []], tool = [[], [], []];
    for (var p = 0; p < NP; p++) {
      for (var c = 0; c < 3; c++) {
        if (p < NP - 1) arm[c].push(pt(f, p, c));
        if (p >= NP - 2) tool[c].push(pt(f, p, c));
      }
    }
    var scene = document.getElementById("scene");
    Plotly.restyle(scene, {x: [arm[0], tool[0]], y: [arm[1], tool[1]], z: [arm[2], tool[2]]}, [A.arm, A.tool]);
    var sx = [], sy = [], sz = [], si = [], X = A.shapes.length ? pose(f) : null;
    A.shapes.forEach(function (sh, n) {
      var o = sh[1] * 12, L = SL[n], x = [], y = [], z = [];
      for (var v = 0; v < L.length; v += 3) {
        x.push(X[o] * L[v] + X[o + 1] * L[v + 1] + X[o + 2] * L[v + 2] + X[o + 9]);
        y.push(X[o + 3] * L[v] + X[o + 4] * L[v + 1] + X[o + 5] * L[v + 2] + X[o + 10]);
        z.push(X[o + 6] * L[v] + X[o + 7] * L[v + 1] + X[o + 8] * L[v + 2] + X[o + 11]);
      }
      sx.push(x); sy.push(y); sz.push(z); si.push(sh[0]);
    });
    if (si.length) Plotly.restyle(scene, {x: sx, y: sy, z: sz}, si);
    A.carriages.forEach(function (ci) {
      var bx = [], by = [], bz = [];
      A.box.forEach(function (o) {
        bx.push(pt(f, ci[1], 0) + o[0]); by.push(pt(f, ci[1], 1) + o[1]); bz.push(pt(f, ci[1], 2) + o[2]);
      });
      Plotly.restyle(scene, {x: [bx], y: [by], z: [bz]}, [ci[0]]);
    });
    var t = T[f];
    names.slice(1).forEach(function (name) {
      if (D.plots[name]) Plotly.relayout(document.getElementById(name), {"shapes[0].x0": t, "shapes[0].x1": t});
    });
    label.textContent = "t = " + t.toFixed(3) + " s";
    slider.value = f;
    document.body.setAttribute("data-frame", String(f));
  }
  window.redundpostShow = show;
  slider.addEventListener("input", function () { show(parseInt(slider.value, 10)); });
  var playing = false, last = null, clock = 0, button = document.getElementById("play");
  function tick(now) {
    if (!playing) return;
    var speed = parseFloat(document.getElementById("speed").value);
    if (last !== null) clock += (now - last) / 1000 * speed;
    last = now;
    var f = current;
    while (f + 1 < A.n && T[f + 1] <= clock) f++;
    show(f);
    if (f >= A.n - 1) { playing = false; button.textContent = "play"; return; }
    requestAnimationFrame(tick);
  }
  button.addEventListener("click", function () {
    playing = !playing;
    button.textContent = playing ? "pause" : "play";
    if (playing) {
      if (current >= A.n - 1) show(0);
      clock = T[current]; last = null;
      requestAnimationFrame(tick);
    }
  });
  show(0);
  document.body.setAttribute("data-ready", "1");
})();
"""
