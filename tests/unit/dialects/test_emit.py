"""The compiled block writer: every byte equal to Python's formatting.

Two oracles, both independent of the compiled path: Python's own ``f"{x:.{d}f}"`` / ``feed_word``
/ ``str(int)`` for the formatter (random and adversarial values: exact ties of the binary value,
their neighbours one ulp away, -0.0, subnormals, values about 2^52, non-finite), and the writers as
they were before (tests/oracles/legacy_writers.py, row by row with ``str.format``) for every dialect, on
random chunked input and on every sample converted through the real pipeline.
"""

from __future__ import annotations

import io
from decimal import ROUND_HALF_EVEN, Decimal
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from oracles import legacy_writers
from redundpost import dialects
from redundpost.dialects import krl, lines
from redundpost.dialects.base import ProgramInfo, SiblingFiles
from redundpost.dialects.lines import Feed, Fixed, Int, LineFormat, feed_word
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine, resolve_machine_path
from redundpost.program import Event

SAMPLES = Path(__file__).resolve().parents[3] / "samples"
INFO = ProgramInfo(version="0.0", source="x.nc", machine="kr500-rail", ipo_s=0.004,
                   gains=(("K_x", 100.0),), mode="clik", orientation_error="rotvec", nullspace_gain=2.0,
                   density="every 1 IPO samples")
FIELDS = [Fixed(0, 0), Fixed(1, 1), Fixed(2, 4), Fixed(3, 5), Fixed(4, 9), Fixed(5, 12), Feed(6)]


def _python(fmt: LineFormat, values: np.ndarray, ints: np.ndarray) -> str:
    return "".join(fmt.python_line(v, i) for v, i in zip(values, ints))


def _check_fixed(xs, decimals: int) -> None:
    """Each x alone on a line, and all in one render call."""
    xs = np.asarray(xs, dtype=float)
    fmt = LineFormat([Fixed(0, decimals), "\n"])
    want = [f"{x:.{decimals}f}" for x in xs.tolist()]
    for compiled in (True, False):
        got = fmt.render(xs[:, None], compiled=compiled).split("\n")[:-1]
        bad = [(x, g, w) for x, g, w in zip(xs.tolist(), got, want) if g != w]
        assert not bad, (compiled, bad[:5])


def _ties(decimals: int, rng: np.random.Generator, n: int = 3000) -> np.ndarray:
    """(k + 1/2) / 10^d as doubles (just above or below the true half, or on it when it is
    dyadic), and the doubles one ulp either side: the values scaled-integer rounding gets wrong."""
    k = np.concatenate([np.arange(0, 200), rng.integers(0, 10 ** min(12, 15 - decimals), n)])
    mid = (k + 0.5) / 10.0 ** decimals
    both = np.concatenate([mid, np.nextafter(mid, np.inf), np.nextafter(mid, -np.inf)])
    return np.concatenate([both, -both])


@pytest.mark.parametrize("decimals", [0, 1, 2, 4, 5, 6, 9, 12])
def test_fixed_equals_python_on_ties_and_their_neighbours(decimals):
    rng = np.random.default_rng(decimals)
    xs = _ties(decimals, rng)
    _check_fixed(xs, decimals)
    # in binary 0.00005 and 0.00025 lie above their halves, 0.00015 below (decimal.Decimal(x)
    # shows the exact values); rint(x * 10^4) would write 0.0002 for 0.00015 and 0.0002 for 0.00025
    if decimals == 4:
        values = [0.00005, 0.00015, 0.00025]
        exact = [Decimal(x).quantize(Decimal("0.0001"), ROUND_HALF_EVEN) for x in values]
        assert [str(e) for e in exact] == ["0.0001", "0.0001", "0.0003"]
        assert LineFormat([Fixed(0, 4), " "]).render(np.array(values)[:, None], compiled=True) == "0.0001 0.0001 0.0003 "


def test_fixed_equals_python_on_special_values():
    tiny = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, -1e-20, -0.00001, -0.00004999]
    big = [2.0 ** 52, 2.0 ** 52 - 1, 2.0 ** 53 + 2, 4.5e15, 1e15 + 0.5, 1e16, 1e20, -1e22, 1.7976931348623157e308]
    odd = [math.inf, -math.inf, math.nan, 0.5, 1.5, 2.5, -2.5, 0.125, 0.375, 1e-5, 9.99995, 99999.99995]
    for d in (0, 4, 5, 12):
        _check_fixed(tiny + big + odd, d)
        scaled = [x / 10.0 ** d for x in big] + [x * 10.0 ** -d for x in (2.0 ** 51 + 0.5, 2.0 ** 52 - 0.5)]
        _check_fixed(scaled, d)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1, max_size=40),
       st.sampled_from([0, 1, 3, 4, 5, 7, 12]))
