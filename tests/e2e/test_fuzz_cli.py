"""A hypothesis fuzz of the whole CLI: random bytes, random words and random numbers
inside valid programs, through ``check``, ``convert``, ``verify`` (tampered joint programs and
sources), ``batch``, ``tune`` and ``machine export`` (tampered machine files). Whatever the input:
exit code 0, 1 or 2, never a traceback, the inputs untouched, and a failed run (exit 2) leaves no
file behind. Bounded: a few dozen examples,
``--max-duration 30`` so a random slow feed is refused instead of sampled for hours."""

from __future__ import annotations

import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from redundpost.cli import main

H = "G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\n"
LETTERS = "GMFSTXYZABCIJKRPHQNOUVWDE#%/();=[]*"

numbers = st.one_of(
    st.integers(-10**6, 10**6).map(str),
    st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False).map(lambda x: f"{x:.6f}"),
    st.sampled_from(["0", "-0", ".5", "-.", "1e3", "1" + "0" * 40, "9" * 25, "0.000001", "", "+", "--1"]),
)
words = st.builds(lambda letter, num: letter + num, st.sampled_from(list(LETTERS)), numbers)
lines = st.lists(words, min_size=0, max_size=6).map(" ".join)
raw = st.binary(min_size=0, max_size=60).map(lambda b: b.decode("latin-1"))


@st.composite
def programs(draw) -> bytes:
    """A valid program (two moves) with random lines, words or bytes spliced in."""
    body = [f"G1 X{draw(numbers)} F{draw(st.sampled_from(['3000', '6000', draw(numbers)]))}",
            f"G1 Y{draw(numbers)} A{draw(numbers)}"]
    for _ in range(draw(st.integers(0, 3))):
        body.insert(draw(st.integers(0, len(body))), draw(st.one_of(lines, raw)))
    text = H + "\n".join(body) + "\nM30\n"
    if draw(st.booleans()):
        data = bytearray(text.encode("utf-8", "surrogateescape"))
        for _ in range(draw(st.integers(1, 3))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    return text.encode("utf-8", "surrogateescape")


@contextmanager
def _program(data: bytes, prefix: str):
    """A fresh folder holding ``p.nc`` with ``data``; yields the program's path, removes the folder."""
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        src = folder / "p.nc"
        src.write_bytes(data)
        yield src
    finally:
        shutil.rmtree(folder)


def _clean(res) -> None:
    assert res.exit_code in (0, 1, 2), (res.exit_code, res.output)
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output


FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                derandomize=True)


@FUZZ
@given(programs())
def test_check_never_crashes(data):
    with _program(data, "fuzz-check-") as src:
        _clean(CliRunner().invoke(main, ["check", str(src)]))


@settings(FUZZ, max_examples=25)
@given(programs())
def test_convert_never_crashes_and_leaves_nothing_on_failure(data):
    with _program(data, "fuzz-convert-") as src:
        folder = src.parent
        res = CliRunner().invoke(main, ["convert", str(src), "-o", str(folder / "o.nc"), "--report",
                                        str(folder / "o.json"), "-q", "--max-duration", "30"])
        _clean(res)
        left = sorted(p.name for p in folder.iterdir())
        if res.exit_code == 2:  # refused: nothing written
            assert left == ["p.nc"], (left, res.output)
        elif res.exit_code == 0:
            assert left == ["o.json", "o.nc", "p.nc"], (left, res.output)
        else:  # 1: a failed verdict writes both, a stopped solver neither; never one, never a temp file
            assert left in (["p.nc"], ["o.json", "o.nc", "p.nc"]), (left, res.output)
        assert src.read_bytes() == data  # the input is never touched


# --- verify, batch, tune, machine export -------------------------------------------------------

VALID = H + "G1 X20 F6000\nG1 Y10 A95\nM30\n"
BUILTIN = Path(__file__).resolve().parents[2] / "redundpost" / "machine" / "builtin"


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _no_temp_files(folder: Path) -> None:
    left = [p.name for p in folder.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".")]
    assert not left, left


_WRITTEN: dict[str, bytes] = {}


def _written() -> bytes:
    """A joint program convert wrote from VALID (made once per session)."""
    if "out" not in _WRITTEN:
        with _program(VALID.encode(), "fuzz-written-") as src:
            res = CliRunner().invoke(main, ["convert", str(src), "-o", str(src.parent / "o.nc"), "-q"])
            assert res.exit_code == 0, res.output
            _WRITTEN["out"] = (src.parent / "o.nc").read_bytes()
    return _WRITTEN["out"]


@st.composite
def mutated(draw, base: bytes) -> bytes:
    """``base`` with bytes overwritten, lines dropped, duplicated or swapped, or random lines spliced in."""
    lines_ = base.split(b"\n")
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["byte", "drop", "dup", "swap", "splice"]))
        i = draw(st.integers(0, len(lines_) - 1))
        if kind == "drop" and len(lines_) > 1:
            del lines_[i]
        elif kind == "dup":
            lines_.insert(i, lines_[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines_) - 1))
            lines_[i], lines_[j] = lines_[j], lines_[i]
        elif kind == "splice":
            lines_.insert(i, draw(st.one_of(lines, raw)).encode("utf-8", "surrogateescape"))
        else:
            line = bytearray(lines_[i] or b" ")
            line[draw(st.integers(0, len(line) - 1))] = draw(st.integers(0, 255))
            lines_[i] = bytes(line)
    return b"\n".join(lines_)


