"""A conversion's outputs commit together or not at all, and a failing output is the one named:
the program, its report, CSV and status table, onto a device that fails every write (/dev/full)
and onto a file system that fills up (a 64 KiB tmpfs where the test may mount one)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

LINE = Path(__file__).resolve().parents[2] / "samples" / "line.nc"


def _convert(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "redundpost.cli", "convert", str(LINE), "-q", *args],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full on this system")
@pytest.mark.parametrize("failing", ["--report", "--status", "--csv"])
def test_an_output_on_dev_full_writes_nothing_else_and_is_named(tmp_path: Path, failing: str) -> None:
    others = {"--report": tmp_path / "r.json", "--status": tmp_path / "s.csv", "--csv": tmp_path / "c.csv"}
    others[failing] = Path("/dev/full")
    args = [a for flag, path in others.items() for a in (flag, str(path))]
    r = _convert("-o", str(tmp_path / "out.nc"), *args)
    assert r.returncode == 2
    assert "redundpost: error: /dev/full: cannot write: No space left on device" in r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(os.listdir(tmp_path)) == []  # neither the program nor the other outputs, no temp file


def test_an_output_on_a_full_file_system_is_the_one_named(tmp_path: Path) -> None:
    small = tmp_path / "small"
    small.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(small)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {mounted.stderr.strip()}")
    try:
        out = tmp_path / "out.nc"
        # line.nc's CSV (every IPO sample, about 1 MB) does not fit into 64 KiB; the report does
        r = _convert("-o", str(out), "--report", str(small / "r.json"), "--csv", str(small / "c.csv"))
        assert r.returncode == 2
        assert f"{small / 'c.csv'}: cannot write: No space left on device" in r.stderr, r.stderr
        assert not out.exists() and os.listdir(small) == []
    finally:
        subprocess.run(["umount", str(small)], check=False)


def test_one_folder_named_two_ways_is_locked_once(tmp_path: Path) -> None:
    """``-o /abs/dir/x.nc --report x.json`` run from /abs/dir names one folder two ways ("/abs/dir"
    and "."): the commit locks each folder once, by its identity, instead of waiting forever on its
    own lock."""
    r = subprocess.run([sys.executable, "-m", "redundpost.cli", "convert", str(LINE), "-o", str(tmp_path / "x.nc"),
                        "--report", "x.json", "-q"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "x.nc").is_file() and (tmp_path / "x.json").is_file()
