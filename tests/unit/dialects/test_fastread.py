"""The compiled reader of written joint programs (redundpost/dialects/fastread.py) against each
dialect's per-line reader: the same blocks (values bit for bit, times, lines, numbers), the same
pass-through words, and the same error (message, line, column) on altered programs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from redundpost import dialects
from redundpost.dialects import fastread
from redundpost.dialects.base import JointBlock, JointRun
from redundpost.errors import RedundpostError
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine

ROOT = Path(__file__).resolve().parents[3]
FAST = ("rs274-named", "linuxcnc")


def _flat(items):
    out = []
    for item in items:
        out.extend(item.blocks() if isinstance(item, JointRun) else [item])
    return out


def _outcome(read):
    """The items as comparable tuples, or the error text."""
    try:
        items = _flat(read())
    except RedundpostError as err:
        return ("error", type(err).__name__, str(err))
    out = []
    for it in items:
        if isinstance(it, JointBlock):
            out.append((it.line, it.number, it.kind, it.time_s, it.values.tobytes()))  # bytes: -0.0 too
        else:
            out.append(it)
    return out


def _both(d, path, m):
    return _outcome(lambda: d.read_runs(path, m)), _outcome(lambda: d.read_items(path, m))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """The wing (dense, every sample) and the arc sample, written in both dialects."""
    folder = tmp_path_factory.mktemp("fastread")
    out = {}
    for name in FAST:
        d = dialects.get(name)
        for stem, every in (("wing-edge", 1), ("arc", None), ("kukacnc-cell", 1)):
            target = folder / f"{stem}-{every}{d.suffix}"
            convert(ROOT / "samples" / f"{stem}.nc", target, ConvertSettings.build(dialect=name, every=every))
            out[name, stem, every] = target
    return out


@pytest.mark.parametrize("name", FAST)
def test_written_programs_read_the_same(written, name: str, monkeypatch) -> None:
    m, d = load_machine(), dialects.get(name)
    scanned = [0]
    scan = fastread._scan

    def counting(*args):
        scan(*args)
        scanned[0] += int(args[8][1])  # io[1]: the rows the compiled scanner took

    monkeypatch.setattr(fastread, "_scan", counting)
    for (dialect, _, _), path in written.items():
        if dialect == name:
            scanned[0] = 0
            fast, slow = _both(d, path, m)
            assert fast == slow and len(slow) > 100
            blocks = sum(1 for b in slow if isinstance(b, tuple))
            assert scanned[0] >= blocks - 1  # every motion line but the first G0 (rs274-named: all) compiled


def _mutations(line: str) -> list[str]:
    """Variants of one motion line: each one a form the emitter does not write (some valid, some not)."""
    v = [line.replace(" ", "  ", 1), line.replace(" ", "\t", 1), line.lower(), line + " ", " " + line,
         line + " (note)", line.replace("G1", "G01"), line.replace("G1", "G0"), line.replace("G0", "G1"),
         line.rsplit(" F", 1)[0], line.replace("F", "F-"), line.replace("F", "F0"), line + " F100.0",
         line.replace(".", "", 1), line.replace(".", "0000000000000000.", 1), line.replace("0 ", "0e0 ", 1),
         line.replace("=", "= ", 1), line.replace("=", " =", 1), line.replace("=", "=+", 1), line.replace("=", "=.", 1),
         line.replace("=", "=-", 1), line.replace("-", "+", 1), line.replace("A1", "A7", 1),
         line.replace("A2", "A1", 1), " ".join(line.split(" ")[:4]),
         line.replace("X", "x", 1), line.replace(" A", " ", 1), line.replace("N", "N0", 1), line.replace("N", "", 1),
         line.replace("5", "\u00e9", 1), line.replace("1", "1" * 30, 1), "", "M30", "G90 G93", line + "\r"]
    parts = line.split(" ")
    if len(parts) > 4:
        parts[2], parts[3] = parts[3], parts[2]
        v.append(" ".join(parts))
    return v


@pytest.mark.parametrize("name", FAST)
def test_altered_lines_read_as_the_per_line_reader_reads_them(written, tmp_path: Path, name: str) -> None:
    m, d = load_machine(), dialects.get(name)
    lines = written[name, "arc", None].read_bytes().split(b"\n")
    motion = [i for i, t in enumerate(lines) if t.startswith((b"N", b"G1", b"G0")) and b"F" in t]
    rng = np.random.default_rng(5)
    checked = 0
    head, tail = lines[:motion[0] + 1], lines[motion[-1] + 1:]  # the header and first block; the end
    for k in rng.choice(motion[4:-4], 6, replace=False):
        # the altered line among three written neighbours each side: what either reader sees of a
        # line's context (the modal state, the N order), without re-reading the whole program
        near = lines[k - 3:k], lines[k + 1:k + 4]
        for variant in _mutations(lines[k].decode()):
            altered = head + near[0] + [variant.encode()] + near[1] + tail
            path = tmp_path / f"x{d.suffix}"
            path.write_bytes(b"\n".join(altered))
            fast, slow = _both(d, path, m)
            assert fast == slow, (variant, fast if fast[0] == "error" else "", slow if slow[0] == "error" else "")
            checked += 1
    assert checked > 100


@pytest.mark.parametrize("name", FAST)
def test_file_level_variants(written, tmp_path: Path, name: str) -> None:
    """Line ends, the last line's end, a byte order mark, bad UTF-8, N order, text after the end."""
    m, d = load_machine(), dialects.get(name)
    data = written[name, "arc", None].read_bytes()
    lines = data.split(b"\n")
    k = next(i for i, t in enumerate(lines) if t.startswith((b"N", b"G1")) and b"F" in t) + 5
    variants = [data.replace(b"\n", b"\r\n"), data.rstrip(b"\n"), b"\xef\xbb\xbf" + data,
                b"\n".join(lines[:k] + [lines[k] + b"\xff"] + lines[k + 1:]),
                b"\n".join(lines[:k] + [lines[k - 2]] + lines[k + 1:]),  # an earlier N again
                b"\n".join(lines[:k] + [b""] + lines[k:]), data + b"N5 G1\n", data.replace(b"M30\n", b""),
                b"\n".join(lines[:k] + [lines[k] + b" " * (1 << 20)] + lines[k + 1:])]
    for i, variant in enumerate(variants):
        path = tmp_path / f"v{i}{d.suffix}"
        path.write_bytes(variant)
        fast, slow = _both(d, path, m)
        assert fast == slow, (i, fast if fast[0] == "error" else "", slow if slow[0] == "error" else "")