def test_fixed_equals_python_on_any_float(xs, decimals):
    _check_fixed(xs, decimals)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=1, max_size=40), st.sampled_from([4, 5]))
def test_fixed_equals_python_on_joint_sized_values(xs, decimals):
    _check_fixed(xs, decimals)


def _check_feed(fs) -> None:
    fs = np.asarray(fs, dtype=float)
    fmt = LineFormat([Feed(0), "\n"])
    want = [feed_word(f) for f in fs.tolist()]
    for compiled in (True, False):
        got = fmt.render(fs[:, None], compiled=compiled).split("\n")[:-1]
        bad = [(f, g, w) for f, g, w in zip(fs.tolist(), got, want) if g != w]
        assert not bad, (compiled, bad[:5])


def test_feed_equals_feed_word_at_powers_of_ten_and_block_times():
    powers = np.array([10.0 ** e for e in range(-8, 12)] + [1000.0])
    near = np.concatenate([powers, np.nextafter(powers, 0), np.nextafter(powers, np.inf),
                           powers * (1 + 1e-10), powers * (1 - 1e-10), powers * (1 + 3e-9)])
    dts = np.concatenate([np.arange(1, 5000) * 0.0005, np.geomspace(1e-4, 5000.0, 4000),
                          [0.004, 0.012, 0.024, 0.06, 0.06000000000000001, 1234.5]])
    _check_feed(np.concatenate([near, 60.0 / dts]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(min_value=1e-12, max_value=1e12), min_size=1, max_size=40))
def test_feed_equals_feed_word_on_any_positive_feed(fs):
    _check_feed(fs)


def test_feed_that_python_refuses_is_refused_alike():
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            feed_word(bad)
        for compiled in (True, False):
            with pytest.raises(ValueError):
                LineFormat([Feed(0)]).render(np.array([[bad]]), compiled=compiled)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(min_value=-2 ** 62, max_value=2 ** 62), min_size=1, max_size=30),
       st.sampled_from([0, 1, 6]))
def test_int_fields_equal_python(ns, decimals):
    fmt = LineFormat(["N", Int(0, decimals), ";"])
    ints = np.array(ns, dtype=np.int64)[:, None]
    scale = 10 ** decimals
    want = "".join(f"N{n};" if not decimals else f"N{n // scale}.{n % scale:0{decimals}d};" for n in ns)
    assert fmt.render(np.zeros((len(ns), 0)), ints, compiled=True) == want
    assert fmt.render(np.zeros((len(ns), 0)), ints, compiled=False) == want


def test_a_row_python_must_write_keeps_its_place_among_compiled_rows():
    fmt = LineFormat(["N", Int(0), " X"] + [Fixed(0, 4), " Y", Fixed(1, 5), " F", Feed(2), "\n"])
    rng = np.random.default_rng(3)
    values = rng.uniform(-2000, 2000, (50, 3))
    values[:, 2] = 60.0 / rng.uniform(0.001, 3.0, 50)
    values[[0, 7, 8, 49], 0] = [0.00005, math.nan, 1e300, -0.0]  # a tie, not finite, too large, -0
    values[20, 2] = 100.0  # a power of ten: feed_word decides the decimals
    ints = np.arange(50)[:, None] * 10
    assert fmt.render(values, ints, compiled=True) == _python(fmt, values, ints)
    assert fmt.render(values, ints, compiled=False) == _python(fmt, values, ints)


