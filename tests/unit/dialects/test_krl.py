"""The krl dialect: timed PTP_SPLINE blocks, rail as E1, modules split under a size limit, read back by verify."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from redundpost import dialects
import redundpost.dialects.krl  # noqa: F401  (dialects.krl.KrlOptions)
from redundpost.errors import GcodeError, UsageError
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine, resolve_machine_path
from redundpost.quality.verify import verify

SAMPLES = Path(__file__).resolve().parents[3] / "samples"


def _machine_with(tmp_path: Path, krl_table: str):
    src = resolve_machine_path("kr500-rail").parent
    folder = tmp_path / "machine"
    shutil.copytree(src, folder, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    toml = folder / "kr500-rail.toml"
    toml.write_text(toml.read_text().replace("[output.linuxcnc]", krl_table + "\n\n[output.linuxcnc]"))
    return load_machine(toml)


@pytest.fixture(scope="module")
def wing(tmp_path_factory):
    """The wing in krl, unsplit (one module) and split into modules of at most 116,000 bytes (its
    cut is one spline block of about 109 kB, with the targets its spline needs: no axis rests
    inside it). Under --rail auto, whose rail comes to rest often enough to cut there (the planned
    rail rests at the start and the end only: the default falls back to auto there)."""
    tmp = tmp_path_factory.mktemp("krl")
    m = load_machine("kr500-rail")
    one = tmp / "one" / "WING.src"
    r1 = convert(SAMPLES / "wing-edge.nc", one, ConvertSettings.build(m, dialect="krl", rail="auto"))
    ms = _machine_with(tmp, "[output.krl]\nmax_module_bytes = 116000")
    split = tmp / "split" / "WING.src"
    r2 = convert(SAMPLES / "wing-edge.nc", split, ConvertSettings.build(ms, dialect="krl", rail="auto"))
    return m, ms, one, split, r1, r2


def test_main_program_calls_the_modules_in_order_and_each_stays_under_the_limit(wing):
    m, ms, one, split, r1, r2 = wing
    assert r1.ok and r2.ok, (r1.problems, r2.problems)
    assert sorted(p.name for p in one.parent.iterdir()) == ["WING.src", "WING_001.src"]
    modules = sorted(p for p in split.parent.iterdir() if p.name != "WING.src")
    assert len(modules) >= 2
    main = split.read_bytes().decode()
    calls = re.findall(r"^(WING_\d{3})\( \)\r$", main, re.M)
    assert calls == [p.stem for p in modules]
    for p in modules:
        raw = p.read_bytes()
        assert len(raw) <= 116000
        assert raw.count(b"\r\n") == raw.count(b"\n")  # CRLF throughout
        text = raw.decode()
        assert text.startswith(f"DEF {p.stem}( )\r\n") and text.endswith("END\r\n")
        assert text.count("PTP_SPLINE") == text.count("ENDSPLINE")


def test_time_blocks_add_up_and_the_rail_speed_is_an_external_axis(wing):
    """PARTs of every block sum to 100 exactly, ENDs to the planned time; the rail's limits via $VEL_EXTAX/$ACC_EXTAX, never $VEL_AXIS[7]."""
    m, ms, one, split, r1, r2 = wing
    total = 0.0
    for p in sorted(split.parent.glob("WING_*.src")):
        for block in re.findall(r"PTP_SPLINE\r\n(.*?)ENDSPLINE", p.read_bytes().decode(), re.S):
            parts = [float(x) for x in re.findall(r"TIME_BLOCK PART = ([0-9.]+)", block)]
            assert len(parts) == block.count("SPTP") - 1
            assert round(sum(parts) * 1e6) == 100_000_000
            total += float(re.search(r"TIME_BLOCK END = ([0-9.]+)", block).group(1))
    assert total == pytest.approx(r2.report["duration_s"], abs=1e-5)
    main = split.read_text()
    assert "$VEL_EXTAX[1] = 100" in main and "$ACC_EXTAX[1] = 100" in main
    assert not re.search(r"\$(VEL|ACC)_AXIS\[([7-9]|1[0-9])\]", main)
    target = re.search(r"SPTP \{(.*)\}", main).group(1)
    assert [c.split()[0] for c in target.split(",")] == ["A1", "A2", "A3", "A4", "A5", "A6", "E1"]