@settings(FUZZ, max_examples=30)
@given(st.data())
def test_verify_never_crashes_and_writes_no_partial_report(data):
    """A tampered joint program (or a tampered source) against the program it came from: exit 0, 1
    or 2, no traceback, both inputs untouched, a report only from a finished run (never after a
    refusal), no temporary file left."""
    out_bytes, src_bytes = _written(), VALID.encode()
    if data.draw(st.booleans()):
        out_bytes = data.draw(mutated(out_bytes))
    else:
        src_bytes = data.draw(programs())
    with _program(src_bytes, "fuzz-verify-") as src:
        folder = src.parent
        out = folder / "o.nc"
        out.write_bytes(out_bytes)
        before = _snapshot(folder)
        res = CliRunner().invoke(main, ["verify", str(out), "--against", str(src), "--report", str(folder / "r.json")])
        _clean(res)
        after = _snapshot(folder)
        assert {k: after[k] for k in before} == before  # the inputs never touched
        if res.exit_code == 2:
            assert set(after) == set(before), (sorted(after), res.output)
        _no_temp_files(folder)


@settings(FUZZ, max_examples=12)
@given(st.lists(programs(), min_size=1, max_size=3))
def test_batch_never_crashes_and_leaves_no_partial_outputs(datas):
    """A folder of fuzzed programs and one valid one: exit 0, 1 or 2, no traceback, the inputs
    untouched, no temporary file in the output folder, the valid program converted (its program
    and report written) whatever the others do, a refused file leaving no program of its own."""
    folder = Path(tempfile.mkdtemp(prefix="fuzz-batch-"))
    try:
        indir, outdir = folder / "in", folder / "out"
        indir.mkdir()
        (indir / "good.nc").write_text(VALID)
        for k, data in enumerate(datas):
            (indir / f"f{k}.nc").write_bytes(data)
        before = _snapshot(indir)
        res = CliRunner().invoke(main, ["batch", str(indir), "-o", str(outdir), "-j", "1", "-q",
                                        "--max-duration", "30"])
        _clean(res)
        assert _snapshot(indir) == before
        _no_temp_files(outdir if outdir.exists() else folder)
        if res.exit_code in (0, 1):
            names = sorted(p.name for p in outdir.iterdir())
            good = [n for n in names if n.startswith("good")]
            assert len(good) == 2, (names, res.output)  # its program and its report
    finally:
        shutil.rmtree(folder)


@settings(FUZZ, max_examples=8)
@given(programs())
def test_tune_never_crashes_and_writes_nothing_on_failure(data):
    """tune on a fuzzed program with the smallest budget and --write: exit 0, 1 or 2, no traceback,
    the input untouched, the TOML written only when the run finished (exit 0), no temp file."""
    with _program(data, "fuzz-tune-") as src:
        folder = src.parent
        res = CliRunner().invoke(main, ["tune", str(src), "--budget", "12", "--write", str(folder / "k.toml"), "-q"])
        _clean(res)
        assert src.read_bytes() == data
        names = sorted(p.name for p in folder.iterdir())
        assert names in (["p.nc"], ["k.toml", "p.nc"]), (names, res.output)
        if res.exit_code == 2:
            assert names == ["p.nc"], (names, res.output)
        _no_temp_files(folder)


@settings(FUZZ, max_examples=25)
@given(st.data())
def test_machine_export_never_crashes_and_writes_nothing_on_failure(data):
    """machine export linuxcnc with a fuzzed machine TOML (its URDF beside it, sometimes fuzzed too):
    exit 0 or 2, no traceback, the machine files untouched, the configuration folder written
    whole or not at all (never a part of it), no temporary file."""
    toml = (BUILTIN / "kr500-rail.toml").read_bytes()
    urdf = (BUILTIN / "kr500-rail.urdf").read_bytes()
    toml = data.draw(mutated(toml))
    if data.draw(st.integers(0, 4)) == 0:
        urdf = data.draw(mutated(urdf))
    folder = Path(tempfile.mkdtemp(prefix="fuzz-export-"))
    try:
        (folder / "kr500-rail.toml").write_bytes(toml)
        (folder / "kr500-rail.urdf").write_bytes(urdf)
        before = _snapshot(folder)
        target = folder / "cfg"
        res = CliRunner().invoke(main, ["machine", "export", "linuxcnc", str(target), "--machine",
                                        str(folder / "kr500-rail.toml")])
        _clean(res)
        assert res.exit_code in (0, 2), (res.exit_code, res.output)
        assert {k: v for k, v in _snapshot(folder).items() if not k.startswith("cfg")} == before
        if res.exit_code == 2:
            assert not target.exists() or not any(target.iterdir()), res.output
        else:
            assert any(target.iterdir())
        _no_temp_files(folder)
    finally:
        shutil.rmtree(folder)
