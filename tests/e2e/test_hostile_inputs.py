"""Careless and hostile input that used to end in a traceback or a silent overwrite:
each is now one clean error (exit 2, the place named) or a distinct output."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main

REPO = Path(__file__).resolve().parents[2]
LINE = REPO / "samples" / "line.nc"
ARC = REPO / "samples" / "arc.nc"
H = "G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\n"


def _run(args: list[str]):
    res = CliRunner().invoke(main, args)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output
    return res


@pytest.mark.parametrize("text, where, what", [
    (H + "G1 X1" + "0" * 160 + " F100\nM30\n", ":3:4:", "out of range for X"),
    (H + "G1 A1" + "0" * 300 + " F100\nM30\n", ":3:4:", "out of range for A"),
    ("N" + "1" * 5000 + " G0 X0 Y0 Z50 A90 B0 C180\nM30\n", ":1:1:", "more than 15 digits"),
])
def test_numbers_beyond_meaning_are_refused_at_their_column(tmp_path, text, where, what):
    src = tmp_path / "p.nc"
    src.write_text(text)
    for args in (["check", str(src)], ["convert", str(src), "-o", str(tmp_path / "o.nc"), "-q"]):
        res = _run(args)
        assert res.exit_code == 2 and f"{src}{where} " in res.output and what in res.output, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.nc"]


def test_output_at_a_symlink_loop_is_a_clean_error(tmp_path):
    a, b = tmp_path / "a.nc", tmp_path / "b.nc"
    a.symlink_to(b)
    b.symlink_to(a)
    res = _run(["convert", str(LINE), "-o", str(a), "-q"])
    assert res.exit_code == 2 and "symlink loop" in res.output


@pytest.mark.parametrize("args, message", [
    (["--seed", "-1"], "Invalid value for '--seed'"),
    (["--write", "/proc/tuned.toml"], "cannot write into /proc"),
])
def test_tune_refuses_bad_seed_and_unwritable_target_before_tuning(args, message):
    res = _run(["tune", str(LINE), "--budget", "12", *args])
    assert res.exit_code == 2 and message in res.output and "J_sum" not in res.output


def test_every_beyond_range_is_a_usage_error(tmp_path):
    res = _run(["convert", str(LINE), "-o", str(tmp_path / "o.nc"), "--every", "99999999999999999999"])
    assert res.exit_code == 2 and "Invalid value for '--every'" in res.output


def test_batch_outputs_unique_for_part_nc_mpf_and_nc_nc(tmp_path):
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    for name, src in (("part.nc", LINE), ("part.mpf", ARC), ("part.nc.nc", REPO / "samples" / "g91.nc")):
        (indir / name).write_bytes(src.read_bytes())
    res = _run(["batch", str(indir), "-o", str(outdir), "-j", "1", "-q"])
    assert res.exit_code == 0, res.output
    reports = sorted(outdir.glob("*.report.json"))
    programs = sorted(p for p in outdir.iterdir() if not p.name.endswith(".report.json"))
    assert len(reports) == 3 and len(programs) == 3
    # each report belongs to its own input (the report's source) and sits beside a program made
    # from that input (the program's header names it)
    sources = sorted(json.loads(r.read_text())["source"] for r in reports)
    assert sources == ["part.mpf", "part.nc", "part.nc.nc"]
    headers = sorted(re.search(r"\(source: (.*)\)", p.read_text()).group(1) for p in programs)
    assert headers == sources


def test_batch_lists_what_it_cannot_take_and_escapes_newlines(tmp_path):
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    (indir / "ok.nc").write_bytes(LINE.read_bytes())
    (indir / "two\nlines.nc").write_bytes(LINE.read_bytes())
    os.mkfifo(indir / "fifo.nc")
    (indir / "broken.nc").symlink_to(indir / "nowhere.nc")
    res = _run(["batch", str(indir), "-o", str(outdir), "-j", "1"])
    assert res.exit_code == 1  # two entries were not converted
    table = res.output.splitlines()
    assert any(ln.startswith("fifo.nc ") and "SKIP" in ln and "not a regular file" in ln for ln in table)
    assert any(ln.startswith("broken.nc ") and "SKIP" in ln for ln in table)
    assert any(ln.startswith("two\\nlines.nc ") and " ok " in ln for ln in table)
    assert table[-1] == "4 files, 2 ok, 2 failed"


def test_concurrent_converts_onto_one_target_keep_program_and_report_paired(tmp_path):
    out, rep = tmp_path / "o.nc", tmp_path / "o.json"
    cmd = [sys.executable, "-m", "redundpost.cli", "convert"]
    for _ in range(2):
        procs = [subprocess.Popen([*cmd, str(src), "-o", str(out), "--report", str(rep), "-q"])
                 for src in (LINE, ARC, LINE, ARC)]
        assert [p.wait(300) for p in procs] == [0, 0, 0, 0]
        program_source = re.search(r"\(source: (.*)\)", out.read_text()).group(1)
        assert json.loads(rep.read_text())["source"] == program_source
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.json", "o.nc"]
