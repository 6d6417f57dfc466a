"""Programs on a real controller: LinuxCNC 2.9 (Debian linuxcnc-uspace), headless simulation.

    python benchmarks/linuxcnc_run.py [--source IN.nc ...] [--every N | --chord-tol MM] [--keep DIR] [--user NAME]

For each program (default: the wing, arc, a wandering wrist made here, ring-chamfer and the realworld
puma_seam_weld; one table row each at the end):

1. converts it to the ``linuxcnc`` dialect (its default density unless ``--every`` /
   ``--chord-tol`` say otherwise);
2. writes the machine's configuration (``redundpost machine export linuxcnc``) into a work folder;
3. runs ``linuxcnc <machine>.ini`` with the exported headless driver, which homes, runs the program
   and records the commanded joint positions every servo period (1 ms) with ``halsampler``.
   ``rtapi_app`` refuses to run as root: as root the run is made as ``--user`` (default ``lcnc``,
   which must exist: ``useradd -m lcnc``). LinuxCNC runs one instance per machine, so the script
   waits while another one is running;
4. prints the executed time (servo periods from the first to the last feed-move sample) against
   the planned time (the program's block times, = the conversion's planned duration) and the TCP
   deviation of the executed motion: FK of every executed servo sample, its distance to the
   programmed path (the polyline through the source's desired poses at the IPO clock, which for
   a program of straight G1 blocks like the wing is the programmed path itself: every block end
   is a sample; rotations geodesic between samples) found by a monotone nearest-pose search
   (:func:`path_distance`), and the rotation angle to the desired orientation there (the tool
   axis only for a free-spin program). Also: how close the executed motion passes each programmed
   block end (the controller blends block ends, so ``verify``'s "every block end within the
   tolerance" is reported, not required), the executed joint accelerations against the machine's
   and the blocks shorter than LinuxCNC's parabolic blends need (README "LinuxCNC in the planned
   time").

Targets: executed / planned <= 1.02, TCP deviation within the path tolerance (0.01 mm).
Needs /usr/bin/python3 with LinuxCNC's ``linuxcnc`` module, ``linuxcnc`` and ``halsampler`` on PATH.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from redundpost.dialects import get as get_dialect  # noqa: E402
from redundpost.dialects.base import ProgramInfo  # noqa: E402
from redundpost.dialects.linuxcnc import SERVO_PERIOD_S, export_config  # noqa: E402
from redundpost.jobs.convert import ConvertSettings, convert  # noqa: E402
from redundpost.machine.model import load_machine  # noqa: E402
from redundpost.pipeline import InputOptions, sample_file  # noqa: E402
from redundpost.rotations import exp3, log3, orientation_angle  # noqa: E402

FEED = 2  # motion.motion-type of a feed move (EMC_MOTION_TYPE_FEED)
LOCK = "/tmp/redundpost-linuxcnc.lock"
"""One LinuxCNC per machine (its HAL, NML and sampler shared-memory keys are fixed): runs of this
script take this lock, and wait until no other LinuxCNC process is left."""


def other_linuxcnc() -> bool:
    """True while some LinuxCNC (its server or realtime process) runs on this machine."""
    for name in ("linuxcncsvr", "rtapi_app", "milltask"):
        if subprocess.run(["pgrep", "-x", name], capture_output=True).returncode == 0:
            return True
    return False


def runuser() -> str:
    """util-linux's ``runuser`` (in /usr/sbin, which a plain user's or CI's PATH may leave out)."""
    found = shutil.which("runuser") or next((p for p in ("/usr/sbin/runuser", "/sbin/runuser") if os.access(p, os.X_OK)),
                                            None)
    if found is None:
        raise SystemExit("runuser (util-linux) not found: needed to run LinuxCNC as --user when root")
    return found


