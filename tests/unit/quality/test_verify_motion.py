"""verify checks what the robot will do: tampered programs whose every block lies on the path,
whose block ends are all reached and whose total time is right still fail, at the tampered line.

The programs are the wing sample's converted output (where the defect was found) and a straight line at
F3000 built by tests/unit/quality/test_verify.py's fixture. Expected lines and amounts are derived here from
the program text (axis values, F) and the geometry, not from verify's own code.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main

from redundpost.machine.model import load_machine
from redundpost.quality.motion import AxisLimitCheck
from redundpost.quality.verify import verify

from test_verify import built  # noqa: F401  (module fixture: line X0 -> X300 at F3000)

REPO = Path(__file__).resolve().parents[3]
WING = REPO / "samples" / "wing-edge.nc"
_MOTION = re.compile(r"(N\d+ G1 )(.*?)( F[0-9.]+)$")


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


@pytest.fixture(scope="module")
def wing(tmp_path_factory):
    from redundpost.jobs.convert import ConvertSettings, convert
    out = tmp_path_factory.mktemp("wing") / "wing.joint.nc"
    # auto: the tampers below are derived from the rail's column (E1), which moves with every block
    convert(WING, out, ConvertSettings.build(rail="auto"))
    return out, out.read_text().split("\n")[:-1]


def _motion_rows(lines: list[str]) -> list[int]:
    return [i for i, ln in enumerate(lines) if _MOTION.match(ln)]


def _parts(line: str) -> tuple[str, str, str]:
    m = _MOTION.match(line)
    assert m
    return m.group(1), m.group(2), m.group(3)


def _values(line: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r"([A-Z][A-Z0-9]*)=(-?[0-9.]+)", line)}


def _dt(line: str) -> float:
    return 60.0 / float(_parts(line)[2][2:])


def _write(tmp_path: Path, name: str, lines: list[str]) -> Path:
    f = tmp_path / name
    f.write_text("\n".join(lines) + "\n")
    return f


def _reverse(lines: list[str], rows: list[int]) -> list[str]:
    """The axis values and F of ``rows`` in reverse order; N numbers kept."""
    out = list(lines)
    parts = [_parts(lines[i]) for i in rows]
    for i, (n, _, _), (_, body, f) in zip(rows, parts, parts[::-1]):
        out[i] = n + body + f
    return out


def test_wing_with_64_blocks_reversed_fails_speed_progress_and_timing(wing, machine, tmp_path):
    out, lines = wing
    rows = _motion_rows(lines)
    seg = rows[len(rows) // 2: len(rows) // 2 + 64]
    bad = _write(tmp_path, "rev.nc", _reverse(lines, seg))
    r = verify(bad, WING, machine)
    assert not r.passed and r.path_ok and r.coverage_ok and r.timing_ok and r.events_ok, r.line()
    # speed, from the text: E1 jumps from the block before the run to the run's last block
    text = bad.read_text().split("\n")
    limit = 2500.0
    speeds = {i + 1: abs(_values(text[i])["E1"] - _values(text[i - 1])["E1"]) / _dt(text[i])
              for i in rows if i - 1 in rows or lines[i - 1].startswith("N")}
    over = sorted(line for line, v in speeds.items() if v > limit * 1.0001)
    assert over and r.speed.first_line == over[0] == seg[0] + 1
    assert r.speed.count == len(over)
    assert r.speed_ratio_max == pytest.approx(max(speeds.values()) / limit, rel=1e-6)
    # progress: inside the reversed run each block steps back by one block's length
    assert r.progress.first_line == seg[1] + 1 and r.progress.count >= 62
    assert r.block_timing.first_line == seg[0] + 1
    assert "line" in r.line() and str(seg[0] + 1) in r.line()


def test_two_adjacent_blocks_swapped_fail_progress_at_the_second(built, machine, tmp_path):  # noqa: F811
    src, _, lines = built
    rows = _motion_rows(lines)
    a, b = rows[len(rows) // 2], rows[len(rows) // 2 + 1]
    bad = _write(tmp_path, "swap.nc", _reverse(lines, [a, b]))
    r = verify(bad, src, machine)
    assert not r.passed and r.path_ok and r.coverage_ok and r.timing_ok, r.line()
    # F3000 mm/min at the 4 ms IPO clock: 0.2 mm per block; the second of the pair goes back
    # from block a+1's position to block a's, one step
    assert r.progress.first_line == b + 1 and r.progress.count == 1
    assert r.progress.worst == pytest.approx(3000 / 60 * 0.004, rel=0.01)
    assert r.speed.ok


def test_sped_up_then_slowed_blocks_keep_the_total_but_fail_block_timing(built, machine, tmp_path):  # noqa: F811
    src, good, lines = built
    rows = _motion_rows(lines)
    mid = len(rows) // 3
    fast, slow = rows[mid:mid + 100], rows[mid + 200:mid + 300]
    out = list(lines)
    saved = 0.0
    for i in fast:
        n, body, f = _parts(lines[i])
        out[i] = f"{n}{body} F{float(f[2:]) * 20:.4f}"
        saved += _dt(lines[i]) - _dt(out[i])
    for i in slow:
        n, body, f = _parts(lines[i])
        out[i] = f"{n}{body} F{60.0 / (_dt(lines[i]) + saved / len(slow)):.4f}"
    bad = _write(tmp_path, "fast.nc", out)
    r = verify(bad, src, machine)
    assert r.timing_ok and r.path_ok and r.coverage_ok, r.line()  # the total still adds up
    assert not r.passed
    # the k-th sped-up block is written at t0 + k ipo / 20 but planned at t0 + k ipo: beyond the
    # allowed +-1 IPO cycle from k = 2 on (1.9 ipo early)
    assert r.block_timing.first_line == fast[1] + 1
    assert r.speed.ok  # 20 x 50 mm/s stays under every axis limit


def test_unchanged_programs_pass_the_motion_checks(built, wing, machine):  # noqa: F811
    src, good, _ = built
    # without the accelerations: the fixture's rail does not stop with the tool (test_verify.NO_ACC)
    r = verify(good, src, machine, accelerations=False)
    assert r.motion_ok and r.passed, r.line()
    r = verify(wing[0], WING, machine)
    assert r.motion_ok and r.passed, r.line()


def test_axis_acceleration_between_blocks_by_hand():
    # one axis, limit 100 mm/s and 1000 mm/s^2; blocks of 10 ms: speeds 0, 5, 5, 20 mm/s... in mm
    values = np.array([[0.0], [0.0], [0.05], [0.10], [0.30]])
    dt = np.array([np.nan, 0.01, 0.01, 0.01, 0.01])
    check = AxisLimitCheck(["X"], ["mm"], np.array([100.0]), np.array([0.0]), np.array([1000.0]))
    check.feed(values[:3], dt[:3], np.zeros(3), np.arange(1, 4))  # streamed in two chunks
    check.feed(values[3:], dt[3:], np.zeros(2), np.arange(4, 6))
    # speeds per block 0, 5, 5, 20 mm/s; accelerations (5-0)/0.01 = 500, 0, (20-5)/0.01 = 1500 mm/s^2
    assert check.speed.ok and check.max_ratio == pytest.approx(0.2)
    assert check.acc.count == 1 and check.acc.first_line == 5
    assert check.acc.worst == pytest.approx(1.5)


def test_axis_range_by_hand_with_the_written_rounding():
    # two axes, X in [0, 100] mm and A in [-120, 120] deg, written to 0.5e-4 / 0.5e-5 (half a digit):
    # 100.00004 mm and -120.000004 deg are the rounding of a value on the range's end (pass);
    # 100.0001 mm (line 3) and -120.2 deg (lines 5, 6, streamed in a second chunk) are beyond
    from redundpost.quality.motion import AxisRangeCheck

    check = AxisRangeCheck(["X", "A"], ["mm", "deg"], np.array([0.0, -120.0]), np.array([100.0, 120.0]),
                           np.array([0.5e-4, 0.5e-5]))
    check.feed(np.array([[0.0, 0.0], [100.00004, -120.000004], [100.0001, 0.0]]), np.array([1, 2, 3]))
    check.feed(np.array([[50.0, 119.9], [50.0, -120.2], [100.0, -120.1]]), np.array([4, 5, 6]))
    f = check.finding
    assert f.count == 3 and f.first_line == 3
    assert f.first_text == "X at 100.0001 mm, beyond its range [0, 100] mm"
    assert f.worst == pytest.approx(0.2) and f.worst_line == 5  # the largest excess, in its axis' unit


def test_axis_speed_allowance_is_the_written_rounding():
    # a plan exactly at the 100 mm/s limit, written with 0.05 mm rounding (h) per value: 4 ms at
    # 0.4 mm may read back as 0.5 mm; allowed (100 * 0.004 + 2 * 0.05) / 0.004 = 125 mm/s
    check = AxisLimitCheck(["X"], ["mm"], np.array([100.0]), np.array([0.05]))
    check.feed(np.array([[0.0], [0.5], [1.1]]), np.array([np.nan, 0.004, 0.004]), np.zeros(3),
               np.array([1, 2, 3]))
    assert check.speed.count == 1 and check.speed.first_line == 3  # 150 mm/s fails, 125 does not


def _first_over_acceleration(text: list[str], limits: dict[str, float]) -> tuple[int | None, str | None]:
    """The first file line (1-based) where an axis' acceleration between blocks, by finite
    differences of the text's values and F, exceeds its limit by more than 1 %, and the axis
    furthest over its limit there."""
    rows = [i for i, ln in enumerate(text) if ln.startswith("N")]  # the G0 start block too
    for a, b, c in zip(rows, rows[1:], rows[2:]):
        ratio = {}
        for name, limit in limits.items():  # every axis
            v1 = (_values(text[b])[name] - _values(text[a])[name]) / _dt(text[b])
            v2 = (_values(text[c])[name] - _values(text[b])[name]) / _dt(text[c])
            ratio[name] = abs(v2 - v1) / (0.5 * (_dt(text[b]) + _dt(text[c]))) / limit
        worst = max(ratio, key=ratio.get)
        if ratio[worst] > 1.01:
            return c + 1, worst
    return None, None


def test_axis_accelerations_from_the_machine_toml_are_checked(machine, tmp_path):
    # samples/orient.nc turns the tool on the spot. Converted, every axis stays within its
    # acceleration (the feed plan holds each rotation back), by finite differences of
    # the text. One block written in half its time and the next in 1.5 times (the total and every
    # position unchanged) makes the axes jump in speed: verify must name the first such line
    from redundpost.jobs.convert import ConvertSettings, convert
    src = REPO / "samples" / "orient.nc"
    out = tmp_path / "orient.joint.nc"
    convert(src, out, ConvertSettings.build())
    text = out.read_text().split("\n")[:-1]
    limits = {a.name: a.max_acc * a.scale for a in machine.axes}
    assert limits["E1"] == pytest.approx(2000.0)
    assert _first_over_acceleration(text, limits) == (None, None)
    assert verify(out, src, machine, accelerations=True).passed
    rows = _motion_rows(text)
    # the block where A5 moves fastest (deg per block time), not next to a block end
    speed = {i: abs(_values(text[i])["A5"] - _values(text[i - 1])["A5"]) / _dt(text[i]) for i in rows[5:-5]}
    k = max(speed, key=speed.get)
    dt = _dt(text[k])
    n, body, _ = _parts(text[k])
    text[k] = f"{n}{body} F{60.0 / (0.5 * dt):.4f}"
    n, body, _ = _parts(text[k + 1])
    text[k + 1] = f"{n}{body} F{60.0 / (_dt(text[k + 1]) + 0.5 * dt):.4f}"
    bad = _write(tmp_path, "tampered.nc", text)
    first, axis = _first_over_acceleration(text, limits)
    assert first == k + 1  # A5 doubles its speed over the halved block: at least 20 deg/s in 3 ms
    r = verify(bad, src, machine, accelerations=True)
    assert r.acceleration is not None
    assert r.acceleration.first_line == first and r.acceleration.first_text.startswith(f"{axis} at ")
    assert r.speed.ok and r.progress.ok and r.block_timing.ok and r.path_ok and not r.passed
    # in the verdict by default; --no-accelerations reports them beside it
    r = verify(bad, src, machine)
    assert not r.passed and r.acceleration.first_line == first
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src)])
    assert res.exit_code == 1 and f"first line {first}: {axis} at" in res.output
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(src), "--no-accelerations"])
    assert res.exit_code == 0 and "not in the verdict (--no-accelerations): acceleration FAIL" in res.output


# A full circle (start = end), entered and left along its tangent: a line to X100 Y0, G3 about
# (100, 40) back to X100 Y0, a line on to X200 (F6000 mm/min: 0.4 mm per 4 ms block).
CIRCLE = ("G90 G21 G94 G17\nN10 G0 X0 Y0 Z50 A90 B0 C180\nN20 G1 X100 F6000\nN30 G3 X100 Y0 I0 J40\n"
          "N40 G1 X200\nM30\n")


@pytest.fixture(scope="module")
def circle(tmp_path_factory, machine):
    from redundpost.jobs.convert import ConvertSettings, convert
    d = tmp_path_factory.mktemp("circle")
    src = d / "circle.nc"
    src.write_text(CIRCLE)
    out = d / "circle.joint.nc"
    convert(src, out, ConvertSettings.build())
    lines = out.read_text().split("\n")[:-1]
    rows = _motion_rows(lines)
    P = np.array([machine.fk(machine.from_output(np.array([_values(lines[i])[a.name] for a in machine.axes])))[0]
                  for i in rows]) * 1000.0
    # the two blocks at the circle's start = end point (X100 Y0 Z50): arriving, and gone round
    at = [rows[k] for k in np.flatnonzero(np.linalg.norm(P - [100.0, 0.0, 50.0], axis=1) < 1e-3)]
    assert len(at) == 2 and at[1] - at[0] > 500  # 251 mm of circle between them
    return src, lines, at


def test_a_full_circle_verifies(circle, machine, tmp_path):
    src, lines, _ = circle
    r = verify(_write(tmp_path, "circle.joint.nc", lines), src, machine)
    assert r.passed and r.progress.ok, r.line()


@pytest.mark.parametrize("where", [0, 1])
def test_blocks_reversed_across_the_circle_closure_still_fail_progress(circle, machine, tmp_path, where):
    """16 blocks reversed across the circle's start = end point still step back. The cursor
    reaches the circle's end only once the tool has gone round (not at its start), so each block
    of the run is measured on the segments up to the end it waits for; the step back by hand from
    the blocks' FK positions (centre C = (100, 40), radius 40, the circle's start S = (100, 0)):

    - on arrival (where 0): the run's blocks taken from the circle wait for the line's end (they
      lie at it); the closure block stands at S, and the next one, taken from the line, steps
      back by its distance to S along the line: |P[at - 1] - S|, at the run's 9th block.
    - gone round (where 1): the run's first block, taken from the line after the circle, comes
      while the circle's end is awaited: it is where the circle's start passes by, an arc of
      40 phi(x) from S (phi the angle at C from S), while the block before stands 40 phi(before)
      short of the end: 2 pi 40 - 40 phi(before) - 40 phi(first) back, at the run's first block."""
    src, lines, at = circle
    run = list(range(at[where] - 8, at[where] + 8))
    bad = _write(tmp_path, "rev.nc", _reverse(lines, run))
    r = verify(bad, src, machine)
    assert not r.passed and not r.progress.ok, r.line()
    back = float(re.match(r"moves ([0-9.]+) mm backwards", r.progress.first_text).group(1))

    def position(row: int) -> np.ndarray:
        v = _values(lines[row])
        return machine.fk(machine.from_output(np.array([v[a.name] for a in machine.axes])))[0] * 1000.0

    S, C = np.array([100.0, 0.0, 50.0]), np.array([100.0, 40.0, 50.0])

    def phi(x: np.ndarray) -> float:
        a, b = S - C, x - C
        return float(np.arccos(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))))

    if where == 0:
        assert r.progress.first_line == run[8] + 1
        assert back == pytest.approx(np.linalg.norm(position(at[0] - 1) - S), rel=0.01)
    else:
        assert r.progress.first_line == run[0] + 1
        by_hand = 2 * np.pi * 40 - 40 * phi(position(run[0] - 1)) - 40 * phi(position(run[-1]))
        assert back == pytest.approx(by_hand, abs=0.05)  # the message gives 4 digits
