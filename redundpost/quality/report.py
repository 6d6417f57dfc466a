"""Error report of a run: path error statistics, Lyapunov check, limits, singular intervals.

Built incrementally from the SolutionChunk stream (memory flat), then written as JSON (schema in
the README), optionally with a per-sample CSV and PNG plots like the paper's Fig. 3 and Fig. 4.

Lyapunov (paper eq. 13-16), with e in m and rad and K in 1/s:

- V = 1/2 e^T K e
- model: V'_model = -e^T K K e (eq. 16, valid when J J# = I): <= 0 by construction for K > 0;
- measured: V'_meas = e^T K (x'_des - x'_act) = e^T K e' (eq. 14) with the backward difference
  e'_i = (e_i - e_{i-1}) / dt_i along the run. It may be positive where the path accelerates
  (the feed-forward mismatch d_i of e_i = (I - dt K) e_{i-1} + d_i); that is an input, not a loss
  of stability. ``stable`` says: every gain inside the discrete bound 0 < K t_IPO < 2 (so the
  error map I - dt K is a contraction), V'_model <= 0 everywhere, and the error stayed bounded
  below the divergence guard.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from redundpost.quality.railmotion import RailMotion
from redundpost.solver.clik import SolutionChunk, Violation
from redundpost.solver.settings import ClikSettings, within_stability_bound
from redundpost.errors import RedundpostError
from redundpost.machine.model import Machine
from redundpost.quality.trace import Trace

COMPONENTS = ("x", "y", "z", "phi", "theta", "psi")
UNIT_SCALE = np.array([1e3, 1e3, 1e3, 180 / math.pi, 180 / math.pi, 180 / math.pi])
"""m -> mm for x y z, rad -> deg for phi theta psi."""


REPORT_DIGITS = 6
"""Significant digits of the report's floats below 1 in magnitude; from 1 up, this many decimals
(a rail position of 1145.3941 mm keeps its tenth of a micrometre)."""
REPORT_FLOOR = 1e-12
"""Floats of smaller magnitude are written as 0 (in the key's unit: mm, deg, s, ratios)."""
ERROR_CHANGE_NOISE = 1e-12
"""m or rad: a change of the CLIK error per sample within this is the FK's rounding, not a change."""
ERROR_FLOOR = 1e-9
"""mm or deg: an error statistic whose largest value is below is the FK's rounding noise (a 2 m
reach at 1e-16 relative is 2e-13 mm), summed over samples, not an error; written as 0."""


def _error_stats(stats: dict[str, float]) -> dict[str, float]:
    """An error's statistics (its first entry the largest value, mm or deg); all 0 when that is
    below :data:`ERROR_FLOOR`, so rounding noise is not written as digits that differ by machine."""
    if next(iter(stats.values())) < ERROR_FLOOR:
        return {k: 0.0 for k in stats}
    return stats


@dataclass
class _Running:
    """Running max / sum / sum of squares of one quantity."""

    max: float = 0.0
    sum: float = 0.0
    sq: float = 0.0

    def add(self, x: np.ndarray) -> None:
        if len(x):
            self.max = max(self.max, float(np.max(x)))
            self.sum += float(np.sum(x))
            self.sq += float(np.sum(x * x))

    def rms(self, n: int) -> float:
        return math.sqrt(self.sq / n) if n else 0.0


@dataclass
class ReportBuilder:
    """Accumulates a run's statistics chunk by chunk."""

    machine: Machine
    settings: ClikSettings
    keep_series: bool = False  # keep t, e, V' for plots (every sample)
    trace: Trace | None = None  # a decimated record for the HTML page (bounded memory)
    n: int = 0
    duration: float = 0.0
    comp_max: np.ndarray = field(default_factory=lambda: np.zeros(6))
    comp_sum: np.ndarray = field(default_factory=lambda: np.zeros(6))
    comp_sq: np.ndarray = field(default_factory=lambda: np.zeros(6))
    pos: _Running = field(default_factory=_Running)
    rot: _Running = field(default_factory=_Running)
    vdot_model_max: float = -math.inf
    vdot_meas_max: float = -math.inf
    vdot_negative: int = 0
    vdot_counted: int = 0
    rail_min: float = math.inf
    rail_max: float = -math.inf
    rail_motion: RailMotion = field(default_factory=RailMotion)
    spin_min: float = math.inf  # rad, free-spin runs: the spin range used
    spin_max: float = -math.inf
    spin_first: float | None = None  # rad, the spin at the first sample (the start solve's)
    spin_last: float = 0.0  # rad, unwrapped spin of the last sample seen
    manip_min: float = math.inf
    iterations: int = 0
    iterations_max: int = 0
    not_converged: int = 0
    violations: list[Violation] = field(default_factory=list)
    singular: list[dict[str, Any]] = field(default_factory=list)
    emitted: dict[str, Any] = field(default_factory=dict)
    _e_prev: np.ndarray | None = None
    _t_prev: float = 0.0
    _open_interval: dict[str, Any] | None = None
    _series: list[tuple[np.ndarray, ...]] = field(default_factory=list)

    def _dt(self, sol: SolutionChunk) -> np.ndarray:
        """Time step of each sample in s (0 for the run's first sample)."""
        t = sol.samples.t
        return np.diff(np.concatenate([[t[0] if self._e_prev is None else self._t_prev], t]))

    def _previous(self, e: np.ndarray) -> np.ndarray:
        """Each sample's previous CLIK error (the run's first sample: its own)."""
        return np.vstack([e[:1] if self._e_prev is None else self._e_prev[None], e[:-1]])

    def vdot(self, sol: SolutionChunk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """V, V'_model and V'_measured per sample of a chunk (e in m and rad, K in 1/s)."""
        K = self.settings.gains
        e = sol.e
        V = 0.5 * np.einsum("ij,j,ij->i", e, K, e)
        model = -np.einsum("ij,j,ij->i", e, K * K, e)
        prev = self._previous(e)
        dt = self._dt(sol)
        safe = np.where(dt > 0, dt, 1.0)
        meas = np.where(dt > 0, np.einsum("ij,j,ij->i", e, K, e - prev) / safe, 0.0)
        return V, model, meas

    def add(self, sol: SolutionChunk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take in one chunk; returns its V, V'_model, V'_measured (for the CSV)."""
        e, ch = sol.e, sol.samples
        n = len(e)
        a = np.abs(e)
        self.comp_max = np.maximum(self.comp_max, a.max(axis=0))
        self.comp_sum += a.sum(axis=0)
        self.comp_sq += (a * a).sum(axis=0)
        self.pos.add(np.sqrt(np.sum(e[:, :3] ** 2, axis=1)))
        self.rot.add(sol.angle)
        V, model, meas = self.vdot(sol)
        valid = self._dt(sol) > 0
        # V decreases where V'_meas < 0 and the error changed beyond the FK's rounding (1e-12 m or
        # rad): a standing error's V'_meas is rounding noise, whose sign differs between machines
        changed = np.max(np.abs(e - self._previous(e)), axis=1) > ERROR_CHANGE_NOISE
        self.vdot_model_max = max(self.vdot_model_max, float(model.max()))
        if valid.any():
            self.vdot_meas_max = max(self.vdot_meas_max, float(meas[valid].max()))
            self.vdot_negative += int(np.sum((meas < 0) & changed & valid))
            self.vdot_counted += int(valid.sum())
        rail_axis = next((a for a in self.machine.axes if a.kind == "prismatic"), self.machine.axes[0])
        rail = sol.q[:, rail_axis.q_index] * rail_axis.scale
        self.rail_min = min(self.rail_min, float(rail.min()))
        self.rail_max = max(self.rail_max, float(rail.max()))
        self.rail_motion.add(ch.t, rail)
        if sol.spin is not None and len(sol.spin):
            # continuous along the run (a program frame that turns 270 deg while the tool does not
            # is a 270 deg range, not -180 .. 180): unwrapped from the previous sample's spin
            spin = np.unwrap(np.concatenate([[self.spin_last if self.spin_first is not None else sol.spin[0]],
                                             sol.spin]))[1:]
            if self.spin_first is None:
                self.spin_first = float(spin[0])
            self.spin_last = float(spin[-1])
            self.spin_min = min(self.spin_min, float(spin.min()))
            self.spin_max = max(self.spin_max, float(spin.max()))
        stepped = sol.manipulability > 0
        if stepped.any():
            self.manip_min = min(self.manip_min, float(sol.manipulability[stepped].min()))
        self.iterations += int(sol.iterations.sum())
        self.iterations_max = max(self.iterations_max, int(sol.iterations.max(initial=0)))
        if self.settings.tol_m is not None:  # capped samples: the corrector gave up above the tolerance
            tol = self.settings.tol_m
            over = (np.sqrt(np.sum(e[:, :3] ** 2, axis=1)) > tol) | (sol.angle > tol)
            self.not_converged += int(np.sum(over))
        self.violations.extend(sol.violations)
        self._intervals(sol)
        if self.keep_series:
            self._series.append((ch.t.copy(), e.copy(), V, model, meas))
        if self.trace is not None:  # the columns of redundpost.quality.html.convert_trace
            err_mm = np.sqrt(np.sum(e[:, :3] ** 2, axis=1)) * 1e3
            self.trace.add(t=ch.t, line=ch.line, q=sol.q, p=ch.p, v=ch.v, err=err_mm, ang=np.degrees(sol.angle),
                           e=e[:, :3] * 1e3, vdot_meas=meas, vdot_model=model, pw=ch.p, lw=ch.line, tw=ch.t)
        self.n += n
        self.duration = float(ch.t[-1])
        self._e_prev, self._t_prev = e[-1].copy(), float(ch.t[-1])
        return V, model, meas

    def _intervals(self, sol: SolutionChunk) -> None:
        """Contiguous runs of damped steps -> singular intervals (t, block line, min manipulability)."""
        ch = sol.samples
        if not sol.damped.any():  # the common case: no damped step, an open interval ends here
            if len(ch.t):
                self._open_interval = None
            return
        for i in range(len(ch.t)):
            if sol.damped[i]:
                iv = self._open_interval
                if iv is None:
                    iv = self._open_interval = {"t_start": float(ch.t[i]), "t_end": float(ch.t[i]),
                                                "line": int(ch.line[i]),
                                                "min_manipulability": float(sol.manipulability[i])}
                    self.singular.append(iv)
                iv["t_end"] = float(ch.t[i])
                iv["min_manipulability"] = min(iv["min_manipulability"], float(sol.manipulability[i]))
            else:
                self._open_interval = None

    # --- results -----------------------------------------------------------------------------
    def stable(self) -> bool:
        bound = within_stability_bound(self.settings.gains, self.settings.ipo_s)
        return bound and self.vdot_model_max <= 0.0 and self.pos.max < self.settings.max_error_m

    def as_dict(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        n = self.n
        comps = {c: _error_stats({"max_abs": float(self.comp_max[j] * UNIT_SCALE[j]),
                                  "rms": float(math.sqrt(self.comp_sq[j] / n) * UNIT_SCALE[j]) if n else 0.0,
                                  "sum_abs": float(self.comp_sum[j] * UNIT_SCALE[j])}) for j, c in enumerate(COMPONENTS)}
        units = {a.name: a.unit for a in self.machine.axes}
        out: dict[str, Any] = {
            "samples": n,
            "ipo_s": self.settings.ipo_s,
            "duration_s": self.duration,
            "gains": [float(k) for k in self.settings.gains],
            "mode": self.settings.mode,
            "orientation_error": self.settings.orientation_error,
            "error": {
                "position_mm": _error_stats({"max": self.pos.max * 1e3, "rms": self.pos.rms(n) * 1e3}),
                "orientation_deg": _error_stats({"max": math.degrees(self.rot.max),
                                                 "rms": math.degrees(self.rot.rms(n))}),
                "components": comps,
            },
            "lyapunov": {
                "vdot_model_max": self.vdot_model_max if n else 0.0,
                "vdot_measured_max": self.vdot_meas_max if self.vdot_counted else 0.0,
                "negative_fraction": self.vdot_negative / self.vdot_counted if self.vdot_counted else 1.0,
                "stable": self.stable(),
            },
            # a program without motion has no rail positions: null, travel 0
            "rail_mm": {"min": self.rail_min, "max": self.rail_max, "travel": self.rail_max - self.rail_min}
            if n else {"min": None, "max": None, "travel": 0.0},
            "rail": self.rail_motion.as_dict(self.settings.rail.describe()),
            "limits": {"violations": [
                {"axis": v.axis, "kind": v.kind, "value": v.value, "limit": v.limit, "unit": units[v.axis]
                 + ("/s" if v.kind == "speed" else ""), "line": v.line, "t": v.t,
                 "peak": v.peak, "at_s": v.peak_t, "at_line": v.peak_line, "end_s": v.end_t}
                for v in self.violations]},
            "singular_intervals": self.singular,
            "manipulability_min": self.manip_min if math.isfinite(self.manip_min) else None,
            "corrector": {"iterations_total": self.iterations, "iterations_max": self.iterations_max,
                          "iterations_mean": self.iterations / n if n else 0.0,
                          "not_converged": self.not_converged},
            "emitted": self.emitted,
        }
        if self.settings.orientation_error == "axis":  # the 5-D task: error_orientation is the tool axis's
            out["free_spin"] = {
                "spin_deg": {"min": math.degrees(self.spin_min), "max": math.degrees(self.spin_max)},  # unwrapped
                "spin_start_deg": math.degrees(self.spin_first or 0.0),
                "spin_start": "start solve" if self.settings.spin_start is None else "--spin-start",
                "tool_axis_deg": {"max": math.degrees(self.rot.max), "rms": math.degrees(self.rot.rms(n))},
            }
        if extra:
            out.update(extra)
        return out

    def series(self) -> tuple[np.ndarray, ...]:
        """t, e, V, V'_model, V'_measured over the whole run (only with keep_series)."""
        return tuple(np.concatenate([s[k] for s in self._series]) for k in range(5))


def _rounded(x: Any) -> Any:
    """Floats to :data:`REPORT_DIGITS` significant digits below 1, that many decimals from 1 up,
    and 0 below :data:`REPORT_FLOOR`: stable text for golden-file diffs on every machine. A
    statistic of small residuals (an rms of micrometre errors, a sum over ten thousand samples)
    carries a relative rounding noise of up to 1e-8 that differs between BLAS kernels and C
    libraries; six digits stay clear of it (and are still a thousand times finer than any
    tolerance), and a value at the noise floor (an error component that is zero but for rounding)
    is written as the 0 it is."""
    if isinstance(x, float):
        if abs(x) < REPORT_FLOOR:
            return 0.0
        return float(f"{x:.{REPORT_DIGITS}f}" if abs(x) >= 1.0 else f"{x:.{REPORT_DIGITS}g}")
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_rounded(v) for v in x]
    return x


def write_json(path: Path | TextIO, data: dict[str, Any]) -> None:
    """The report as JSON, floats rounded by :func:`_rounded`."""
    text = json.dumps(_rounded(data), indent=2, sort_keys=False, allow_nan=False) + "\n"
    if isinstance(path, Path):
        path.write_text(text)
    else:
        path.write(text)


class CsvWriter:
    """Per-sample time series: t, line, e_x..e_psi (mm, deg), V, V_dot model/measured, axes (mm/deg)."""

    def __init__(self, out: TextIO, machine: Machine) -> None:
        self.m = machine
        self.w = csv.writer(out, lineterminator="\n")
        self.w.writerow(["t_s", "line", "e_x_mm", "e_y_mm", "e_z_mm", "e_phi_deg", "e_theta_deg", "e_psi_deg",
                         "V", "V_dot_model", "V_dot_measured"]
                        + [f"{a.name}_{a.unit}" for a in machine.axes])

    def add(self, sol: SolutionChunk, V: np.ndarray, model: np.ndarray, meas: np.ndarray) -> None:
        e = sol.e * UNIT_SCALE + 0.0  # + 0.0: no -0.0 in the text
        vals = self.m.to_output(sol.q) + 0.0
        t, line = sol.samples.t, sol.samples.line
        for i in range(len(t)):
            self.w.writerow([f"{t[i]:.6f}", int(line[i])] + [f"{x:.6e}" for x in e[i]]
                            + [f"{V[i]:.6e}", f"{model[i]:.6e}", f"{meas[i]:.6e}"]
                            + [f"{x:.6f}" for x in vals[i]])


def write_plots(folder: Path, builder: ReportBuilder, stem: str) -> list[Path]:
    """PNGs like the paper's Fig. 3 (position error over time) and Fig. 4 (V_dot over time)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise RedundpostError("--plot needs matplotlib: pip install 'redundpost[plot]'") from None
    t, e, _V, model, meas = builder.series()
    folder.mkdir(parents=True, exist_ok=True)
    position = [(f"e_{c}", e[:, j] * 1e3) for j, c in enumerate("xyz")]
    lyapunov = [("V' measured (eq. 14)", meas), ("V' model -e^T K K e (eq. 16)", model)]
    return [
        _figure(plt, folder / f"{stem}.position_error.png", t, position, "position error in mm",
                "Path error e, position of the TCP (cf. Fig. 3)"),
        _figure(plt, folder / f"{stem}.lyapunov.png", t, lyapunov, "dV/dt",
                "Time derivative of the Lyapunov function (cf. Fig. 4)"),
    ]


def _figure(plt: Any, path: Path, t: np.ndarray, curves: list[tuple[str, np.ndarray]], ylabel: str,
            title: str) -> Path:
    """One time plot, saved without a software/date stamp."""
    fig, ax = plt.subplots(figsize=(9, 4))
    for label, y in curves:
        ax.plot(t, y, label=label, lw=0.8)
    ax.set(xlabel="t in s", ylabel=ylabel, title=title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120, metadata={"Software": None})
    plt.close(fig)
    return path
