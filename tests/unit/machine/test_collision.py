"""Collision and clearance: the machines' shapes, the cell file, the checks and the clearance objective.

Every expected value is worked out here from the geometry (the DH numbers of the KR 500 R2830 in
shared/reference/robot-kr500-rail.md, the shapes' sizes in the URDF's comments, the obstacles'
sizes in each test), never copied from a run.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.errors import MachineError
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.cell import Cell, CellError, Obstacle, load_cell, read_stl
from redundpost.machine.collision import CollisionModel, segment_distance
from redundpost.machine.model import load_machine
from redundpost.quality.clearance import ClearanceCheck
from redundpost.solver import objectives

BUILTIN = Path(__file__).resolve().parents[3] / "redundpost" / "machine" / "builtin"
KUKA_HOME = dict(E1=0.0, A1=0.0, A2=-90.0, A3=90.0, A4=0.0, A5=0.0, A6=0.0)
# KUKA HOME of the KR 500 R2830 on the carriage (E1 = 0): A1 at z 1.045, A2 0.5 m forward, lower
# arm 1.3 m up, forearm 1.025 m forward and 0.055 m down: the wrist centre at (1.525, 0, 2.29) m,
# the flange face 0.29 m further along +x (the reference's check value: $FLANGE X 1815 Z 2290).
WRIST = np.array([1.525, 0.0, 2.29])


def q_of(m, values: dict[str, float]) -> np.ndarray:
    return m.from_output(np.array([values[a.name] for a in m.axes]))


def with_obstacles(m, *obstacles: Obstacle, min_clearance_mm: float = 10.0):
    return replace(m, cell=Cell(min_clearance_mm / 1000.0, obstacles, m.cell.exclude_pairs, "test", True))


def pair_index(cm: CollisionModel, a: str, b: str, shape: str | None = None) -> list[int]:
    out = []
    for k in range(len(cm.pairs)):
        names = cm.pair_names(k)
        if set(names) == {a, b}:
            i, j = cm.pairs[k]
            kinds = {type(cm.shapes[i].geometry).__name__, type(cm.shapes[j].geometry).__name__}
            if shape is None or shape in kinds:
                out.append(k)
    return out


# --- distances against closed forms ---------------------------------------------------------


def test_wrist_sphere_to_sphere_obstacle_closed_form() -> None:
    m0 = load_machine("kr500-rail")
    ball = Obstacle("ball", "sphere", (1.525, 0.0, 2.29 - 0.5, 0, 0, 0), radius=0.1)
    cm = CollisionModel(with_obstacles(m0, ball))
    R, p = cm.joint_poses(q_of(m0, KUKA_HOME)[None])
    (k,) = pair_index(cm, "link_5", "ball")
    d, w1, w2 = cm.pair_distance(k, R[0], p[0])
    assert d == pytest.approx(0.5 - 0.17 - 0.1, abs=1e-9)  # centres 0.5 m apart, radii 0.17 and 0.1
    assert w1 == pytest.approx(WRIST - [0, 0, 0.17], abs=1e-9)  # the witness points on the centre line
    assert w2 == pytest.approx(WRIST - [0, 0, 0.4], abs=1e-9)


def test_sphere_to_box_and_spindle_to_box_closed_form() -> None:
    m0 = load_machine("kr500-rail")
    # a 0.2 m cube beside the spindle: x 1.95..2.15, y 0.2..0.4, z 2.19..2.39 m
    box = Obstacle("block", "box", (2.05, 0.3, 2.29, 0, 0, 0), size=(0.2, 0.2, 0.2))
    cm = CollisionModel(with_obstacles(m0, box))
    q = q_of(m0, KUKA_HOME)
    R, p = cm.joint_poses(q[None])
    (k,) = pair_index(cm, "link_5", "block")
    nearest = np.clip(WRIST, [1.95, 0.2, 2.19], [2.15, 0.4, 2.39])  # the box point nearest the wrist
    assert cm.pair_distance(k, R[0], p[0])[0] == pytest.approx(np.linalg.norm(WRIST - nearest) - 0.17, abs=1e-9)
    # the spindle (r 0.09 along +x from the flange face at x 1.815 to 2.065) runs alongside the
    # box's face y = 0.2: 0.2 - 0.09 m, the smallest distance of all (the flange sphere, r 0.12 at
    # x 1.785: sqrt(0.165^2 + 0.2^2) - 0.12 = 0.139 m; the wrist: 0.2-odd m)
    c = cm.minimum(q[None])
    assert c.pair == ("flange", "block")
    assert c.distance_m == pytest.approx(0.2 - 0.09, abs=1e-9)


def test_cylinder_obstacle_and_rotated_pose() -> None:
    m0 = load_machine("kr500-rail")
    # a cylinder r 0.05 m, 1 m long, its axis turned from z onto y (C = -90 deg: Rx(-90) maps z to y),
    # 0.4 m above the wrist centre: its axis passes 0.4 m from the wrist centre
    rod = Obstacle("rod", "cylinder", (1.525, 0.0, 2.69, 0.0, 0.0, math.radians(-90.0)), radius=0.05, length=1.0)
    cm = CollisionModel(with_obstacles(m0, rod))
    R, p = cm.joint_poses(q_of(m0, KUKA_HOME)[None])
    (k,) = pair_index(cm, "link_5", "rod")
    d, _, w2 = cm.pair_distance(k, R[0], p[0])
    assert d == pytest.approx(0.4 - 0.05 - 0.17, abs=1e-6)
    assert w2 == pytest.approx(WRIST + [0, 0, 0.35], abs=1e-6)


def test_segment_distance_closed_forms() -> None:
    P = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 0]])
    Q = np.array([[1.0, 0, 0], [1, 0, 0], [0, 0, 0]])
    A = np.array([[0.5, 1, 0], [3, 0, 4], [0, 3, 4]])
    B = np.array([[0.5, 1, 2], [3, 0, 4], [0, 3, 4]])
    # crossing skew segments 1 apart; a point 2 beyond an end and 4 above (sqrt(4 + 16)); two points
    assert segment_distance(P, Q, A, B) == pytest.approx([1.0, math.sqrt(20.0), 5.0])


def test_mesh_obstacle_as_the_box_it_describes(tmp_path: Path) -> None:
    # a 0.2 m cube as an STL in mm (12 triangles), in binary and in ASCII
    v = np.array([[x, y, z] for x in (-100, 100) for y in (-100, 100) for z in (-100, 100)], dtype=float)
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    tri = v[np.array(faces)]
    binary = bytearray(b"\0" * 80 + struct.pack("<I", len(tri)))
    for t in tri:
        binary += struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0)
    (tmp_path / "cube.stl").write_bytes(bytes(binary))
    ascii_text = "solid cube\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {a} {b} {c}\n" for a, b, c in t) + "endloop\nendfacet\n"
        for t in tri) + "endsolid cube\n"
    (tmp_path / "cube_a.stl").write_text(ascii_text)
    assert read_stl(tmp_path / "cube.stl") == pytest.approx(tri)
    assert read_stl(tmp_path / "cube_a.stl") == pytest.approx(tri)
    (tmp_path / "cell.toml").write_text(
        '[[obstacles]]\nname = "part"\nshape = "mesh"\nfile = "cube.stl"\npose = [2050.0, 300.0, 2290.0, 0, 0, 0]\n')
    m = load_machine("kr500-rail", cell=tmp_path / "cell.toml")
    c = CollisionModel(m).minimum(q_of(m, KUKA_HOME)[None])
    assert c.pair == ("flange", "part")  # as the box of the same place and size above
    assert c.distance_m == pytest.approx(0.2 - 0.09, abs=1e-6)


# --- self-collision --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["kr500-rail", "kr10-rail"])
def test_home_posture_clear_of_itself(name: str) -> None:
    m = load_machine(name)
    c = CollisionModel(m).minimum(m.q_home[None])
    assert c is not None and c.distance_m > m.cell.min_clearance_m


def test_folded_posture_collides_with_the_rail() -> None:
    """A2 20 deg (the lower arm 20 deg below horizontal), A3 100 deg: A3 lies at
    (0.5 + 1.3 cos 20, 0, 1.045 - 1.3 sin 20) = (1.72, 0, 0.60) m and the forearm points 120 deg
    below forward, so the wrist centre is at A3 + 1.025 (-cos 60, 0, -sin 60) - 0.055 (sin 60, 0,
    cos 60)... = (1.16, 0, -0.26) m: 0.26 m below the carriage top, inside the rail bed (its top at
    z -0.2, 1.2 m wide, along x from -0.75 m): the wrist housing is in contact with the bed."""
    m = load_machine("kr500-rail")
    q = q_of(m, dict(E1=0.0, A1=0.0, A2=20.0, A3=100.0, A4=0.0, A5=0.0, A6=0.0))
    cm = CollisionModel(m)
    R, p = cm.joint_poses(q[None])
    a3 = np.array([0.5 + 1.3 * math.cos(math.radians(20)), 0.0, 1.045 - 1.3 * math.sin(math.radians(20))])
    wrist = a3 + 1.025 * np.array([-0.5, 0, -math.sqrt(3) / 2]) - 0.055 * np.array([math.sqrt(3) / 2, 0, -0.5])
    assert p[0, 5] == pytest.approx(wrist, abs=1e-9)  # the collision model's own FK
    (k,) = pair_index(cm, "world", "link_5")
    assert cm.pair_distance(k, R[0], p[0])[0] < 0  # in contact
    check = ClearanceCheck(m)
    check.add(q[None], np.zeros(1), np.array([7]))
    assert check.failing() == [7]
    assert "contact at line 7" in check.problems()[0]


def test_adjacent_links_are_not_pairs() -> None:
    cm = CollisionModel(load_machine("kr500-rail"))
    names = {frozenset(cm.pair_names(k)) for k in range(len(cm.pairs))}
    for a, b in (("link_1", "link_2"), ("link_2", "link_3"), ("link_3", "link_5"), ("link_6", "flange"),
                 ("world", "carriage"), ("carriage", "base_link"), ("base_link", "link_1")):
        assert frozenset((a, b)) not in names  # joined by a joint (KR 500's link_4 has no shape)
    assert frozenset(("link_2", "link_5")) in names
    assert frozenset(("link_3", "flange")) in names  # the spindle can fold back onto the forearm


def test_exclude_pairs_from_the_cell(tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text('exclude_pairs = [["link_3", "flange"]]\n')
    m = load_machine("kr500-rail", cell=tmp_path / "c.toml")
    names = {frozenset(CollisionModel(m).pair_names(k)) for k in range(len(CollisionModel(m).pairs))}
    assert frozenset(("link_3", "flange")) not in names
    assert frozenset(("link_5", "flange")) not in names  # the machine's own exclusions stay


# --- a program driving the arm into an obstacle ----------------------------------------------

RAIL = """(the rail carries the arm towards a post beside it)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
N30 G1 X300 F6000
N40 G1 X600
N50 G1 Y200
N60 M30
"""
# File lines: N30 is line 4, N40 line 5, N50 line 6. The program frame of kr500-rail is at world
# x 1.0 m, and the rail (weight 0.1) carries the arm with the tool: E1 = 1000 + X mm, the column
# (link_1: cylinder r 0.45 m about the A1 axis, z 0.445 .. 0.945 m) at world x = E1.
POST = """min_clearance_mm = 10.0
[[obstacles]]
name = "post"
shape = "box"
size = [200.0, 200.0, 200.0]
pose = [2000.0, 0.0, 700.0, 0.0, 0.0, 0.0]
"""
# The post: x 1.9 .. 2.1 m, y -0.1 .. 0.1, z 0.6 .. 0.8: at the column's height, beside it along
# the rail. The column's surface reaches x = E1 + 0.45 m, so the post is 1.9 - (E1 + 0.45) away:
# 0.15 m at the end of N30 (E1 1.3 m), touched at E1 1.45 m (X 450, on N40), 10 mm at X 440.


def no_push_machine(tmp_path: Path) -> Path:
    """kr500-rail with the clearance objective off (a copy of its TOML, the URDF by absolute path)."""
    text = (BUILTIN / "kr500-rail.toml").read_text()
    text = text.replace('urdf = "kr500-rail.urdf"', f'urdf = "{BUILTIN / "kr500-rail.urdf"}"')
    text = text.replace("[clik]\n", "[clik]\nclearance_gain = 0.0\n", 1)
    path = tmp_path / "nopush.toml"
    path.write_text(text)
    return path


def run(tmp_path: Path, machine, cell_text: str, name: str = "cell.toml", status: bool = False):
    src = tmp_path / "rail.nc"
    src.write_text(RAIL)
    cell = tmp_path / name
    cell.write_text(cell_text)
    # --rail auto: the rail follows the tool (E1 = 1000 + X mm), which puts the column at the post
    settings = ConvertSettings.build(machine, cell=cell, rail="auto", report=tmp_path / "r.json",
                                     status=tmp_path / "s.csv" if status else None)
    result = convert(src, tmp_path / "rail.joint.nc", settings)
    return result, json.loads((tmp_path / "r.json").read_text())


def status_rows(tmp_path: Path) -> dict[int, dict[str, str]]:
    lines = (tmp_path / "s.csv").read_text().splitlines()
    head = lines[0].split(",")
    return {int(r.split(",")[0]): dict(zip(head, r.split(","))) for r in lines[1:]}


def test_box_on_the_swept_arm_fails_at_the_expected_line(tmp_path: Path) -> None:
    result, report = run(tmp_path, no_push_machine(tmp_path), POST, status=True)
    assert not result.ok
    clear = report["clearance"]
    assert clear["lines_below"][0] == 5  # N40: the column reaches the post at X 440 .. 450
    assert 4 not in clear["lines_below"]
    assert clear["min_mm"] < 0 and "post" in clear["pair"]
    assert any("line" in p and "post" in p for p in result.problems)
    rows = status_rows(tmp_path)
    assert rows[5]["clearance_class"] == "fail" and rows[5]["clearance_pair"] == "link_1 - post"
    assert rows[4]["clearance_class"] == "ok"  # N30 ends 150 mm short of the post


def test_distance_to_the_post_at_the_end_of_n30() -> None:
    m = with_obstacles(load_machine("kr500-rail"),
                       Obstacle("post", "box", (2.0, 0.0, 0.7, 0, 0, 0), size=(0.2, 0.2, 0.2)))
    cm = CollisionModel(m)
    q = m.q_home.copy()
    q[m.axes[0].q_index] = 1.3  # E1 at the end of N30; the column's distance does not depend on A1..A6
    R, p = cm.joint_poses(q[None])
    (k,) = pair_index(cm, "link_1", "post", "Cylinder")
    assert cm.pair_distance(k, R[0], p[0])[0] == pytest.approx(1.9 - (1.3 + 0.45), abs=1e-9)


def test_clearance_objective_keeps_the_rail_off_the_post(tmp_path: Path) -> None:
    result, report = run(tmp_path, "kr500-rail", POST)
    assert result.ok, result.problems
    assert report["clearance"]["min_mm"] >= 10.0
    # the rail stops short of where the column would come within 10 mm of the post (E1 1.44 m);
    # the arm reaches the rest of the way with A1
    assert report["rail_mm"]["max"] < 1900.0 - 450.0 - 10.0


SPINDLE_CLAMP = """min_clearance_mm = 10.0
[[obstacles]]
name = "clamp"
shape = "box"
size = [100.0, 100.0, 50.0]
pose = [450.0, 0.0, 200.0, 0.0, 0.0, 0.0]
frame = "program"
"""
# A clamp over the path, in the program frame: X 400 .. 500, Z 175 .. 225 mm. The tool points
# down with its TCP at Z 50: the spindle (r 90 mm, from 100 to 350 mm above the TCP: Z 150 .. 400)
# passes through it wherever |X - 450| < 50 + 90, X 310 .. 590: on N40 only. The spindle is fixed
# to the tool, which the program places: no rail position helps.


def test_refused_located_where_the_rail_cannot_help(tmp_path: Path) -> None:
    result, report = run(tmp_path, "kr500-rail", SPINDLE_CLAMP)
    assert not result.ok
    clear = report["clearance"]
    assert clear["lines_below"] == [5]
    assert clear["pair"] == ["flange", "clamp"]
    # N30 takes 3 s (300 mm at 100 mm/s), N40 then reaches X 310 .. 590 0.1 .. 2.9 s later (+ its ramps)
    assert 3.0 + 0.1 <= clear["time_s"] <= 3.0 + 2.9 + 0.2
    assert "flange - clamp" in " ".join(result.problems) and "line 5" in " ".join(result.problems)


def test_verify_checks_the_written_program_against_the_cell(tmp_path: Path) -> None:
    result, _ = run(tmp_path, no_push_machine(tmp_path), POST)
    assert not result.ok
    out = CliRunner().invoke(main, ["verify", str(tmp_path / "rail.joint.nc"), "--against", str(tmp_path / "rail.nc"),
                                    "--machine", str(tmp_path / "nopush.toml"), "--cell", str(tmp_path / "cell.toml")])
    assert out.exit_code == 1
    assert "clearance FAIL" in out.output and "post" in out.output
    # the header records the cell (its path from the program's folder, its digest): verify finds it
    # without --cell
    header = (tmp_path / "rail.joint.nc").read_text().split("\n", 40)
    digest = hashlib.sha256((tmp_path / "cell.toml").read_bytes()).hexdigest()[:16]
    assert any(f"cell: sha256 {digest} --cell cell.toml" in line for line in header)
    against = ["verify", str(tmp_path / "rail.joint.nc"), "--against", str(tmp_path / "rail.nc"),
               "--machine", str(tmp_path / "nopush.toml")]
    out = CliRunner().invoke(main, against)
    assert out.exit_code == 1 and "clearance FAIL" in out.output and "post" in out.output
    # --cell overrides it: a cell without obstacles, and the same program is clear of itself
    (tmp_path / "empty.toml").write_text("min_clearance_mm = 10.0\n")
    out = CliRunner().invoke(main, against + ["--cell", str(tmp_path / "empty.toml")])
    assert "clearance FAIL" not in out.output and "clearance " in out.output
    # a changed cell file, and a missing one, are refused, named
    (tmp_path / "cell.toml").write_text(POST.replace("700.0", "710.0"))
    out = CliRunner().invoke(main, against)
    assert out.exit_code == 2 and "cell.toml has changed since the conversion" in out.output
    (tmp_path / "cell.toml").unlink()
    out = CliRunner().invoke(main, against)
    assert out.exit_code == 2 and "converted with --cell cell.toml (its header)" in out.output
    assert "Traceback" not in out.output


def test_clearance_term_adds_h_w_g() -> None:
    m = load_machine("kr500-rail")
    term = objectives.Clearance(20.0, 0.1)
    P = objectives.pack((term,), m)
    slot = objectives.clearance_slot(P)
    g = np.arange(1.0, m.model.nq + 1)
    P[slot] = g
    out = np.zeros(m.model.nq)
    objectives.nullspace_step(0.004, m.q_home, np.zeros((6, m.model.nq)), P, math.nan, out)
    assert out == pytest.approx(0.004 * 20.0 * g)


# --- bad cell files ----------------------------------------------------------------------------


@pytest.mark.parametrize("text, where, what", [
    ('min_clearance_mm = -1.0\n', ":1:", "min_clearance_mm"),
    ('min_clearance = 10.0\n', ":1:", "unknown key"),
    ('[[obstacles]]\nname = "a"\nshape = "cone"\n', ":3:", "shape"),
    ('[[obstacles]]\nname = "a"\nshape = "box"\n', ":1:", "size: required"),
    ('\n[[obstacles]]\nname = "a"\nshape = "box"\nsize = [1.0, 2.0]\n', ":5:", "three positive numbers"),
    ('[[obstacles]]\nname = "a"\nshape = "sphere"\nradius = 0\n', ":4:", "radius"),
    ('[[obstacles]]\nname = "a"\nshape = "sphere"\nradius = 5.0\nsize = [1, 1, 1]\n', ":5:", "not a key of shape"),
    ('[[obstacles]]\nname = "a"\nshape = "sphere"\nradius = 5.0\npose = [0, 0, 0]\n', ":5:", "six finite numbers"),
    ('[[obstacles]]\nname = "a"\nshape = "sphere"\nradius = 5.0\nframe = "tool"\n', ":5:", "frame"),
    ('[[obstacles]]\nname = "a"\nshape = "mesh"\nfile = "missing.stl"\n', ":4:", "cannot read"),
    ('[[obstacles]]\nname = "a"\nshape = "sphere"\nradius = 5.0\n[[obstacles]]\nname = "a"\nshape = "sphere"\n'
     'radius = 5.0\n', ":5:", "used twice"),
    ('[[obstacles]]\nname = "link_2"\nshape = "sphere"\nradius = 5.0\n', ":1:", "a link of the machine"),
    ('exclude_pairs = [["link_2", "nothing"]]\n', "", "no link with collision shapes or obstacle named 'nothing'"),
    ('min_clearance_mm = \n', ":1:", "malformed TOML"),
])
def test_bad_cell_files_are_refused_located(tmp_path: Path, text: str, where: str, what: str) -> None:
    (tmp_path / "c.toml").write_text(text)
    (tmp_path / "p.nc").write_text("G0 X0 Y0 Z50 A90 B0 C180\nG1 X10 F1000\n")
    out = CliRunner().invoke(main, ["convert", str(tmp_path / "p.nc"), "--cell", str(tmp_path / "c.toml"), "-q"])
    assert out.exit_code == 2
    assert "Traceback" not in out.output
    assert f"c.toml{where}" in out.output and what in out.output
    with pytest.raises(MachineError):
        load_machine("kr500-rail", cell=tmp_path / "c.toml")


def test_cell_table_in_the_machine_toml(tmp_path: Path) -> None:
    text = (BUILTIN / "kr500-rail.toml").read_text()
    text = text.replace('urdf = "kr500-rail.urdf"', f'urdf = "{BUILTIN / "kr500-rail.urdf"}"')
    text = text.replace("min_clearance_mm = 10.0\n", "min_clearance_mm = 25.0\n", 1)
    text = text.replace("\n[output]\n", '\n[[cell.obstacles]]\nname = "ball"\nshape = "sphere"\nradius = 100.0\n'
                        'pose = [0, 0, 5000, 0, 0, 0]\n\n[output]\n', 1)
    (tmp_path / "m.toml").write_text(text)
    m = load_machine(tmp_path / "m.toml")
    assert m.cell.min_clearance_mm == 25.0 and m.cell.given and m.cell.obstacles[0].radius == 0.1
    bad = text.replace('radius = 100.0', 'radius = "big"')
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(CellError, match=r"bad\.toml:\d+: obstacle 1 \(ball\) radius"):
        load_machine(tmp_path / "bad.toml")


def test_load_cell_frame_program_places_by_the_base(tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text('[[obstacles]]\nname = "s"\nshape = "sphere"\nradius = 10.0\n'
                                     'pose = [100.0, 0.0, 0.0, 0.0, 0.0, 0.0]\nframe = "program"\n')
    cell = load_cell(tmp_path / "c.toml")
    m = replace(load_machine("kr500-rail"), cell=cell)
    cm = CollisionModel(m)
    s = next(sh for sh in cm.shapes if sh.body == "s")
    # the program frame of kr500-rail is the workpiece link at world (1.0, -2.0, 0.6) m
    assert s.p == pytest.approx([1.1, -2.0, 0.6])


def test_rail_plan_corridor_leaves_out_where_the_base_meets_an_obstacle() -> None:
    """A box on the floor beside the bed: x 2.9 .. 3.1 m, y 0.45 .. 0.65, z 0.1 .. 0.3. The base
    (cylinder r 0.5 m about the A1 axis at x = E1, z 0 .. 0.45) reaches y 0.45 where its x is
    within sqrt(0.5^2 - 0.45^2) = 0.218 m of E1, so it overlaps the box for E1 within 0.1 + 0.218 m
    of 3.0 m; 10 mm of clearance add a little more. Rail positions 0.5 m away are free."""
    m = with_obstacles(load_machine("kr500-rail"),
                       Obstacle("crate", "box", (3.0, 0.55, 0.2, 0, 0, 0), size=(0.2, 0.2, 0.2)))
    cm = CollisionModel(m)
    rail = m.axes[0]
    joint = m.model.getJointId(rail.joint)
    r = np.array([2.5, 2.7, 2.9, 3.0, 3.1, 3.3, 3.5])
    blocked = cm.rail_blocked(joint, rail.q_index, r, m.q_home)
    assert blocked.tolist() == [False, True, True, True, True, True, False]
    inner = 0.1 + math.sqrt(0.5 ** 2 - 0.45 ** 2)  # overlap while |E1 - 3| < 0.318 m
    edge = cm.rail_blocked(joint, rail.q_index, np.array([3.0 - inner + 0.002, 3.0 - inner - 0.05]), m.q_home)
    assert edge.tolist() == [True, False]


CRATE = """[[obstacles]]
name = "crate"
shape = "box"
size = [200.0, 200.0, 200.0]
pose = [1500.0, 550.0, 200.0, 0.0, 0.0, 0.0]
"""
# A crate beside the bed at x 1.4 .. 1.6 m, y 0.45 .. 0.65, z 0.1 .. 0.3: the base meets it for
# E1 within 0.318 m of 1.5 m (the test above). samples/line.nc moves the tool from world x 1.0
# to 2.5 m along the rail.


def test_rail_plan_keeps_the_base_off_the_crate(tmp_path: Path) -> None:
    src = Path(__file__).resolve().parents[3] / "samples" / "line.nc"
    (tmp_path / "crate.toml").write_text(CRATE)
    r = convert(src, tmp_path / "plan.nc", ConvertSettings.build(cell=tmp_path / "crate.toml", rail="plan"))
    assert r.ok, r.problems
    rail = r.report["rail_mm"]
    assert rail["max"] < 1500.0 - 318.0 or rail["min"] > 1500.0 + 318.0
    # under --rail auto the rail follows the tool until the arm runs out of reach, then carries the
    # base through the crate: refused, on the one motion line (N30, file line 4), with its pair
    r = convert(src, tmp_path / "auto.nc", ConvertSettings.build(cell=tmp_path / "crate.toml", rail="auto"))
    assert not r.ok
    assert r.report["clearance"]["lines_below"] == [4]
    assert r.report["clearance"]["pair"] == ["base_link", "crate"]


@pytest.mark.parametrize("name", ["kr500-rail", "kr10-rail"])
def test_bounds_never_exceed_the_exact_distances(name: str) -> None:
    """The branch and bound finds every contact and the exact smallest distance only if every
    pair's bound is at most its distance where the shapes are apart, and at most 0 where they
    touch: checked on random postures, with obstacles of every primitive kind turned about all axes."""
    m0 = load_machine(name)
    rng = np.random.default_rng(7)
    home = m0.fk(m0.q_home)[0] @ m0.world_T_program.rotation.T + m0.world_T_program.translation
    obstacles = [Obstacle(f"b{i}", "box", (*(home + rng.normal(0, 0.4, 3)), *rng.uniform(-3, 3, 3)),
                          size=tuple(rng.uniform(0.02, 0.6, 3))) for i in range(4)]
    obstacles += [Obstacle(f"c{i}", "cylinder", (*(home + rng.normal(0, 0.4, 3)), *rng.uniform(-3, 3, 3)),
                           radius=float(rng.uniform(0.02, 0.3)), length=float(rng.uniform(0.02, 1.0))) for i in range(3)]
    obstacles += [Obstacle(f"s{i}", "sphere", (*(home + rng.normal(0, 0.4, 3)), 0, 0, 0),
                           radius=float(rng.uniform(0.02, 0.3))) for i in range(2)]
    m = with_obstacles(m0, *obstacles)
    cm = CollisionModel(m)
    Q = rng.uniform(m.q_lower, m.q_upper, (40, m.model.nq))
    X = cm.poses(Q)
    LB = cm.bounds(X)
    worst = -np.inf
    for i in range(len(Q)):
        W = cm.shape_poses(X[i])
        exact = np.array([cm.distance(k, W)[0] for k in range(len(cm.pairs))])
        worst = max(worst, float(np.max(LB[i] - np.maximum(exact, 0.0))))
    assert worst <= 1e-7
    # and where nothing touches, the minimum found by branch and bound is the smallest exact distance
    for i in range(len(Q)):
        W = cm.shape_poses(X[i])
        smallest = min(cm.distance(k, W)[0] for k in range(len(cm.pairs)))
        c = cm.minimum(Q[i:i + 1])
        if smallest > 0:
            assert c.distance_m == pytest.approx(smallest, abs=1e-9)
        else:
            assert c.distance_m <= 0


@pytest.mark.parametrize("name", ["kr10-rail", "kr500-rail"])
def test_line_minima_match_every_pair_at_every_sample(name: str) -> None:
    """The scan's per-line smallest distance (bounds carried between samples by the joints' travel,
    closed-form capsule and box distances, coal for the rest) is the smallest of coal's distances
    of every pair at every sample: a smooth random motion through obstacles of every kind (boxes,
    spheres, long and flat cylinders, all turned), cut into lines of uneven length."""
    m0 = load_machine(name)
    rng = np.random.default_rng(11)
    s = 0.39 if name == "kr10-rail" else 1.0
    home = m0.fk(m0.q_home)[0] @ m0.world_T_program.rotation.T + m0.world_T_program.translation

    def pose() -> tuple[float, ...]:
        return (*(home + rng.normal(0, 0.35 * s, 3)), *rng.uniform(-3, 3, 3))

    obstacles = [Obstacle(f"b{i}", "box", pose(), size=tuple(rng.uniform(0.02, 0.5, 3) * s)) for i in range(3)]
    obstacles += [Obstacle("long", "cylinder", pose(), radius=0.05 * s, length=0.8 * s),
                  Obstacle("flat", "cylinder", pose(), radius=0.25 * s, length=0.04 * s),
                  Obstacle("ball", "sphere", pose(), radius=0.1 * s)]
    m = with_obstacles(m0, *obstacles)
    cm = CollisionModel(m)
    t = np.linspace(0.0, 1.0, 90)[:, None]
    span = 0.25 * (m.q_upper - m.q_lower)
    Q = m.q_home + span * 0.5 * np.sin(2 * np.pi * (t * rng.uniform(0.3, 1.2, m.model.nq) + rng.uniform(0, 1, m.model.nq)))
    Q = np.clip(Q, m.q_lower, m.q_upper)
    lines = np.repeat(np.arange(7), [1, 30, 2, 20, 5, 31, 1])
    X = cm.poses(Q)
    exact = np.empty((len(Q), len(cm.pairs)))
    for i in range(len(Q)):
        W = cm.shape_poses(X[i])
        exact[i] = [cm.distance(k, W)[0] for k in range(len(cm.pairs))]
    found = cm.minima(Q, lines)
    assert sorted(found) == list(range(7))
    for line, c in found.items():
        rows = np.flatnonzero(lines == line)
        smallest = float(exact[rows].min())
        if smallest > 0:
            assert c.distance_m == pytest.approx(smallest, abs=2e-7)
            i, k = np.unravel_index(np.argmin(exact[rows]), exact[rows].shape)
            # the pair found is one at that distance (ties: another pair of the same two bodies or as near)
            assert exact[c.index, [kk for kk in range(len(cm.pairs)) if cm.pair_names(kk) == c.pair]].min() \
                == pytest.approx(smallest, abs=2e-7)
        else:
            assert c.distance_m <= 0
    # the motion comes close: some lines are decided by pairs within a few centimetres
    assert min(float(exact[lines == k].min()) for k in range(7)) < 0.05


def test_clearance_gradient_is_the_derivative_of_the_measure() -> None:
    """The clearance term's gradient (closed-form witness points and Jacobians in C, coal for the
    rest) against central differences of H(q) = -1/2 sum_k max(0, zone - d_k)^2 with every d_k
    coal's (a capped cylinder as the coal capsule it closes, its end spheres not again), on
    postures near obstacles of every kind."""
    from redundpost.machine.collision import Transform, coal

    m0 = load_machine("kr10-rail")
    rng = np.random.default_rng(5)
    home = m0.fk(m0.q_home)[0] @ m0.world_T_program.rotation.T + m0.world_T_program.translation
    obstacles = [Obstacle(f"b{i}", "box", (*(home + rng.normal(0, 0.12, 3)), *rng.uniform(-3, 3, 3)),
                          size=tuple(rng.uniform(0.02, 0.15, 3))) for i in range(3)]
    obstacles += [Obstacle("ball", "sphere", (*(home + rng.normal(0, 0.12, 3)), 0, 0, 0), radius=0.04),
                  Obstacle("post", "cylinder", (*(home + rng.normal(0, 0.12, 3)), 0.3, 1.0, 0), radius=0.02, length=0.3)]
    cm = CollisionModel(with_obstacles(m0, *obstacles))
    zone = 0.06
    capsule_of = {}
    for s_i, sh in enumerate(cm.shapes):
        if isinstance(sh.geometry, coal.Cylinder) and sh.capsules[0][3] == 0.0:  # capped: the capsule it closes
            capsule_of[s_i] = coal.Capsule(float(sh.geometry.radius), 2 * float(sh.geometry.halfLength))
    end_spheres = {s_i for s_i, sh in enumerate(cm.shapes) if isinstance(sh.geometry, coal.Sphere) and sh.joint
                   and any(cm.shapes[c].body == sh.body and min(np.linalg.norm(sh.p - (cm.shapes[c].R @ [0, 0, z] + cm.shapes[c].p))
                                                           for z in (-cm.shapes[c].geometry.halfLength, cm.shapes[c].geometry.halfLength)) < 1e-9
                           for c in capsule_of)}
    assert capsule_of and end_spheres  # the KR 10's lower arm, forearm and spindle
    pairs = [k for k in cm.obstacle_pairs if not set(map(int, cm.pairs[k])) & end_spheres]
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.gjk_tolerance = req.epa_tolerance = 1e-12

    def H(q: np.ndarray) -> float:
        W = cm.shape_poses(cm.poses(q[None])[0])
        total = 0.0
        for k in pairs:
            i, j = (int(x) for x in cm.pairs[k])
            res.clear()
            gi = capsule_of.get(i, cm.shapes[i].geometry)
            d = coal.distance(gi, Transform(W[i, :9].reshape(3, 3), W[i, 9:]), cm.shapes[j].geometry,
                              Transform(W[j, :9].reshape(3, 3), W[j, 9:]), req, res)
            total -= 0.5 * max(0.0, zone - d) ** 2
        return total

    checked = 0
    for _ in range(400):
        q = np.clip(m0.q_home + rng.normal(0, 0.25, m0.model.nq), m0.q_lower, m0.q_upper)
        d, g = cm.gradient(q, zone)
        if not (0.0 < d < zone - 0.005):
            continue
        h = 1e-6
        fd = np.array([(H(q + h * e) - H(q - h * e)) / (2 * h) for e in np.eye(m0.model.nq)])
        assert g == pytest.approx(fd, abs=1e-6 + 1e-4 * float(np.max(np.abs(fd))))
        checked += 1
        if checked == 6:
            break
    assert checked == 6


def test_rail_plan_corridor_leaves_out_where_the_column_meets_an_obstacle() -> None:
    """The column turns about the A1 axis in place (a cylinder r 0.45 m along it, z 0.445 .. 0.945
    m): its place depends on the rail alone, like the base's. The post (x 1.9 .. 2.1 m, y -0.1 ..
    0.1, z 0.6 .. 0.8, at the column's height, above the base's top at z 0.45) is nearer than 10 mm
    to it while 1.9 - E1 - 0.45 < 0.01 and E1 - 2.1 - 0.45 < 0.01: for E1 in (1.44, 2.56) m. The
    shoulder housing (a sphere 0.5 m off the axis) turns with A1: not the rail's alone."""
    m = with_obstacles(load_machine("kr500-rail"), Obstacle("post", "box", (2.0, 0.0, 0.7, 0, 0, 0), size=(0.2, 0.2, 0.2)))
    cm = CollisionModel(m)
    in_place = {(cm.shapes[i].body, type(cm.shapes[i].geometry).__name__) for i in range(len(cm.shapes))
                if cm._turns_in_place(i)}
    assert ("link_1", "Cylinder") in in_place and ("link_1", "Sphere") not in in_place
    rail = m.axes[0]
    joint = m.model.getJointId(rail.joint)
    r = np.array([1.0, 1.43, 1.45, 1.8, 2.0, 2.3, 2.55, 2.57, 3.0])
    blocked = cm.rail_blocked(joint, rail.q_index, r, m.q_home)
    assert blocked.tolist() == [False, False, True, True, True, True, True, False, False]


