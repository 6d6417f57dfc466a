"""Reading a program file: what the scans found is kept per content, and a conversion reads the
source once per pass."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from redundpost.inputs import detect, source, tool_vector


@pytest.fixture(autouse=True)
def _fresh() -> None:
    source.discard_buffers()
    yield
    source.discard_buffers()


def _count_opens(monkeypatch: pytest.MonkeyPatch, name: str) -> list[str]:
    opened: list[str] = []
    real = source.open_source

    def counting(path):
        if os.fspath(path).endswith(name):
            opened.append(os.fspath(path))
        return real(path)

    monkeypatch.setattr(source, "open_source", counting)
    for module in ("redundpost.inputs", "redundpost.inputs.rs274.toolvector", "redundpost.inputs.rs274.parser"):
        mod = __import__(module, fromlist=["_"])
        if hasattr(mod, "open_source"):
            monkeypatch.setattr(mod, "open_source", counting)
    return opened


def test_the_dialect_and_the_tool_vector_scan_read_the_file_once(tmp_path: Path, monkeypatch) -> None:
    prog = tmp_path / "p.nc"
    prog.write_text("G1 X1 Y2 Z3 F100\nG1 X2 A3=0 B3=0 C3=1\n")
    opened = _count_opens(monkeypatch, "p.nc")
    assert detect(prog) == "rs274" and tool_vector(prog) is True
    first = len(opened)  # a look at the head, the scan's byte search and its line scan
    assert 1 <= first <= 3
    for _ in range(3):
        assert detect(prog) == "rs274" and tool_vector(prog) is True
    assert len(opened) == first


def test_an_edited_file_is_looked_at_again(tmp_path: Path) -> None:
    prog = tmp_path / "p.nc"
    prog.write_text("G1 X1 Y2 Z3 F100\n")
    assert detect(prog) == "rs274" and tool_vector(prog) is False
    prog.write_text("#CS ON [0, 0, 0, 0, 0, 0]\nG1 X1 Y2 Z3 F100 A3=0 B3=0 C3=1\n")
    os.utime(prog, ns=(1, 1))  # another mtime even on a coarse clock
    assert detect(prog) == "kukacnc"
    prog.write_text("G1 X1 Y2 Z3 F100 A3=0 B3=0 C3=1\n")
    assert detect(prog) == "rs274" and tool_vector(prog) is True


def test_a_conversion_opens_its_source_once_per_pass(tmp_path: Path, monkeypatch) -> None:
    """The rail plan's pass and the run's; detection and the tool-vector scan once each (the
    trapezoid law's conversion: the optimal law's verifies what it wrote, reading the source again)."""
    from click.testing import CliRunner

    from redundpost.cli import main

    prog = tmp_path / "two.nc"
    prog.write_text("G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\nG1 X500 F6000\nG1 Y100\nM30\n")
    opened = _count_opens(monkeypatch, "two.nc")
    r = CliRunner().invoke(main, ["convert", str(prog), "-o", str(tmp_path / "out.nc"), "-q", "--time-law",
                                  "trapezoid"])
    assert r.exit_code == 0, r.output
    assert len(opened) <= 4, opened