def run_linuxcnc(cfg: Path, ini: Path, program: Path, work: Path, user: str | None, timeout_s: float) -> dict:
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "RP_PROGRAM": str(program),
           "RP_SAMPLES": str(work / "samples.txt"), "RP_RESULT": str(work / "result.json"),
           "RP_TIMEOUT": str(timeout_s)}
    cmd = ["linuxcnc", str(ini)]
    if user is not None:
        pw = pwd.getpwnam(user)
        for path in [work, *work.rglob("*")]:
            os.chown(path, pw.pw_uid, pw.pw_gid)
        env["HOME"] = pw.pw_dir
        cmd = [runuser(), "-u", user, "--", "env", "-i", *[f"{k}={v}" for k, v in env.items()], *cmd]
    else:
        env["HOME"] = os.environ.get("HOME", str(work))  # no DISPLAY: nothing tries to open a window
    try:  # our own runs queue here; other LinuxCNC users are waited for below
        lock = open(LOCK, "a")
    except PermissionError:  # another user's lock file: a read-only descriptor locks as well
        lock = open(LOCK)
    fcntl.flock(lock, fcntl.LOCK_EX)
    waited, free = 0.0, 0
    while free < 3:  # no other LinuxCNC for 3 checks in a row (a queue of runs starts the next at once)
        free = free + 1 if not other_linuxcnc() else 0
        if free == 0 and waited == 0.0:
            print("waiting for another LinuxCNC to finish ...", file=sys.stderr, flush=True)
        time.sleep(5.0)
        waited += 5.0
    with open(work / "linuxcnc.log", "w") as log:
        proc = subprocess.run(cmd, cwd=cfg, env=None if user is not None else env, stdout=log,
                              stderr=subprocess.STDOUT, timeout=timeout_s + 120)
    lock.close()
    result = json.loads((work / "result.json").read_text()) if (work / "result.json").exists() else \
        {"ok": False, "errors": [{"text": f"no result from the driver (linuxcnc exit {proc.returncode}, "
                                          f"see {work / 'linuxcnc.log'})"}]}
    result["waited_s"] = waited
    return result


def path_distance(P: np.ndarray, R: np.ndarray, Pd: np.ndarray, Rd: np.ndarray, mm_per_rad: float,
                  back: int = 8, ahead: int = 64, axis_only: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each executed pose (positions ``P`` (n, 3) mm, rotations ``R`` (n, 3, 3), in path order)
    against the programmed path, the poses ``Pd``, ``Rd`` (m) joined segment by segment (position
    linear, rotation geodesic): the nearest point of the segments in a window that moves with the
    last match (``back`` segments behind, ``ahead`` ahead). A segment's point is the projection of
    the executed position on it, or, where the segment hardly moves the tool (less than 1e-6 mm:
    an in-place reorientation, a dwell), the projection of the executed rotation on its rotation.
    "Nearest" is in the combined measure position + ``mm_per_rad`` * angle, and among points equally
    near (within 1e-9) the furthest along the path: without both, a pose standing still while the
    path turns in place matches the window's first segment, the window walks backwards, and once
    the motion moves on the nearest point is out of reach (a deviation of tens of mm that is none).
    ``axis_only``: the angle between the tool axes only (a free-spin program, where the rotation
    about the tool axis is left to the solver). Returns the position distance (mm), the angle (rad), segment index and fraction per pose."""
    dP = np.diff(Pd, axis=0)
    l2 = np.einsum("ij,ij->i", dP, dP)
    rel = log3(np.swapaxes(Rd[:-1], 1, 2) @ Rd[1:])  # each segment's rotation vector, in its start frame
    r2 = np.einsum("ij,ij->i", rel, rel)
    turn = l2 < 1e-12
    n = len(P)
    dist, ang = np.empty(n), np.empty(n)
    where, frac = np.empty(n, np.int64), np.empty(n)
    j = 0
    for i in range(n):
        lo, hi = max(0, j - back), min(len(dP), j + ahead)
        d = P[i] - Pd[lo:hi]
        e = log3(np.swapaxes(Rd[lo:hi], 1, 2) @ R[i])  # the executed rotation in each segment's start frame
        u_pos = np.einsum("ij,ij->i", d, dP[lo:hi]) / np.where(turn[lo:hi], 1.0, l2[lo:hi])
        u_rot = np.einsum("ij,ij->i", e, rel[lo:hi]) / np.where(r2[lo:hi] > 0, r2[lo:hi], 1.0)
        u = np.clip(np.where(turn[lo:hi], u_rot, u_pos), 0.0, 1.0)
        pos = np.linalg.norm(d - u[:, None] * dP[lo:hi], axis=1)
        at = Rd[lo:hi] @ exp3(u[:, None] * rel[lo:hi])
        a_ = orientation_angle(np.swapaxes(at, 1, 2) @ R[i], axis_only)
        score = pos + mm_per_rad * a_
        k = int(np.flatnonzero(score <= score.min() + 1e-9)[-1])
        j = lo + k
        dist[i], ang[i], where[i], frac[i] = pos[k], a_[k], j, u[k]
    return dist, ang, where, frac


def polyline_distance(points: np.ndarray, poly: np.ndarray, back: int = 8, ahead: int = 256
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance (same units) of each of ``points`` (n, 3), taken in path order, to the polyline
    ``poly`` (m, 3): the nearest point on the segments in a window that moves with the last match
    (``back`` segments behind, ``ahead`` ahead; among equally near ones the furthest along).
    Returns distances, segment index, fraction on it."""
    seg = np.diff(poly, axis=0)
    l2 = np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-30)
    dist = np.empty(len(points))
    where = np.empty(len(points), np.int64)
    frac = np.empty(len(points))
    j = 0
    for i, p in enumerate(points):
        lo, hi = max(0, j - back), min(len(seg), j + ahead)
        d = p - poly[lo:hi]
        u = np.clip(np.einsum("ij,ij->i", d, seg[lo:hi]) / l2[lo:hi], 0.0, 1.0)
        r = d - u[:, None] * seg[lo:hi]
        r2 = np.einsum("ij,ij->i", r, r)
        k = int(np.flatnonzero(r2 <= r2.min() + 1e-18)[-1])
        j = lo + k
        dist[i], where[i], frac[i] = math.sqrt(r2[k]), j, u[k]
    return dist, where, frac


