"""RS274 tool-vector input: Sinumerik ``A3= B3= C3=``, ``--ijk-tool-vector``, ``--spin-start``.

Expected values come from outside the converter: the programs of the round-trip tests are made by
FK of a known joint trajectory (the tool tip and the TCP z axis of a posture the machine can
take), the ring's tool axis is the cone written down by hand (tilt 30 deg towards the centre),
and the reader's vectors are normalised by hand (3-0-4 triangle).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost import dialects
from redundpost.cli import main
from redundpost.errors import GcodeError, UsageError
from redundpost.inputs import read_program, tool_vector
from redundpost.inputs.rs274.toolvector import read_text, uses_tool_vector
from redundpost.machine.model import load_machine
from redundpost.program import Segment
from redundpost.rotations import abc_to_matrix

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "samples"))
import make_samples  # noqa: E402

TOL_MM, TOL_DEG = 0.01, 0.01


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


def _segments(text: str, **kw) -> list[Segment]:
    return [s for s in read_text(text, **kw) if isinstance(s, Segment)]


def _z(seg_pose) -> np.ndarray:
    return abc_to_matrix(*seg_pose[3:6])[:, 2]


# --- the reader ------------------------------------------------------------------------------


def test_vector_normalised_components_left_out_are_zero_and_absolute_under_g91() -> None:
    segs = _segments("G90 G21 G94\nG0 X0 Y0 Z50 A3=0 B3=0 C3=7\nG1 X100 F3000 A3=3 C3=4\n"
                     "G91 G1 X10 B3=-2\nM30\n")
    assert [s.kind for s in segs] == ["start", "line", "line"]
    # TCP z = -v/|v|: (0,0,-1); -(3,0,4)/5; -(0,-1,0) (absolute under G91, A3 C3 left out: 0)
    for seg, z in zip(segs, [(0, 0, -1), (-0.6, 0, -0.8), (0, 1, 0)]):
        assert np.allclose(_z(seg.end), z, atol=1e-12)
    assert np.allclose(segs[1].end[:3], (0.1, 0, 0.05)) and np.allclose(segs[2].end[:3], (0.11, 0, 0.05))
    assert np.allclose(segs[1].start[3:], segs[0].end[3:])  # a segment starts with the previous frame


def test_first_frame_is_program_x_made_perpendicular_and_a_vector_only_line_turns_in_place() -> None:
    segs = _segments("G0 X0 Y0 Z0 A3=1 B3=0 C3=1\nG1 F1000\nA3=0 B3=1 C3=1\n")
    R = abc_to_matrix(*segs[0].end[3:])
    z = -np.array([1, 0, 1]) / math.sqrt(2)
    x = np.array([1.0, 0, 0]) - z[0] * z
    assert np.allclose(R[:, 2], z) and np.allclose(R[:, 0], x / np.linalg.norm(x))
    turn = segs[1]
    assert turn.kind == "line" and turn.start[:3] == turn.end[:3] == segs[0].end[:3]
    assert np.allclose(_z(turn.end), -np.array([0, 1, 1]) / math.sqrt(2))


def test_ijk_tool_vector_in_g0_g1_and_r_form_arcs_keep_the_axis() -> None:
    segs = _segments("G0 X0 Y0 Z50 I0 J0 K1\nG1 X10 I1 J0 K1 F100\nG2 X30 R10\n", ijk=True)
    assert [s.kind for s in segs] == ["start", "line", "arc"]
    assert np.allclose(_z(segs[1].end), -np.array([1, 0, 1]) / math.sqrt(2))
    assert np.allclose(segs[2].start[3:], segs[2].end[3:])


def test_start_from_home_takes_the_home_frame() -> None:
    home = (0.1, 0.2, 0.3, 0.5, 0.2, 3.0)
    segs = _segments("G1 X10 F100\nG1 X20 A3=0 B3=0 C3=1\n", initial=home)
    assert segs[0].kind == "start" and np.allclose(segs[0].end[3:], home[3:])
    assert np.allclose(_z(segs[1].end), (0, 0, -1))


@pytest.mark.parametrize("text, ijk, where, what", [
    ("G0 X0 Y0 Z0 A3=0 B3=0 C3=0\n", False, "1:13", "zero tool vector"),
    ("G0 X0 Y0 Z0 I0 J0 K0\n", True, "1:13", "zero tool vector"),
    ("G0 X0 Y0 Z0 C3=1\nG1 X5 A10 F100\n", False, "2:7", "A angle word in a tool-vector program"),
    ("G0 X0 Y0 Z0 A3=1 A3=1\n", False, "1:18", "repeated A3= word"),
    ("G0 X0 Y0 Z0 C3=1 X1=4\n", False, "1:18", "X1= is not a word"),
    ("G0 X0 Y0 Z0\nG1 X1 C3=1 F10\n", False, "1:4", "needs the tool vector"),
    ("G0 X0 Y0 Z0 K1\nG2 X10 I5 J0 F100\n", True, "2:8", "I word in a G2 arc with --ijk-tool-vector"),
    ("G0 X0 Y0 Z0 K1\nG1 X1 C3=1 F10\n", True, "2:7", "C3= with --ijk-tool-vector"),
    ("G0 X0 Y0 Z0 C3=1\nG4 P1 C3=1\n", False, "2:7", "a tool vector in a G4 dwell block"),
])
def test_located_errors(text: str, ijk: bool, where: str, what: str) -> None:
    with pytest.raises(GcodeError) as err:
        list(read_text(text, ijk=ijk))
    assert f"<input>:{where}:" in str(err.value) and what in str(err.value)


def test_detection_reads_code_not_comments_and_the_option_needs_rs274(tmp_path: Path) -> None:
    vec, comment, apt = tmp_path / "v.mpf", tmp_path / "c.nc", tmp_path / "a.apt"
    vec.write_text("G0 X0 Y0 Z0 A3 = 0 B3=0 C3=1\n")
    comment.write_text("(A3=1 in a comment)\nG0 X0 Y0 Z0 A90 B0 C180 ; C3=1\n")
    apt.write_text("GOTO/0,0,0,0,0,1\n")
    assert uses_tool_vector(vec) and tool_vector(vec)
    assert not uses_tool_vector(comment) and not tool_vector(comment)
    assert tool_vector(comment, ijk_tool_vector=True)
    with pytest.raises(UsageError, match="--ijk-tool-vector reads RS274"):
        tool_vector(apt, ijk_tool_vector=True)
    assert [s.kind for s in read_program(vec) if isinstance(s, Segment)] == ["start"]


def test_cli_errors_exit_2_with_file_line_column(tmp_path: Path) -> None:
    bad, ok = tmp_path / "bad.nc", tmp_path / "ok.nc"
    bad.write_text("G0 X1000 Y0 Z400 A3=0 B3=0 C3=1\nG1 X1100 A3=0 B3=0 C3=0 F1000\n")
    ok.write_text("G0 X1000 Y0 Z400 A90 B0 C180\nG1 X1100 F1000\n")
    for cmd in (["convert", str(bad), "-o", str(tmp_path / "o.nc")], ["check", str(bad)]):
        res = CliRunner().invoke(main, cmd)
        assert res.exit_code == 2 and f"{bad}:2:10: zero tool vector" in res.output, res.output
        assert "Traceback" not in res.output
    assert not (tmp_path / "o.nc").exists()
    for args, what in ((["--spin-start", "10"], "--spin-start needs the spin free"),
                       (["--free-spin", "--spin-start", "nan"], "--spin-start must be a finite angle")):
        res = CliRunner().invoke(main, ["convert", str(ok), "-o", str(tmp_path / "o.nc"), *args])
        assert res.exit_code == 2 and what in res.output, res.output
    res = CliRunner().invoke(main, ["tune", str(ok), "--spin-start", "10", "--budget", "20"])
    assert res.exit_code == 2 and "--spin-start needs the spin free" in res.output, res.output
    res = CliRunner().invoke(main, ["check", str(ok), "--ijk-tool-vector"])  # no I J K: still valid
    assert res.exit_code == 2 and "A angle word in a tool-vector program" in res.output


# --- round trips through FK of known joint trajectories ------------------------------------------


def _trajectory(machine, n: int = 31) -> tuple[np.ndarray, np.ndarray]:
    """Tip positions (mm) and tool vectors (tip to spindle, unit) along a known joint trajectory."""
    s = np.linspace(0.0, 1.0, n)
    values = np.stack([1200.0 + 600.0 * s, 90.0 + 8.0 * np.sin(math.pi * s), -60.0 + 5.0 * s, 100.0 - 6.0 * s,
                       10.0 * np.sin(2 * math.pi * s), 50.0 + 15.0 * np.sin(math.pi * s), 20.0 * s], axis=1)
    p, R = machine.fk_batch(machine.from_output(values))
    return p * 1e3, -R[:, :, 2]


def _program(points: np.ndarray, vectors: np.ndarray, form: str) -> str:
    rng = np.random.default_rng(1)
    lines = ["(tool vectors from FK of a known joint trajectory)", "G90 G21 G94"]
    for k, (p, v) in enumerate(zip(points, vectors)):
        v = v * rng.uniform(0.5, 3.0)  # any length: the reader normalises
        vec = (f"A3={v[0]:.8f} B3={v[1]:.8f} C3={v[2]:.8f}" if form == "orivect"
               else f"I{v[0]:.8f} J{v[1]:.8f} K{v[2]:.8f}")
        lines.append(f"{'G0' if k == 0 else 'G1'} X{p[0]:.4f} Y{p[1]:.4f} Z{p[2]:.4f} {vec}"
                     + (" F2400" if k == 1 else ""))
    return "\n".join(lines + ["M30"]) + "\n"


def _emitted(path: Path, machine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    blocks = list(dialects.get("rs274-named").read_blocks(path, machine))
    q = machine.from_output(np.stack([b.values for b in blocks]))
    p, R = machine.fk_batch(q)
    return q, p * 1e3, R


def _check_block_ends(points: np.ndarray, vectors: np.ndarray, p: np.ndarray, R: np.ndarray) -> None:
    """Every programmed point is reached by a written block, with the programmed tool axis there."""
    for point, v in zip(points, vectors):
        k = int(np.argmin(np.linalg.norm(p - point, axis=1)))
        assert np.linalg.norm(p[k] - point) < TOL_MM
        angle = math.degrees(math.acos(min(1.0, float(np.dot(-R[k, :, 2], v)))))
        assert angle < TOL_DEG, angle


@pytest.mark.parametrize("form", ["orivect", "ijk"])
def test_fk_trajectory_converts_within_tolerance_with_the_programmed_tool_axis(form, tmp_path, machine) -> None:
    points, vectors = _trajectory(machine)
    src, out, rep = tmp_path / "traj.nc", tmp_path / "o.nc", tmp_path / "r.json"
    src.write_text(_program(points, vectors, form))
    flag = ["--ijk-tool-vector"] if form == "ijk" else []
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), *flag])
    assert res.exit_code == 0, res.output
    assert "free spin:" in res.output and "the start solve's" in res.output
    report = json.loads(rep.read_text())
    assert report["orientation_error"] == "axis" and report["verdict"]["ok"]
    assert report["free_spin"]["tool_axis_deg"]["max"] < TOL_DEG and report["free_spin"]["spin_start"] == "start solve"
    _, p, R = _emitted(out, machine)
    _check_block_ends(points, vectors, p, R)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), *flag])
    assert res.exit_code == 0, res.output
    if form == "ijk":  # without the option I J K are arc words: refused, not misread
        res = CliRunner().invoke(main, ["check", str(src)])
        assert res.exit_code == 2 and "I word without a G2/G3 arc move" in res.output


def test_spin_start_sets_the_start_spin_about_the_tool_axis(tmp_path, machine) -> None:
    points, vectors = _trajectory(machine, 7)
    src, out, rep = tmp_path / "traj.nc", tmp_path / "o.nc", tmp_path / "r.json"
    src.write_text(_program(points, vectors, "orivect"))
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep),
                                    "--spin-start", "-35"])
    assert res.exit_code == 0, res.output
    assert "(start -35.0 deg, --spin-start)" in res.output
    report = json.loads(rep.read_text())
    assert report["free_spin"]["spin_start"] == "--spin-start"
    assert abs(report["free_spin"]["spin_start_deg"] + 35.0) < 1e-6
    # by hand: the start frame's z is -v0, its x the program x made perpendicular to z; turned
    # by -35 deg about z, the TCP x axis is cos(-35) x0 + sin(-35) y0
    z = -vectors[0]
    x0 = np.array([1.0, 0, 0]) - z[0] * z
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    a = math.radians(-35.0)
    _, p, R = _emitted(out, machine)
    assert math.degrees(math.acos(min(1.0, float(np.dot(R[0, :, 0], math.cos(a) * x0 + math.sin(a) * y0))))) < 1e-4
    assert "spin start -35 deg" in out.read_text().splitlines()[5]
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0, res.output


# --- the ring: a fixed spin cannot do it, the free spin can ----------------------------------------


def test_ring_chamfer_fixed_spin_hits_a6_free_spin_converts(tmp_path, machine) -> None:
    six = tmp_path / "ring6.nc"
    six.write_text(make_samples.ring_chamfer_abc())
    # under --rail auto (the default planned rail places the arm so that A6 stays in range)
    res = CliRunner().invoke(main, ["convert", str(six), "-o", str(tmp_path / "six.nc"), "-q", "--rail", "auto"])
    assert res.exit_code == 1 and "axis A6 position" in res.output and "beyond its limit" in res.output
    src = ROOT / "samples" / "ring-chamfer.nc"
    assert src.read_text() == make_samples.ring_chamfer()
    out = tmp_path / "ring.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "-q", "--rail", "auto"])
    # on the path, and under --rail auto within every axis' limits too (the feed plan holds the
    # feed back where the rail follows the spin)
    assert res.exit_code == 0 and out.exists(), res.output
    q, p, R = _emitted(out, machine)
    # the cone by hand: tip on the circle r = 150 mm about (1500, 0, 20), the TCP z axis
    # (sin 30 cos th, sin 30 sin th, -cos 30) with th the tip's azimuth
    th = np.arctan2(p[:, 1], p[:, 0] - 1500.0)
    assert np.abs(np.hypot(p[:, 0] - 1500.0, p[:, 1]) - 150.0).max() < 0.05  # 2 deg chords: sagitta 0.023 mm
    assert np.abs(p[:, 2] - 20.0).max() < TOL_MM
    t = math.radians(30.0)
    cone = np.stack([math.sin(t) * np.cos(th), math.sin(t) * np.sin(th), np.full_like(th, -math.cos(t))], axis=1)
    # between the programmed points the axis runs on the shortest rotation, off the cone by at most
    # about (1 deg)^2 sin(30) cos(30) / 2 rad: well below 0.01 deg; allow that on top of the tolerance
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", R[:, :, 2], cone), -1.0, 1.0)))
    assert angle.max() < TOL_DEG + 0.005
    a6 = next(a for a in machine.axes if a.name == "A6")
    assert np.degrees(np.abs(q[:, a6.q_index])).max() < 90.0  # far inside +-350 deg
    # verify agrees with the conversion's verdict, the axes' accelerations in it (by default)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output


def test_exact_mode_with_spin_start_on_the_ring_verifies(tmp_path) -> None:
    """Exact mode on the 5-D task with a given start spin: the corrector holds the tip and axis
    within its tolerance, and verify (which replans the held-back feed in the same mode and spin)
    passes."""
    src = ROOT / "samples" / "ring-chamfer.nc"
    out, rep = tmp_path / "e.nc", tmp_path / "e.json"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(rep), "-q",
                                    "--exact-tol", "0.0001", "--spin-start", "20", "--rail", "auto"])
    # under auto (its held-back feed is what verify replans) every line's feed relieves its axes
    assert res.exit_code == 0, res.output
    report = json.loads(rep.read_text())
    assert report["feed_limited"]["not_feed_driven"] == [] and report["verdict"]["ok"]
    assert report["mode"] == "exact (tol 0.0001 mm)" and report["error"]["position_mm"]["max"] <= 0.0001 + 1e-9
    assert abs(report["free_spin"]["spin_start_deg"] - 20.0) < 1e-6
    # verify as the conversion's verdict, the accelerations in it (by default)
    res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src)])
    assert res.exit_code == 0 and "PASS" in res.output, res.output