def test_values_equal_python_float_of_the_text(tmp_path: Path) -> None:
    """The scanner's decimal conversion against float() on random decimals of every written width."""
    m, d = load_machine(), dialects.get("rs274-named")
    rng = np.random.default_rng(11)
    names = [a.name for a in m.axes]
    rows, want = [], []
    for n in range(2000):
        digits = [int(rng.integers(0, 9)) for _ in range(len(names))]
        texts = [f"{rng.uniform(-1, 1) * 10.0 ** rng.integers(-3, 8):.{min(d_, 14)}f}" for d_ in digits]
        rows.append(f"N{10 * (n + 1)} G1 " + " ".join(f"{a}={t}" for a, t in zip(names, texts)) + " F12.3456")
        want.append([float(t) for t in texts])
    path = tmp_path / "r.nc"
    path.write_text("(redundpost test)\nG90 G93\n" + "\n".join(rows) + "\nM30\n")
    got = np.concatenate([r.values for r in d.read_runs(path, m) if isinstance(r, JointRun)])
    assert got.tobytes() == np.array(want).tobytes()
    assert math.isclose(60.0 / 12.3456, next(b for b in d.read_runs(path, m) if isinstance(b, JointRun)).time_s[0],
                        rel_tol=0, abs_tol=0)


def test_krl_targets_in_the_written_form_read_as_the_general_parse(tmp_path: Path, monkeypatch) -> None:
    """krl: the one-regex parse of a target as the writer writes it gives the general parse's values."""
    import re

    from redundpost.dialects import krl

    m, d = load_machine(), dialects.get("krl")
    target = tmp_path / "WING.src"
    convert(ROOT / "samples" / "wing-edge.nc", target, ConvertSettings.build(dialect="krl", every=1))
    fast = _outcome(lambda: d.read_items(target, m))
    init = krl._State.__init__

    def general_only(self, comps):
        init(self, comps)
        self.fast = re.compile(r"(?!)")  # matches nothing: every target through the general parse

    monkeypatch.setattr(krl._State, "__init__", general_only)
    assert _outcome(lambda: d.read_items(target, m)) == fast and len(fast) > 1000
