"""verify's axis jerk (measured and reported per axis, in the verdict with --jerk), its rest at the
end of the program (the last block's speed within one IPO cycle of the axes' accelerations) and
the accelerations in its verdict by default.

Expected values are computed here from the written file (axis words and F of each block, finite
differences over the block times 60 / F) with the limits written by hand from the machine TOML
(kr500-rail: E1 2000 mm/s^2, A1..A6 300 deg/s^2, max_jerk their tenfold per s, IPO 4 ms), not
from verify's code.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.quality.motion import AxisJerkCheck, StopCheck
from redundpost.quality.verify import verify

REPO = Path(__file__).resolve().parents[3]
GOLDEN = REPO / "tests" / "golden"
AXES = ["E1", "A1", "A2", "A3", "A4", "A5", "A6"]
MAX_ACC = np.array([2000.0] + [300.0] * 6)  # kr500-rail.toml, mm/s^2 and deg/s^2
MAX_JERK = np.array([20000.0] + [3000.0] * 6)  # kr500-rail.toml, mm/s^3 and deg/s^3
IPO_S = 0.004
HALF = np.array([0.5e-4] + [0.5e-5] * 6)  # half the last written digit: mm to 4, deg to 5 decimals
_BLOCK = re.compile(r"N\d+ G[01] (.*?)(?: F([0-9.]+))?$")


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


def _blocks(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The file's motion blocks: axis values (k, 7), block times 60 / F (s; nan for the G0 start
    block) and their 1-based file lines."""
    values, dt, lines = [], [], []
    for i, text in enumerate(path.read_text().split("\n"), start=1):
        m = _BLOCK.match(text)
        if not m:
            continue
        words = dict(re.findall(r"([A-Z][A-Z0-9]*)=(-?[0-9.]+)", m.group(1)))
        values.append([float(words[a]) for a in AXES])
        dt.append(60.0 / float(m.group(2)) if m.group(2) else np.nan)
        lines.append(i)
    return np.array(values), np.array(dt), np.array(lines)


