"""The stages chained: G91 equivalence through parse -> interpret -> sample, and the plot option."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.errors import RedundpostError
from redundpost.machine.model import load_machine
from redundpost.pipeline import sample_file_all

ROOT = Path(__file__).resolve().parents[3]

INCREMENTAL = """G90 G21 G94
G0 X0 Y0 Z50 A90 B0 C180
G91
G1 X300 F4000
G1 Y40 Z-20
G1 X300 A5
G2 X100 Y0 I50 J0
G90
M30
"""
# The same path written absolutely, by hand: 0+300, 0+40 / 50-20, 300+300 / 90+5, 600+100.
ABSOLUTE = """G90 G21 G94
G0 X0 Y0 Z50 A90 B0 C180
G90
G1 X300 F4000
G1 Y40 Z30
G1 X600 A95
G2 X700 Y40 I50 J0
G90
M30
"""


def test_g91_program_gives_the_samples_of_its_absolute_equivalent(tmp_path: Path) -> None:
    m = load_machine()
    inc, ab = tmp_path / "inc.nc", tmp_path / "abs.nc"
    inc.write_text(INCREMENTAL)
    ab.write_text(ABSOLUTE)
    a, b = sample_file_all(inc, m), sample_file_all(ab, m)
    assert len(a.t) == len(b.t) > 1000
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.p, b.p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.R, b.R, rtol=0, atol=1e-12)
    assert np.array_equal(a.line, b.line) and np.array_equal(a.block_end, b.block_end)


def test_plot_writes_the_two_figures_or_says_what_is_missing(tmp_path: Path) -> None:
    src = ROOT / "samples" / "line.nc"
    plots = tmp_path / "plots"
    if importlib.util.find_spec("matplotlib") is None:
        with pytest.raises(RedundpostError, match=r"pip install 'redundpost\[plot\]'"):
            convert(src, tmp_path / "o.nc", ConvertSettings.build(plot=plots))
        assert not (tmp_path / "o.nc").exists()
    else:
        convert(src, tmp_path / "o.nc", ConvertSettings.build(plot=plots))
        names = sorted(p.name for p in plots.iterdir())
        assert names == ["line.lyapunov.png", "line.position_error.png"]
        assert all((plots / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


def test_tiny_cam_blocks_hold_the_programmed_feed(tmp_path: Path) -> None:
    # 20,000 collinear blocks of 0.001 mm at F3000 (50 mm/s), path acceleration 2000 mm/s^2
    # (kr500-rail): one trapezoid over 20 mm, T = L/F + F/a = 0.4 s + 0.025 s. Stopping from
    # 50 mm/s takes v^2 / 2a = 0.625 mm = 625 blocks, so the look-ahead must see past them.
    m = load_machine()
    src = tmp_path / "tiny.nc"
    moves = "\n".join(f"X{(i + 1) * 0.001:.3f}" for i in range(20000))
    src.write_text(f"G0 X0 Y0 Z50 A90 B0 C180\nG1 F3000\n{moves}\nM30\n")
    chunk = sample_file_all(src, m)
    assert chunk.t[-1] == pytest.approx(0.425, abs=1e-9)
    assert chunk.v.max() == pytest.approx(0.05, rel=1e-12)


def test_a_large_rs274_file_samples_as_through_the_per_line_path(tmp_path: Path) -> None:
    """A file over the compiled reader's threshold: the pipeline reads it as Moves runs, and its
    samples equal those of the per-line path (Lark + interpreter, one Segment per block)."""
    from redundpost.inputs.rs274.interpreter import interpret
    from redundpost.inputs.rs274.parser import parse_file
    from redundpost.inputs.rs274.reader import FAST_MIN_BYTES
    from redundpost.path.sampler import concat_chunks
    from redundpost.pipeline import sample

    lines = ["G21 G90 G94 F3000 (dense)", "G0 X1500 Y0 Z1200 A0 B90 C0"]
    lines += [f"G1 X{1500 + 0.5 * k:.1f} Y{(k % 40) * 0.25:.2f} C{(k % 20) * 0.05:.2f}" for k in range(4000)]
    path = tmp_path / "dense.nc"
    path.write_text("\n".join(lines) + "\nM30\n")
    assert path.stat().st_size >= FAST_MIN_BYTES
    m = load_machine("kr500-rail")
    fast = sample_file_all(path, m)
    slow = concat_chunks(list(sample(interpret(parse_file(path), str(path)), m, chunk_size=65536)))
    for key in ("t", "p", "R", "line", "v", "block_end", "omega"):
        assert np.array_equal(getattr(fast, key), getattr(slow, key)), key
    assert fast.events == slow.events and len(fast.events) == 2
