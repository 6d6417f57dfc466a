"""A hypothesis fuzz of the whole CLI: random bytes, random words and random numbers
inside valid programs, through ``check`` and ``convert``. Whatever the input: exit code 0, 1 or 2,
never a traceback, and a failed run (exit 2) leaves no file behind. Bounded: a few dozen examples,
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
