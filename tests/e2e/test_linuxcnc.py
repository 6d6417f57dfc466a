"""The linuxcnc dialect against LinuxCNC itself: its interpreter parses our output, and the
exported configuration is well formed. Skips (saying why) where Debian's linuxcnc-uspace is missing."""

from __future__ import annotations

import configparser
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from redundpost.dialects.linuxcnc import export_config, letters_for
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine

HERE = Path(__file__).resolve().parents[1]
SAMPLES = HERE.parent / "samples"
SYSTEM_PYTHON = "/usr/bin/python3"


def _gcode_module() -> str | None:
    """Why LinuxCNC's interpreter cannot be used here (None: it can)."""
    try:
        proc = subprocess.run([SYSTEM_PYTHON, "-c", "import gcode"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as err:
        return f"{SYSTEM_PYTHON} not runnable ({err})"
    if proc.returncode != 0:
        return (f"LinuxCNC's Python module 'gcode' is not importable by {SYSTEM_PYTHON} "
                "(Debian package linuxcnc-uspace not installed)")
    return None


NO_LINUXCNC = _gcode_module()
needs_linuxcnc = pytest.mark.skipif(NO_LINUXCNC is not None, reason=NO_LINUXCNC or "")


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


def _interp(program: Path, letters: str) -> dict:
    proc = subprocess.run([SYSTEM_PYTHON, str(HERE / "linuxcnc" / "interp.py"), str(program), letters],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def _motion_lines(text: str) -> tuple[int, int, list[float]]:
    """G0 and G1 line counts and the last motion line's numbers, read off the text directly."""
    g0 = g1 = 0
    last: list[float] = []
    for line in text.splitlines():
        m = re.match(r"G([01]) ", line)
        if m:
            g0 += m.group(1) == "0"
            g1 += m.group(1) == "1"
            last = [float(v) for v in re.findall(r"[XYZABCUVW](-?[0-9.]+)", line)]
    return g0, g1, last


@needs_linuxcnc
@pytest.mark.parametrize("sample, every", [("wing-edge", None), ("arc", 1), ("orient", None)])
def test_linuxcnc_interpreter_parses_the_output(tmp_path, machine, sample, every):
    """librs274 (through LinuxCNC's gcode module, axis mask of the machine's letters) reads the
    whole program without an error, one canonical move per motion line, and ends where the last
    block says (linear letters reach the canon in inches: mm / 25.4)."""
    out = tmp_path / f"{sample}.ngc"
    result = convert(SAMPLES / f"{sample}.nc", out, ConvertSettings.build(machine, dialect="linuxcnc", every=every))
    assert result.ok, result.problems
    letters = letters_for(machine)
    got = _interp(out, letters)
    assert got["ok"], got
    g0, g1, last = _motion_lines(out.read_text())
    assert (got["traverse"], got["feed"], got["arcs"]) == (g0, g1, 0)
    assert g0 == 1 and g1 == result.report["emitted"]["blocks"] - 1
    canon_index = {c: i for i, c in enumerate("XYZABCUVW")}
    for c, value in zip(letters, last):
        expected = value if c in "ABC" else value / 25.4
        assert got["last"][canon_index[c]] == pytest.approx(expected, abs=1e-9)


@needs_linuxcnc
def test_linuxcnc_interpreter_refuses_todays_named_format(tmp_path, machine):
    """The check can fail: the rs274-named output is refused by LinuxCNC ('=' is no G-code)."""
    out = tmp_path / "line.nc"
    convert(SAMPLES / "line.nc", out, ConvertSettings.build(machine, dialect="rs274-named"))
    got = _interp(out, letters_for(machine))
    assert not got["ok"] and got["error_line"] > 0


def test_exported_configuration_matches_the_machine(tmp_path, machine):
    files = export_config(machine, tmp_path / "cfg")
    names = sorted(p.name for p in files)
    assert names == ["kr500-rail.hal", "kr500-rail.ini", "kr500-rail.var", "run_headless.py", "tool.tbl"]
    ini = configparser.ConfigParser(strict=False, inline_comment_prefixes=("#",))
    ini.read(tmp_path / "cfg" / "kr500-rail.ini")
    assert ini["KINS"]["KINEMATICS"] == "trivkins coordinates=XABCUVW kinstype=both"
    assert ini["KINS"]["JOINTS"] == "7"
    assert ini["TRAJ"]["COORDINATES"].split() == list("XABCUVW")
    # the numbers of kr500-rail.toml (data sheet ranges, speeds, the documented accelerations)
    expect = {0: ("X", 0, 8500, 2500, 2000), 1: ("A", -185, 185, 100, 300), 2: ("B", -130, 20, 79.5, 300),
              3: ("C", -100, 144, 90, 300), 4: ("U", -350, 350, 90, 300), 5: ("V", -120, 120, 100, 300),
              6: ("W", -350, 350, 163, 300)}
    for j, (letter, lo, hi, v, a) in expect.items():
        for section in (f"JOINT_{j}", f"AXIS_{letter}"):
            s = ini[section]
            assert (float(s["MIN_LIMIT"]), float(s["MAX_LIMIT"]), float(s["MAX_VELOCITY"]),
                    float(s["MAX_ACCELERATION"])) == (lo, hi, v, a), section
        assert ini[f"JOINT_{j}"]["TYPE"] == ("ANGULAR" if letter in "ABC" else "LINEAR")
    hal = (tmp_path / "cfg" / "kr500-rail.hal").read_text()
    assert all(f"net j{i}motor joint.{i}.motor-pos-cmd => joint.{i}.motor-pos-fb" in hal for i in range(7))
    assert all(f"net j{i}pos joint.{i}.pos-cmd => sampler.0.pin.{i}" in hal for i in range(7))
    assert "T99 P99" in (tmp_path / "cfg" / "tool.tbl").read_text()


from redundpost.dialects.linuxcnc import read_linuxcnc_lines  # noqa: E402
from redundpost.errors import GcodeError  # noqa: E402

GOOD = ["(redundpost 0.1.0 joint program)", "(dialect: linuxcnc)", "G17 G21 G90 G93 G64 P0.0050",
        "T1 M6 (router)", "G0 X1.0000 A2.00000 B3.00000 C4.00000 U5.00000 V6.00000 W7.00000",
        "G1 X1.5000 A2.00000 B3.00000 C4.00000 U5.00000 V6.00000 W7.00000 F15000.0000",
        "G61", "G1 X2.0000 A2.00000 B3.00000 C4.00000 U5.00000 V6.00000 W7.00000 F6000.0000",
        "G64 P0.0050", "M30"]


def test_reader_takes_blocks_words_and_path_control_lines():
    items = list(read_linuxcnc_lines(GOOD, "XABCUVW", "p.ngc"))
    blocks = [i for i in items if not hasattr(i, "words")]
    assert [b.kind for b in blocks] == ["G0", "G1", "G1"]
    assert [b.time_s for b in blocks] == [None, 60 / 15000, 60 / 6000]
    assert list(blocks[2].values) == [2.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert [i.words for i in items if hasattr(i, "words")] == [("T1", "M6"), ("M30",)]


@pytest.mark.parametrize("line, index, message, column", [
    (5, 4, "without W", 56),  # after the end of the 55-character line
    ("G1 X1.5000 A2 B3 C4 U5 V6 W7 X2 F100", 5, "axis X given twice", 30),
    ("G1 X1.5 A2 B3 C4 U5 V6 W7", 5, "G1 block without F", 26),
    ("G1 X1.5 A2 B3 C4 U5 V6 W7 Y3 F100", 5, "unexpected word Y3", 27),
    ("G1 X1.5 A2 B3 C4 U5 V6 W7 F100 (open", 5, "unclosed or nested comment", 32),
    ("G2 X1", 5, "only 'G61' or 'G64' (or 'G64 P<tol>')", 1),
    ("E1=960.0", 5, "'=' is not LinuxCNC G-code", 3),
    ("G1 X1.5 A2 B3 C4 U5 V6 W7 F", 5, "bad number after 'F'", 28),
])
def test_reader_errors_name_line_and_column(line, index, message, column):
    lines = list(GOOD)
    if isinstance(line, int):
        lines[index] = lines[index].replace(" W7.00000", "")
    else:
        lines[index] = line
    with pytest.raises(GcodeError) as err:
        list(read_linuxcnc_lines(lines, "XABCUVW", "p.ngc"))
    assert message in str(err.value) and str(err.value).startswith(f"p.ngc:{index + 1}:{column}:"), str(err.value)


def test_batch_writes_each_dialect_under_its_own_names(tmp_path):
    from redundpost.jobs.batch import batch

    src = tmp_path / "in"
    src.mkdir()
    for name in ("line.nc", "arc.nc"):
        (src / name).write_bytes((SAMPLES / name).read_bytes())
    (src / "line.mpf").write_bytes((SAMPLES / "line.nc").read_bytes())  # a twin of line.nc
    rows = batch(src, tmp_path / "out", ConvertSettings.build("kr500-rail", dialect="linuxcnc"), jobs=1)
    assert all(r.ok for r in rows), rows
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["arc.ngc", "arc.report.json", "line.mpf.ngc", "line.mpf.report.json", "line.nc.ngc",
                     "line.nc.report.json"]


def _simulation_missing() -> str | None:
    """Why LinuxCNC's simulation cannot run here (None: it can)."""
    import os
    import pwd
    import shutil

    if shutil.which("linuxcnc") is None or shutil.which("halsampler") is None:
        return "LinuxCNC not installed (Debian package linuxcnc-uspace: linuxcnc, halsampler)"
    if NO_LINUXCNC is not None:
        return NO_LINUXCNC
    if os.geteuid() == 0:
        try:
            pwd.getpwnam(LCNC_USER)
        except KeyError:
            return f"running as root: rtapi_app refuses root and the user {LCNC_USER!r} to run LinuxCNC as is missing"
    return None


LCNC_USER = "lcnc"
NO_SIMULATION = _simulation_missing()


@pytest.mark.skipif(NO_SIMULATION is not None, reason=NO_SIMULATION or "")
def test_linuxcnc_runs_the_circle_in_the_planned_time_on_the_path(request, machine):
    """The arc sample (a full circle of radius 200 mm about X200 Y0 at Z20, constant orientation)
    in the linuxcnc dialect, run on LinuxCNC 2.9 headless with the exported configuration: the
    feed moves take at most 1.02 x the block times written in the file (60 / F, read off the
    text), and every executed servo sample (1 ms, the commanded joints) puts the tool tip, by
    Pinocchio's FK, within 0.01 mm of that circle and within 0.01 deg of the start orientation."""
    import os
    import shutil
    import sys
    import tempfile

    sys.path.insert(0, str(HERE.parent / "benchmarks"))
    import linuxcnc_run  # the benchmark's runner: the lock (one LinuxCNC per machine), the user

    import pinocchio as pin

    # LinuxCNC runs as an unprivileged user when we are root: a folder it can read (pytest's
    # tmp_path is private to us), removed at the end
    work = Path(tempfile.mkdtemp(prefix="rp-linuxcnc-test."))
    os.chmod(work, 0o755)
    request.addfinalizer(lambda: shutil.rmtree(work, ignore_errors=True))
    program = work / "arc.ngc"
    result = convert(SAMPLES / "arc.nc", program, ConvertSettings.build(machine, dialect="linuxcnc"))
    assert result.ok, result.problems
    files = export_config(machine, work / "cfg")
    ini = next(p for p in files if p.suffix == ".ini")
    run = linuxcnc_run.run_linuxcnc(work / "cfg", ini, program, work, LCNC_USER if os.geteuid() == 0 else None, 600.0)
    assert run.get("ok"), run
    planned_s = sum(60.0 / float(f) for f in re.findall(r"^G1 .* F([0-9.]+)$", program.read_text(), flags=re.M))
    samples = np.loadtxt(work / "samples.txt", ndmin=2)
    n = len(machine.axes)
    feed = np.flatnonzero(samples[:, n + 2].astype(int) == 2)  # motion.motion-type 2: a feed move
    tags = samples[:, 0].astype(np.int64)
    assert np.all(np.diff(tags) == 1), "halsampler lost samples"
    executed_s = (tags[feed[-1]] - tags[feed[0]] + 1) * 0.001
    assert executed_s <= 1.02 * planned_s, (executed_s, planned_s)
    q = machine.from_output(samples[feed[0]:feed[-1] + 1, 1:1 + n])
    data = machine.model.createData()
    pTw = machine.world_T_program.inverse()
    P = np.empty((len(q), 3))
    R = np.empty((len(q), 3, 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(machine.model, data, qk)
        pose = pTw * data.oMf[machine.tcp_fid]
        P[k], R[k] = pose.translation * 1000.0, pose.rotation
    off = np.hypot(np.hypot(P[:, 0] - 200.0, P[:, 1]) - 200.0, P[:, 2] - 20.0)
    assert off.max() <= 0.01, off.max()
    turn = np.degrees(np.arccos(np.clip((np.einsum("ij,kij->k", R[0], R) - 1.0) / 2.0, -1.0, 1.0)))
    assert turn.max() <= 0.01, turn.max()
    # the run went round the circle: the far side (X400) and both half circles (Y +-200) reached
    assert P[:, 0].max() > 399.99 and P[:, 1].max() > 199.99 and P[:, 1].min() < -199.99


def test_the_mode_line_is_plain_g64_and_names_its_model(tmp_path, machine):
    """The written mode line is G64 without P (P would cap LinuxCNC's blend speed, not bound it:
    the dialect's docstring), read back as the largest parabolic blend; G64 P<tol> of older output
    as that P, G61 as the chord."""
    import math

    from redundpost.dialects import get
    from redundpost.dialects.interpolation import Chord, ParabolicBlend

    out = tmp_path / "line.ngc"
    convert(SAMPLES / "line.nc", out, ConvertSettings.build(machine, dialect="linuxcnc"))
    assert "\nG17 G21 G90 G93 G64\n" in out.read_text()
    d = get("linuxcnc")
    model = d.interpolation(path=out)
    assert isinstance(model, ParabolicBlend) and math.isinf(model.p)
    for mode, want in (("G64 P0.0050", 0.005), ("G61", None)):
        old = tmp_path / f"{mode[:3]}.ngc"
        old.write_text(out.read_text().replace("G93 G64\n", f"G93 {mode}\n"))
        got = d.interpolation(path=old)
        assert isinstance(got, Chord) if want is None else got.p == want
        assert len(list(d.read_blocks(old, machine))) == len(list(d.read_blocks(out, machine)))


def _blocks_of(text: str) -> tuple[np.ndarray, np.ndarray]:
    """The G1 blocks' values (k, 7) and times (k,) s of a linuxcnc program, read off the text."""
    rows = re.findall(r"^G[01] X(\S+) A(\S+) B(\S+) C(\S+) U(\S+) V(\S+) W(\S+)(?: F(\S+))?$", text, flags=re.M)
    values = np.array([[float(v) for v in r[:7]] for r in rows])
    times = np.array([60.0 / float(r[7]) if r[7] else np.nan for r in rows])
    return values, times


def test_the_density_evens_out_blocks_too_short_for_linuxcncs_blends(tmp_path, machine, monkeypatch):
    """A wing-like cut whose wrist wanders (the benchmark's): with the blend stage, blocks shorter
    than LinuxCNC's parabolic blends need (2 max_j |w_j| / a_j, read off the written text with the
    machine's accelerations) lose under 0.6 of the time they lose without it (0.37 s -> 0.20 s;
    the rest is the ramps from rest, whose blocks the chord test keeps short), in as many blocks
    and the same planned time, within the tolerance (on LinuxCNC 2.9 the wandering wrist ran
    1.028 x its planned time without the stage, 1.008 x with it). Under the trapezoid law, whose
    blocks those figures are of (the optimal law's blocks lose less without the stage, 0.38 s, and
    0.70 of that with it)."""
    import sys

    import redundpost.dialects.linuxcnc as lcnc

    sys.path.insert(0, str(HERE.parent / "benchmarks"))
    import linuxcnc_run

    src = linuxcnc_run.wandering_wrist(tmp_path / "ww.nc")
    acc = np.array([a.max_acc * a.scale for a in machine.axes])
    got = {}
    for spread in (False, True):
        monkeypatch.setattr(lcnc.LinuxCnc, "parabolic_blends", spread)
        out = tmp_path / f"ww-{spread}.ngc"
        result = convert(src, out, ConvertSettings.build(machine, dialect="linuxcnc", time_law="trapezoid"))
        assert result.ok, result.problems
        y, h = _blocks_of(out.read_text())
        h = h[1:]
        need = 2.0 * np.max(np.abs(np.diff(y, axis=0)) / h[:, None] / acc, axis=1)
        # a block shorter than its need runs in about sqrt(h * need) (at the blend's speed cap)
        got[spread] = (len(h), h.sum(), float(np.sum(np.maximum(h, np.sqrt(h * need)) - h)))
    assert got[True][0] == got[False][0] and got[True][1] == pytest.approx(got[False][1], abs=1e-6)
    assert got[True][2] < 0.6 * got[False][2], got