def _jerk_ratio(values: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Per axis the largest |jerk| / MAX_JERK: speed per block, acceleration between consecutive
    blocks over the mean of their times, jerk between consecutive accelerations over the time
    between where they lie (the mean of their two spans)."""
    x, d = values, dt
    speeds = [(x[i] - x[i - 1]) / d[i] for i in range(1, len(x))]
    acc = [(speeds[i] - speeds[i - 1]) / (0.5 * (d[i] + d[i + 1])) for i in range(1, len(speeds))]
    span = [0.5 * (d[i] + d[i + 1]) for i in range(1, len(speeds))]
    jerk = [(acc[i] - acc[i - 1]) / (0.5 * (span[i] + span[i - 1])) for i in range(1, len(acc))]
    return np.abs(np.array(jerk)).max(axis=0) / MAX_JERK


def test_jerk_by_hand_streamed_and_with_the_written_rounding():
    # one axis, 10 ms blocks: speeds 0, 1, 3, 6 mm/s -> accelerations 100, 200, 300 mm/s^2 ->
    # jerks 10000, 10000 mm/s^3; limit 5000: both over (twice the limit), at the lines of the
    # third block of each
    values = np.array([[0.0], [0.0], [0.01], [0.04], [0.10]])
    dt = np.array([np.nan, 0.01, 0.01, 0.01, 0.01])
    check = AxisJerkCheck(["X"], ["mm"], np.array([100.0]), np.array([0.0]), np.array([5000.0]))
    check.feed(values[:2], dt[:2], np.zeros(2), np.arange(1, 3))  # in three chunks
    check.feed(values[2:4], dt[2:4], np.zeros(2), np.arange(3, 5))
    check.feed(values[4:], dt[4:], np.zeros(1), np.arange(5, 6))
    assert check.finding.count == 2 and check.finding.first_line == 4
    assert check.ratio[0] == pytest.approx(2.0) and check.finding.worst == pytest.approx(2.0)
    assert check.finding.first_text == "X at 10000 mm/s^3, limit 5000 mm/s^3"
    # written rounding h per value: the third difference (x3 - 3 x2 + 3 x1 - x0) / dt^3 of
    # values each off by at most h is off by at most 8 h / dt^3 = 8 * 0.5e-4 / 0.004^3 = 6250 mm/s^3;
    # a 4 ms program with jerk 5000 + 6000 passes against 5000, with 5000 + 6500 it fails
    for extra, fails in ((6000.0, False), (6500.0, True)):
        j = 5000.0 + extra
        t = np.arange(5) * 0.004
        x = j * t ** 3 / 6.0
        check = AxisJerkCheck(["X"], ["mm"], np.array([1e9]), np.array([0.5e-4]), np.array([5000.0]))
        check.feed(x[:, None], np.array([np.nan] + [0.004] * 4), np.zeros(5), np.arange(1, 6))
        assert (check.finding.count > 0) == fails, extra


def test_stop_by_hand_with_the_written_rounding():
    # limit 1000 mm/s^2 at a 4 ms IPO clock: at most 4 mm/s over the last block; 0.5e-4 mm rounding
    # of both ends adds 2 * 0.5e-4 / 0.004 = 0.025 mm/s. 0.0161 mm in 4 ms (4.025 mm/s) passes,
    # 0.0162 mm (4.05 mm/s) fails, at the last block's line
    for last, fails in ((0.0161, False), (0.0162, True)):
        check = StopCheck(["X"], ["mm"], np.array([100.0]), np.array([0.5e-4]), np.array([1000.0]), 0.004)
        check.feed(np.array([[0.0], [1.0]]), np.array([np.nan, 0.1]), np.zeros(2), np.array([1, 2]))
        check.feed(np.array([[1.0 + last]]), np.array([0.004]), np.zeros(1), np.array([3]))
        check.finish()
        assert (check.finding.count == 1) == fails, last
        if fails:
            assert check.finding.first_line == 3
            assert check.finding.first_text.startswith("the program ends with X moving at 4.05 mm/s")


def test_a_dwell_by_hand_must_be_arrived_at_at_rest():
    """A dwell is a 0.5 s block that holds the axis where the block before left it: the axis must
    arrive at rest, its speed over that block before within 1000 mm/s^2 x 4 ms = 4 mm/s plus the
    rounding's 0.025 mm/s. Arriving at 4.025 mm/s (0.0161 mm in 4 ms) passes, 4.05 mm/s fails at
    the dwell's line; so does a dwell split over two chunks; the program then goes on and ends at
    rest (no second failure), and a second standing block right after the first is no arrival."""
    for last, fails in ((0.0161, False), (0.0162, True)):
        for split in (False, True):
            check = StopCheck(["X"], ["mm"], np.array([100.0]), np.array([0.5e-4]), np.array([1000.0]), 0.004)
            x = np.array([0.0, 1.0, 1.0 + last, 1.0 + last, 1.0 + last, 1.0 + last])
            dt = np.array([np.nan, 0.1, 0.004, 0.5, 0.5, 0.004])
            rows = (slice(0, 3), slice(3, 6)) if split else (slice(0, 6),)
            for r in rows:
                check.feed(x[r, None], dt[r], np.zeros(len(x[r])), np.arange(1, 7)[r])
            check.finish()
            assert (check.finding.count == 1) == fails, (last, split)
            if fails:
                assert check.finding.first_line == 4
                assert check.finding.first_text.startswith(
                    "the program stands still over this block (a dwell) with X arriving at 4.05 mm/s")


def test_converted_samples_end_at_rest_and_report_their_jerk(machine):
    # every sample's written program: the last block's speed of every axis, by finite differences
    # of the file, within its acceleration over one IPO cycle; verify passes with accelerations in
    # the verdict (its default) and reports each axis' jerk utilisation as the file gives it
    for joint in sorted(GOLDEN.glob("*.joint.nc")):
        stem = joint.name[:-len(".joint.nc")]
        src = next((REPO / "samples").glob(f"{stem}.*"))
        values, dt, _ = _blocks(joint)
        last = np.abs(values[-1] - values[-2]) / dt[-1]
        assert (last <= MAX_ACC * IPO_S + 2 * HALF / dt[-1]).all(), (stem, last)
        r = verify(joint, src, machine)
        assert r.passed and r.stop.ok and r.acceleration is not None and r.acceleration.ok, r.line()
        expected = _jerk_ratio(values, dt)
        got = np.array([r.jerk_utilisation[a] for a in AXES])
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-9), stem
        assert "jerk of max_jerk (not in the verdict): E1 " in r.line()


def test_a_program_cut_off_mid_motion_fails_naming_the_axis_and_the_line(tmp_path):
    # the line sample's program ended after its 1800th block (the tool at speed) with its M30:
    # the axis moving fastest against its acceleration over one IPO cycle, at the last block's line
    text = (GOLDEN / "line.joint.nc").read_text().split("\n")[:-1]
    rows = [i for i, ln in enumerate(text) if _BLOCK.match(ln)]
    cut = rows[1800]
    bad = tmp_path / "cut.nc"
    bad.write_text("\n".join(text[:cut + 1] + [text[-1]]) + "\n")
    assert text[-1] == "M30"
    values, dt, lines = _blocks(bad)
    speed = np.abs(values[-1] - values[-2]) / dt[-1]
    ratio = speed / (MAX_ACC * IPO_S)
    assert ratio.max() > 1.5 and lines[-1] == cut + 1
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(REPO / "samples" / "line.nc")])
    assert res.exit_code == 1
    named = re.search(rf"stop FAIL: 1 blocks, first line {cut + 1}: the program ends with (\w+) moving at "
                      r"([0-9.]+) (mm|deg)/s over its last block", res.output)
    assert named, res.output
    axis = AXES.index(named.group(1))  # the axis furthest over (A1 and A6 turn alike on this line: either)
    assert ratio[axis] == pytest.approx(ratio.max(), rel=1e-9)
    assert float(named.group(2)) == pytest.approx(speed[axis], rel=1e-5)
    # with --no-accelerations it is a note beside the verdict (which the missing motion fails)
    res = CliRunner().invoke(main, ["verify", str(bad), "--against", str(REPO / "samples" / "line.nc"),
                                    "--no-accelerations"])
    assert res.exit_code == 1 and "note, not in the verdict (--no-accelerations): stop FAIL" in res.output


def test_jerk_is_in_the_verdict_only_with_the_option():
    # the line sample's trapezoid time law steps its acceleration within one IPO cycle: by the
    # file, some axis is above its max_jerk, which fails verify --jerk only
    joint, src = GOLDEN / "line.joint.nc", REPO / "samples" / "line.nc"
    values, dt, _ = _blocks(joint)
    assert _jerk_ratio(values, dt).max() > 1.5
    res = CliRunner().invoke(main, ["verify", str(joint), "--against", str(src)])
    assert res.exit_code == 0 and "note, not in the verdict (no --jerk): jerk FAIL" in res.output, res.output
    res = CliRunner().invoke(main, ["verify", str(joint), "--against", str(src), "--jerk"])
    assert res.exit_code == 1 and "jerk FAIL" in res.output and "(in the verdict)" in res.output, res.output