def block_end_distance(Pd: np.ndarray, Rd: np.ndarray, ends: np.ndarray, ipo_s: float, Pe: np.ndarray,
                       Re: np.ndarray, ratio: float, mm_per_rad: float, axis_only: bool = False) -> np.ndarray:
    """How close the executed poses (``Pe`` mm, ``Re``, one per servo period) pass each programmed
    block end (``Pd[ends]``, ``Rd[ends]``), in position (mm): the nearest pose of the executed
    motion (:func:`path_distance`, position + ``mm_per_rad`` * angle, so a block end that only
    turns the tool in place is found at the end of the turn) among the servo samples from the
    previous end's match up to four times the planned time between the two ends, stretched by the
    run's time ``ratio`` (a short block can run several times slower than planned), and 2 s more. The window keeps a path that comes back to a place (puma_seam_weld's
    square ends where it began) from matching a block end to a later visit."""
    idx = np.flatnonzero(ends)
    out = np.empty(len(idx))
    j, t_prev = 0, 0.0
    for n, k in enumerate(idx):
        t_k = k * ipo_s
        span = int(((t_k - t_prev) * max(ratio, 1.0) * 4.0 + 2.0) / SERVO_PERIOD_S)
        lo, hi = max(0, j - 64), min(len(Pe), j + span + 2)
        d, _, w, _ = path_distance(Pd[k][None], Rd[k][None], Pe[lo:hi], Re[lo:hi], mm_per_rad, back=0, ahead=hi - lo,
                                   axis_only=axis_only)
        out[n], j, t_prev = d[0], lo + int(w[0]), t_k
    return out