def test_clearance_gradient_unmeasured_only_where_no_pair_can_be_in_the_zone() -> None:
    """Along a smooth motion towards and past obstacles, the gradient that skips postures whose
    pairs cannot have come within the zone since the last one measured (the joints' travel times
    the levers) equals the one measured afresh at every posture, and skips a good part of the far
    ones."""
    m0 = load_machine("kr10-rail")
    t = np.linspace(0.0, 1.0, 1200)  # steps of up to 6 mrad on A1
    Q = m0.q_home + np.outer(np.sin(2 * np.pi * t), [0.3, 1.2, 0.2, 0.0, 0.0, 0.0, 0.0])  # E1 m, A1, A2 rad
    tcp = [m0.fk(Q[k])[0] @ m0.world_T_program.rotation.T + m0.world_T_program.translation for k in (300, 900)]
    # above the tool tip where the motion turns back: the spindle comes near them
    m = with_obstacles(m0, Obstacle("b", "box", (*(tcp[1] + [0.0, 0.0, 0.15]), 0, 0, 0), size=(0.1, 0.1, 0.1)),
                       Obstacle("s", "sphere", (*(tcp[0] + [0.0, 0.0, 0.15]), 0, 0, 0), radius=0.04))
    skipping, fresh = CollisionModel(m), CollisionModel(m)
    skipped = near = 0
    for q in Q:
        before = skipping._grad_anchor
        d1, g1 = skipping.gradient(q, 0.08)
        fresh._grad_anchor = None
        d0, g0 = fresh.gradient(q, 0.08)
        assert d1 == d0 and np.array_equal(g1, g0)
        skipped += skipping._grad_anchor is before
        near += math.isfinite(d0)
    assert near > 200 and skipped > (len(Q) - near) // 3  # (the levers hold for any posture: loose)