def test_split_and_unsplit_programs_read_back_to_the_same_path_and_verify(wing):
    m, ms, one, split, r1, r2 = wing
    d = dialects.get("krl")
    a = [b for b in d.read_blocks(one, m)]
    b = [b for b in d.read_blocks(split, ms)]
    assert len(a) == len(b) == r1.report["emitted"]["blocks"]
    assert np.array_equal(np.stack([x.values for x in a]), np.stack([x.values for x in b]))
    ta = np.array([x.time_s or 0.0 for x in a])
    tb = np.array([x.time_s or 0.0 for x in b])
    assert np.allclose(ta, tb, rtol=0, atol=1e-8 * 97.4 + 1e-6)
    for path, machine in ((one, m), (split, ms)):
        result = verify(path, SAMPLES / "wing-edge.nc", machine)
        assert result.passed, result.line()


def test_tampered_programs_are_caught(wing, tmp_path):
    m, ms, one, split, r1, r2 = wing
    folder = tmp_path / "t"
    shutil.copytree(one.parent, folder)
    module = folder / "WING_001.src"
    text = module.read_text()
    first = re.search(r"TIME_BLOCK PART = ([0-9.]+)", text)
    module.write_text(text[:first.start(1)] + "5.000000" + text[first.end(1):])
    with pytest.raises(GcodeError, match="add up to 100"):
        list(dialects.get("krl").read_blocks(folder / "WING.src", m))
    start = text.index("TIME_BLOCK START")  # the timed targets after the block's start point
    module.write_text(text[:start] + text[start:].replace("E1 960.0000}", "E1 960.1000}", 3))
    result = verify(folder / "WING.src", SAMPLES / "wing-edge.nc", m)
    assert not result.passed and result.position_over > 0
    module.write_text(text.replace("E1 960.0000}", "E1 960.1000}", 1))  # the block's start moved
    with pytest.raises(GcodeError, match="start where the robot stands"):
        list(dialects.get("krl").read_blocks(folder / "WING.src", m))


def test_krl_needs_a_module_name_and_files(tmp_path):
    m = load_machine("kr500-rail")
    with pytest.raises(UsageError, match="KRL module name"):
        convert(SAMPLES / "line.nc", tmp_path / "1line.src", ConvertSettings.build(m, dialect="krl"))
    with pytest.raises(UsageError, match="stdout"):
        convert(SAMPLES / "line.nc", "-", ConvertSettings.build(m, dialect="krl"))
    assert list(tmp_path.iterdir()) == []
    out = convert(SAMPLES / "line.nc", None, ConvertSettings.build(m, dialect="krl"))
    assert out.output.name == "line.src" and out.output.exists()
    out.output.unlink()
    (out.output.parent / "line_001.src").unlink()


# --- KRL that a KRC4 runs as planned ----------------------------------------------------------

from click.testing import CliRunner  # noqa: E402

from oracles.krl_written import read_program  # noqa: E402
from redundpost.cli import main  # noqa: E402
from redundpost.errors import MachineError  # noqa: E402

EVENTS = """(events: M8 while the tool moves on along a line, a dwell)
N10 G90 G21 G94
N20 T1 M6 (tool change)
N30 S12000 M3
N40 G0 X1650.0 Y0.0 Z20.0 A90 B0 C180
N50 G1 X1700.0 F3000
N55 M8
N60 G1 X1750.0
N65 G1 X1750.0 Y20
N70 G4 P1.5
N90 G1 X1800.0 Y0
N100 M5
N110 M30
"""

PART_S = 1e-8  # a segment time read back from PART (6 decimals of %) is within 1e-8 of the block time


def _convert(tmp_path: Path, src: Path, m=None, name: str = "P.src", rail: str | None = None):
    m = m or load_machine("kr500-rail")
    out = tmp_path / "out" / name
    res = convert(src, out, ConvertSettings.build(m, dialect="krl", rail=rail))
    return m, out, res