def desired_path(source: Path, m, start_from_home: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The source's desired TCP poses at the IPO clock (on the programmed path): positions (n, 3)
    in m, rotations (n, 3, 3), and which of them are programmed block ends."""
    P, R, ends = [], [], []
    for chunk in sample_file(source, m, opts=InputOptions(start_from_home=start_from_home)):
        P.append(chunk.p)
        R.append(chunk.R)
        ends.append(chunk.block_end)
    return np.concatenate(P), np.concatenate(R), np.concatenate(ends)


def executed_program(samples: np.ndarray, m, path: Path) -> int:
    """The executed joints as a linuxcnc-dialect program: the last sample before the first feed
    sample as the G0 start, then one G1 per servo period to the last feed sample."""
    mtype = samples[:, 1 + len(m.axes) + 1].astype(int)
    feed = np.flatnonzero(mtype == FEED)
    i0, i1 = int(feed[0]), int(feed[-1])
    q = samples[max(i0 - 1, 0):i1 + 2, 1:1 + len(m.axes)]
    info = ProgramInfo("executed", "linuxcnc", m.name, SERVO_PERIOD_S, (), "executed", "-", 0.0,
                       "every servo period")
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        w = get_dialect("linuxcnc").writer(fh, m, info)
        dts = np.full(len(q), SERVO_PERIOD_S)
        w.blocks(q, dts)
        w.finish()
    return i1 - i0 + 1


def wandering_wrist(path: Path) -> Path:
    """A wing-like program whose tool orientation wanders along the cut: 120 G1 blocks over 1.2 m,
    A and B on two slow sines (+-12, +-8 deg), Z on a third (2 mm), F 3000."""
    lines = ["(benchmark: a wing-like cut with a wandering wrist)", "G90 G21 G94",
             "G0 X0 Y0 Z50 A90 B0 C180"]
    for k in range(1, 121):
        x = 10.0 * k
        lines.append(f"G1 X{x:.3f} Y{30 * math.sin(k / 19):.3f} Z{50 + 2 * math.sin(k / 7):.3f} "
                     f"A{90 + 12 * math.sin(k / 11):.3f} B{8 * math.sin(k / 17):.3f} C180 F3000")
    lines.append("M30")
    path.write_text("\n".join(lines) + "\n")
    return path


DEFAULT_SOURCES = [ROOT / "samples" / "wing-edge.nc", ROOT / "samples" / "arc.nc", "wandering-wrist",
                   ROOT / "samples" / "ring-chamfer.nc", Path("/work/shared/realworld/puma_seam_weld.ngc")]
"""The programs of the table (README): the wing, arcs, a wandering wrist (made here), ring-chamfer,
puma_seam_weld (a realworld program: where it is missing it is left out)."""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", type=Path, action="append", default=None,
                    help="a program to run (repeatable; default: the table's programs)")
    ap.add_argument("--every", type=int, default=None)
    ap.add_argument("--chord-tol", type=float, default=None)
    ap.add_argument("--keep", type=Path, default=None, help="work folder to keep (default: a temporary one)")
    ap.add_argument("--user", default="lcnc", help="unprivileged user to run LinuxCNC as when run as root")
    ap.add_argument("--timeout", type=float, default=1800.0, help="s")
    ap.add_argument("--analyse-only", action="store_true",
                    help="do not run LinuxCNC: analyse the samples.txt a previous run left in --keep DIR")
    a = ap.parse_args()
    if shutil.which("linuxcnc") is None or shutil.which("halsampler") is None:
        print("LinuxCNC not installed (Debian: apt-get install linuxcnc-uspace)", file=sys.stderr)
        return 2
    user = a.user if os.geteuid() == 0 else None
    if user is not None:
        try:
            pwd.getpwnam(user)
        except KeyError:
            print(f"running as root: LinuxCNC needs an unprivileged user; create {user!r} "
                  f"(useradd -m {user}) or pass --user", file=sys.stderr)
            return 2
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="rp-linuxcnc."))
    base.mkdir(parents=True, exist_ok=True)
    os.chmod(base, 0o755)
    sources = a.source or DEFAULT_SOURCES
    rows, ok = [], True
    for src in sources:
        if str(src) == "wandering-wrist":
            src = wandering_wrist(base / "wandering-wrist.nc")
        src = Path(src)
        if not src.exists():
            print(f"{src}: missing, left out")
            continue
        work = base / src.stem if len(sources) > 1 else base
        work.mkdir(parents=True, exist_ok=True)
        os.chmod(work, 0o755)
        row = run_one(src, work, a, user)
        rows.append(row)
        ok = ok and row["ok"]
    print("\n| program | blocks | executed / planned | TCP deviation max mm | within 1.02x and tolerance |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['program']} | {r['blocks']} | {r['ratio']:.4f} | {r['dev_mm']:.4f} | {'yes' if r['ok'] else 'no'} |")
    return 0 if ok else 1


def run_one(source: Path, work: Path, a, user: str | None) -> dict:
    """One program converted, run and measured (the module docstring's steps 1-4); its table row."""
    m = load_machine("kr500-rail")
    program = work / "program.ngc"
    t0 = time.perf_counter()
    # a realworld program may leave its start pose's rotations to the machine's home (puma_seam_weld)
    home = source.suffix == ".ngc"
    result = convert(source, program, ConvertSettings.build(m, dialect="linuxcnc", every=a.every,
                                                            chord_tol_mm=a.chord_tol, start_from_home=home))
    convert_s = time.perf_counter() - t0
    planned_s = float(result.report["duration_s"])
    blocks = result.report["emitted"]["blocks"]
    row = {"program": source.name, "blocks": blocks, "ratio": float("nan"), "dev_mm": float("nan"), "ok": False}
    cfg = work / "cfg"
    files = export_config(m, cfg)
    ini = next(p for p in files if p.suffix == ".ini")
    t0 = time.perf_counter()
    if a.analyse_only:
        run = json.loads((work / "result.json").read_text())
    else:
        run = run_linuxcnc(cfg, ini, program, work, user, a.timeout)
    wall_s = time.perf_counter() - t0
    errors = [e.get("text", "") for e in run.get("errors", [])]
    samples = np.loadtxt(work / "samples.txt", ndmin=2) if (work / "samples.txt").exists() else np.zeros((0, 10))
    print(f"program: {source.name} -> linuxcnc dialect, {blocks} blocks ({result.report['samples']} IPO "
          f"samples), converted in {convert_s:.1f} s; verdict {'OK' if result.ok else 'FAIL'}")
    waited = run.get("waited_s", 0.0)
    print(f"linuxcnc: {'ran without error' if run.get('ok') else 'FAILED'} in {wall_s - waited:.1f} s wall"
          + (f" (after waiting {waited:.0f} s for another LinuxCNC)" if waited else "")
          + (f"; errors: {errors[:3]}" if errors else "") + f"; {len(samples)} servo samples")
    if not len(samples) or not np.any(samples[:, 1 + len(m.axes) + 1].astype(int) == FEED):
        print(f"no feed motion recorded (see {work})")
        return row
    mtype = samples[:, 1 + len(m.axes) + 1].astype(int)
    feed = np.flatnonzero(mtype == FEED)
    i0, i1 = int(feed[0]), int(feed[-1])
    tags = samples[:, 0].astype(np.int64)  # halsampler's sample numbers: a gap is a lost sample
    gaps = int(np.count_nonzero(np.diff(tags) != 1))
    executed_s = (tags[i1] - tags[i0] + 1) * SERVO_PERIOD_S
    ratio = executed_s / planned_s
    executed_program(samples, m, work / "executed.ngc")  # kept for inspection / redundpost verify
    Pd, Rd, ends = desired_path(source, m, home)
    Pe, Re = m.fk_batch(m.from_output(samples[max(i0 - 1, 0):i1 + 2, 1:1 + len(m.axes)]))
    tol_mm, tol_deg = result.report["verdict"]["path_tol_mm"], result.report["verdict"]["path_tol_deg"]
    axis_only = result.report.get("orientation_error") == "axis"  # a free-spin program: the tool axis
    dist, ang, seg, u = path_distance(Pe * 1e3, Re, Pd * 1e3, Rd, tol_mm / math.radians(tol_deg), axis_only=axis_only)
    ang = np.degrees(ang)
    end_pts = Pd[ends] * 1e3
    end_dist = block_end_distance(Pd * 1e3, Rd, ends, m.ipo_s, Pe * 1e3, Re, ratio, tol_mm / math.radians(tol_deg),
                                  axis_only)
    within = dist.max() <= tol_mm and ang.max() <= tol_deg
    print(f"time: executed {executed_s:.3f} s / planned {planned_s:.3f} s = {ratio:.4f} (target <= 1.02)")
    k = int(np.argmax(dist))
    print(f"TCP deviation of the executed motion ({len(Pe)} servo samples, FK) from the programmed path: max "
          f"{dist.max():.4f} mm (at executed t = {k * SERVO_PERIOD_S:.3f} s), rms {math.sqrt(np.mean(dist ** 2)):.4f} mm; "
          f"orientation max {ang.max():.5f} deg; tolerance {tol_mm:g} mm / {tol_deg:g} deg: "
          f"{'within' if within else 'OUTSIDE'}")
    print(f"programmed block ends ({len(end_pts)}): the executed motion passes them within max "
          f"{end_dist.max():.4f} mm ({np.count_nonzero(end_dist > tol_mm)} farther than {tol_mm:g} mm)")
    q_ex = samples[i0:i1 + 1, 1:1 + len(m.axes)]
    acc_out = np.array([a.max_acc * a.scale for a in m.axes])  # the exported INI's, output units
    share = np.abs(np.diff(q_ex[::4], 2, axis=0)).max(axis=0) / (4 * SERVO_PERIOD_S) ** 2 / acc_out
    blocks_read = list(get_dialect("linuxcnc").read_blocks(program, m))
    y = np.array([b.values for b in blocks_read])
    h = np.array([b.time_s if b.time_s else np.nan for b in blocks_read])[1:]
    need = 2.0 * np.max(np.abs(np.diff(y, axis=0)) / h[:, None] / acc_out, axis=1)
    short = np.isfinite(h) & (h < need)
    print(f"executed joint accelerations (over 4 ms) as a share of the machine's: max {share.max():.2f} "
          f"({m.axes[int(np.argmax(share))].name}); blocks shorter than their parabolic blends need "
          f"(2 max |w| / a): {int(short.sum())} of {len(h)}, {np.nansum(h[short]):.2f} s of the plan")
    final = samples[-1, 1:1 + len(m.axes)]
    last = blocks_read[-1].values
    end_err = float(np.max(np.abs(final - last)))
    at_end = end_err < 1e-3
    print(f"end posture: largest joint difference to the program's last block {end_err:.2g} (mm / deg): "
          f"{'the program ran to its end' if at_end else 'NOT at the end of the program'}; "
          f"{gaps} gaps in the servo samples; work folder {work}")
    ok = bool(run.get("ok") and at_end and gaps == 0 and ratio <= 1.02 and within)
    row.update(ratio=ratio, dev_mm=float(dist.max()), ok=ok)
    return row



if __name__ == "__main__":
    sys.exit(main())