def test_groups_equal_each_group_rendered_alone():
    """render_groups: one call, one string per group, each equal to Python's lines of its rows
    (empty groups, a group holding a row Python must write, every row by str.format)."""
    fmt = LineFormat(["  P {", Fixed(0, 5), ",", Fixed(1, 4), "}\r\n  PART = ", Int(0, 6), "\r\n"])
    rng = np.random.default_rng(8)
    values = rng.uniform(-500, 500, (40, 2))
    ints = rng.integers(0, 10 ** 8, (40, 1))
    counts = [0, 3, 0, 1, 20, 16, 0]
    bounds = np.cumsum([0] + counts)
    want = [_python(fmt, values[a:b], ints[a:b]) for a, b in zip(bounds, bounds[1:])]
    for compiled in (True, False):
        assert fmt.render_groups(values, ints, counts, compiled=compiled) == want
    values[30, 0] = 0.000005  # a tie of the fifth decimal: that row by Python, in its group
    want = [_python(fmt, values[a:b], ints[a:b]) for a, b in zip(bounds, bounds[1:])]
    assert fmt.render_groups(values, ints, counts, compiled=True) == want
    assert fmt.render_groups(values[:0], ints[:0], [0, 0]) == ["", ""]
    with pytest.raises(ValueError):
        fmt.render_groups(values, ints, [39])


def test_shares_equal_the_per_element_rule():
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 7, 499, 500):
        for times in (rng.uniform(0.001, 0.1, n), np.full(n, 0.004), np.round(rng.uniform(0, 1, n), 2) + 0.01):
            assert krl.shares(times) == krl.shares_python(times.tolist())
    with pytest.raises(ZeroDivisionError):
        krl.shares([0.0, 0.0])


# --- every dialect's writer, byte for byte against the writer as it was -------------------------


@pytest.fixture(params=["compiled", "str.format"])
def mode(request, monkeypatch):
    """Writers with every line by the compiled kernel, or every line by ``str.format``."""
    monkeypatch.setattr(lines, "PYTHON_ROWS", 0 if request.param == "compiled" else 10 ** 12)
    return request.param


class _Memory(SiblingFiles):
    def __init__(self, target: Path) -> None:
        self.target = target
        self.files: dict[str, io.StringIO] = {}

    def open(self, name: str) -> io.StringIO:
        self.files[name] = io.StringIO()
        return self.files[name]


def _legacy(name: str, out, m, info, files):
    d = dialects.get(name)
    if name == "rs274-named":
        return legacy_writers.JointWriter(out, m, d.header_lines(m, info))
    if name == "linuxcnc":
        return legacy_writers.LinuxCncWriter(out, m, d.header_lines(m, info), d.mode_line(info), d.blend_line(info))
    return legacy_writers.KrlWriter(out, m, info, d.module_name(files.target), files.open, d.header_lines(m, info))


def _both(name: str, m, script, exact_stops: bool = False) -> tuple[tuple, tuple]:
    """Run ``script`` (a list of ("blocks", values, dts, stops) / ("events", list)) through the
    new and the legacy writer; each result: (main text, {sibling: text})."""
    results = []
    for make in (lambda o, f: dialects.get(name).writer(o, m, INFO, f), lambda o, f: _legacy(name, o, m, INFO, f)):
        out, files = io.StringIO(), _Memory(Path("PROG.src"))
        w = make(out, files)
        if exact_stops:
            w.exact_stops = True
        for step in script:
            if step[0] == "events":
                w.events(step[1])
            else:
                w.blocks(*step[1:])
        w.finish()
        results.append((out.getvalue(), {k: v.getvalue() for k, v in files.files.items()}))
    return results[0], results[1]


def _script(m, rng: np.random.Generator, n: int, chunk_sizes=(1, 7, 300, 4096)) -> list:
    lo = np.array([a.lower * a.scale for a in m.axes])
    hi = np.array([a.upper * a.scale for a in m.axes])
    q = lo + (hi - lo) * rng.random((n, len(m.axes)))
    if n > 40:
        q[5:9] = q[4]  # dwells (a block that does not move)
        q[10] = q[9] + 1e-7  # moves less than the written digits: written as the previous block, a dwell
        q[20:30, 0] = (np.arange(10) + 0.5) / 1e4  # ties of the rounding
        q[30, 1:] = -0.0
    dts = np.where(rng.random(n) < 0.5, 0.004, rng.uniform(0.0005, 3.0, n))
    stops = rng.random(n) < 0.05
    script, k, i = [], 0, 0
    while k < n:
        size = chunk_sizes[i % len(chunk_sizes)]
        script.append(("blocks", q[k:k + size], dts[k:k + size], stops[k:k + size]))
        script.append(("events", [Event("M", "M8", i), Event("comment", f"note {i} (x)", i)] if i % 3 == 0 else []))
        k += size
        i += 1
    script.insert(0, ("events", [Event("T", "T1", 1), Event("M", "M6", 1)]))
    script.insert(2, ("blocks", q[:0], dts[:0], stops[:0]))  # an empty chunk
    return script