@pytest.fixture(scope="module")
def events(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("krl-events")
    src = tmp / "events.nc"
    src.write_text(EVENTS)
    m, out, res = _convert(tmp, src, rail="auto")  # auto: the rail moves where the M8 falls due
    assert res.ok, res.problems
    return m, src, out, read_program(out)


def test_a_spline_block_holds_only_sptp_trigger_and_time_block_lines(events):
    """The M8 falls due while the tool moves on along a line (no block may end there): it is a path trigger
    calling the event module, whose CASE holds the placeholder; the M/S/T before and after the
    motion stand outside the blocks; verify reads the trigger's words in place."""
    m, src, out, prog = events
    triggers = []
    for block in prog.blocks:
        for line in block.body:
            assert re.match(r"(SPTP \{|TRIGGER WHEN PATH=0 ONSTART DELAY=0 DO |TIME_BLOCK (START|PART = |END = ))",
                            line), line
            if line.startswith("TRIGGER"):
                triggers.append(line)
    assert triggers == ["TRIGGER WHEN PATH=0 ONSTART DELAY=0 DO P_EV(1) PRIO=-1 ;@ M8"]
    ev = (out.parent / "P_EV.src").read_bytes().decode()
    assert re.search(r"DEF P_EV\(N:IN\)\r\n  INT N\r\n.*SWITCH N\r\n    CASE 1\r\n      ;@ M8\r\n  ENDSWITCH\r\nEND\r\n$",
                     ev, re.S)
    outside = [v for k, v in prog.items if k == "line" and v.startswith(";@")]
    assert outside == [";@ T1 M6", ";@ S12000 M3", ";@ M5", ";@ M30"]
    from redundpost.dialects.base import PassThrough
    words = [x.words for x in dialects.get("krl").read_items(out, m) if isinstance(x, PassThrough)]
    assert words == [("T1", "M6"), ("S12000", "M3"), ("M8",), ("M5",), ("M30",)]
    # krl plans with the S-curve time law, whose end brings every axis to rest: the program
    # passes with the accelerations and the rest at the end in the verdict
    r = verify(out, src, m)
    assert r.passed and r.stop.ok and r.acceleration is not None and r.acceleration.ok, r.line()


def _at_rest(m, before: np.ndarray, after: np.ndarray, dt: float) -> bool:
    """An axis that ends (or starts) a segment of ``dt`` s at rest, accelerating at most its
    max_acceleration, covers at most a_max dt^2 / 2 over it (plus the written rounding)."""
    a_max = np.array([a.max_acc * a.scale for a in m.axes])  # mm/s^2, deg/s^2, in output order
    rounding = np.array([1e-4 if a.kind == "prismatic" else 1e-5 for a in m.axes])
    return bool(np.all(np.abs(after - before) <= 0.5 * a_max * dt * dt * 1.001 + rounding))


@pytest.mark.parametrize("sample", ["ring-chamfer.nc", "wing-edge.nc", "events"])
def test_spline_blocks_end_only_where_every_axis_rests(sample, events, tmp_path):
    """Finite differences of the written targets at every ENDSPLINE that another block follows:
    the last segment before and the first one after are both within what an axis at rest there
    can cover. (ring-chamfer's tool rests 20 times while the rail moves at up to 285 mm/s: one
    block.)"""
    if sample == "events":
        m, _, out, prog = events
    else:
        m, out, res = _convert(tmp_path, SAMPLES / sample)
        # ring-chamfer's rail under auto is above its acceleration where no feed relieves it, which
        # fails the verdict (the program is written): the blocks' structure is what is checked here
        assert res.ok or all("no slower feed relieves" in p for p in res.problems), res.problems
        prog = read_program(out)
    order = sorted(range(len(m.axes)), key=lambda k: ["A1", "A2", "A3", "A4", "A5", "A6", "E1"].index(
        dialects.krl.KrlOptions(m).components[k]))
    m_axes = type("Axes", (), {"axes": [m.axes[k] for k in order]})  # the axes in KRL component order
    blocks = prog.blocks
    assert all(len(b.targets) >= 2 for b in blocks)
    for b, nxt in zip(blocks[:-1], blocks[1:]):
        assert _at_rest(m_axes, b.targets[-2], b.targets[-1], b.times[-1])
        assert _at_rest(m_axes, nxt.targets[0], nxt.targets[1], nxt.times[0])
    if sample == "ring-chamfer.nc":
        assert len(blocks) == 1


def test_no_segment_shorter_than_the_interpolation_cycle_where_the_tolerance_allows(tmp_path):
    """line.nc: ramps from and to rest along the rail, once 4 ms samples; with the default 12 ms
    floor every segment lasts at least 12 ms, and verify still passes. A floor given in
    [output.krl] is checked where it is read."""
    m, out, res = _convert(tmp_path, SAMPLES / "line.nc")
    assert res.ok, res.problems
    times = np.concatenate([b.times for b in read_program(out).blocks])
    assert times.min() >= 0.012 - PART_S * times.sum()
    assert verify(out, SAMPLES / "line.nc", m).passed
    m4 = _machine_with(tmp_path / "m4", "[output.krl]\nmin_segment_s = 0.004")
    _, out4, _ = _convert(tmp_path / "four", SAMPLES / "line.nc", m4)
    assert np.concatenate([b.times for b in read_program(out4).blocks]).min() < 0.012
    for bad in ("0", "-0.012", "1.5", '"12 ms"', "true"):
        with pytest.raises(MachineError, match=r"\[output.krl\] min_segment_s"):
            convert(SAMPLES / "line.nc", tmp_path / "x" / "P.src",
                    ConvertSettings.build(_machine_with(tmp_path / f"b{len(bad)}{bad[:1]}",
                                                        f"[output.krl]\nmin_segment_s = {bad}"), dialect="krl"))


def test_external_axis_limits_scaled_by_the_cell_reduction_factors(tmp_path):
    """RedVelExAx 50 %, RedAccExAx 30 %: the approach's 20 % becomes 10 %, the timed part's 100 %
    becomes 50 % and 30 % (whole percent, rounded down); the robot axes unchanged."""
    ms = _machine_with(tmp_path, "[output.krl]\nred_vel_extax_percent = 50\nred_acc_extax_percent = 30")
    _, out, res = _convert(tmp_path, SAMPLES / "line.nc", ms)
    main_text = out.read_text()
    assert re.findall(r"\$VEL_EXTAX\[1\] = (\d+)", main_text) == ["10", "50"]
    assert re.findall(r"\$ACC_EXTAX\[1\] = (\d+)", main_text) == ["30"]
    assert re.findall(r"\$VEL_AXIS\[1\] = (\d+)", main_text) == ["20", "100"]
    with pytest.raises(MachineError, match="red_vel_extax_percent: must be 1..100"):
        _convert(tmp_path / "b", SAMPLES / "line.nc", _machine_with(tmp_path / "m2", "[output.krl]\nred_vel_extax_percent = 150"))


def test_the_program_size_is_checked_as_a_whole(tmp_path):
    """Modules of 116,000 bytes each, but the program over 117,000 bytes in total: refused before
    anything is written."""
    ms = _machine_with(tmp_path, "[output.krl]\nmax_module_bytes = 116000\nmax_program_bytes = 117000")
    with pytest.raises(UsageError, match=r"more than 117,000 bytes .*max_program_bytes.*4 MB"):
        _convert(tmp_path, SAMPLES / "wing-edge.nc", ms)
    assert not (tmp_path / "out").exists() or list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("name, why", [("IF.src", "KRL keyword"), ("END.src", "KRL keyword"),
                                       ("end.src", "KRL keyword"), ("BAS.src", "KUKA system software"),
                                       ("ir_stopm.src", "KUKA system software"), ("sps.src", "KUKA system software"),
                                       ("A" * 21 + ".src", "at most 24")])
def test_module_names_that_a_controller_would_misread_are_refused(tmp_path, name, why):
    res = CliRunner().invoke(main, ["convert", str(SAMPLES / "line.nc"), "-o", str(tmp_path / name),
                                    "--dialect", "krl"])
    assert res.exit_code == 2, res.output
    assert why in res.output and "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []
    assert dialects.get("krl").default_output(Path("if.nc")).name == "Pif.src"