@pytest.mark.parametrize("name", dialects.names())
def test_writer_bytes_equal_the_legacy_writer(name, mode):
    m = load_machine("kr500-rail")
    rng = np.random.default_rng(11)
    for n in (1, 2, 50, 9000):
        new, old = _both(name, m, _script(m, rng, n))
        assert new == old


def test_linuxcnc_exact_stops_bytes_equal_the_legacy_writer(mode):
    m = load_machine("kr500-rail")
    new, old = _both("linuxcnc", m, _script(m, np.random.default_rng(2), 2000), exact_stops=True)
    assert "G61" in new[0] and new == old


def test_krl_small_blocks_and_modules_equal_the_legacy_writer(tmp_path, mode):
    src = resolve_machine_path("kr500-rail").parent
    folder = tmp_path / "machine"
    shutil.copytree(src, folder, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    toml = folder / "kr500-rail.toml"
    toml.write_text(toml.read_text().replace(
        "[output.linuxcnc]", "[output.krl]\nmax_module_bytes = 20000\n\n[output.linuxcnc]"))  # blocks: up to 16 kB
    m = load_machine(toml)
    new, old = _both("krl", m, _script(m, np.random.default_rng(4), 3000))
    assert len(new[1]) > 5 and new == old


class _Tee:
    """A writer that hands every call to the dialect's writer and to the legacy one."""

    def __init__(self, new, old) -> None:
        self.new, self.old = new, old

    def __getattr__(self, name):
        return getattr(self.new, name)

    def events(self, events):
        self.old.events(events)
        self.new.events(events)

    def blocks(self, values, dts, stops=None):
        self.old.blocks(values, dts, stops)
        return self.new.blocks(values, dts, stops)

    def finish(self):
        self.old.finish()
        self.new.finish()


@pytest.mark.parametrize("name", dialects.names())
def test_every_sample_converts_to_the_legacy_writer_bytes(name, tmp_path, monkeypatch, mode):
    """Each sample through the real pipeline; the legacy writer receives the same calls."""
    m = load_machine("kr500-rail")
    cls = type(dialects.get(name))
    make = cls.writer
    legacy: list = []

    def writer(self, out, machine, info, files=None):
        files_old = _Memory(files.target if files is not None else Path("P.src"))
        text = io.StringIO()
        legacy.append((text, files_old))
        return _Tee(make(self, out, machine, info, files), _legacy(name, text, machine, info, files_old))

    monkeypatch.setattr(cls, "writer", writer)
    for src in sorted(SAMPLES.glob("*.nc")):
        out = tmp_path / f"{src.stem.replace('-', '_')}{dialects.get(name).suffix}"
        result = convert(src, out, ConvertSettings.build(m, dialect=name))
        # the ring's verdict fails on the rail accelerations no feed relieves (README, Known
        # limitations); its program is written all the same, and the bytes are what is compared
        # kukacnc-cell's krl spline leaves the path after its joint moves (README, interpolation model)
        assert result.ok or (src.stem == "ring-chamfer" and result.problems
                             and all("no slower feed relieves" in p for p in result.problems)) or (
            src.stem == "kukacnc-cell" and name == "krl"
            and all(p.startswith("emitted position deviation") for p in result.problems)), result.problems
        text, files_old = legacy[-1]
        raw = out.read_bytes().decode("utf-8")
        assert raw == text.getvalue(), src.name
        for sib, body in files_old.files.items():
            assert (tmp_path / sib).read_bytes().decode("utf-8") == body.getvalue(), (src.name, sib)


@pytest.mark.parametrize("decimals", [19, 25, 40])
def test_int_fields_with_more_decimals_than_digits_equal_python(decimals):
    """An integer with more decimals than digits is written with all of them (0.000...n): longer
    than 21 characters, so the line buffer's bound must count the decimals (it did not before)."""
    ns = [0, 1, 7, 2 ** 62, 10 ** 18, 123456789]
    fmt = LineFormat(["N", Int(0, decimals), ";"])
    ints = np.array(ns * 50, dtype=np.int64)[:, None]
    scale = 10 ** decimals
    want = "".join(f"N{n // scale}.{n % scale:0{decimals}d};" for n in ns * 50)
    assert fmt.render(np.zeros((len(ints), 0)), ints, compiled=True) == want
