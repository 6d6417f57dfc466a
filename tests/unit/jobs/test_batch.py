"""batch: a folder of programs, one broken among good ones."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main

ROOT = Path(__file__).resolve().parents[3]


def make_folder(tmp_path: Path) -> Path:
    indir = tmp_path / "in"
    (indir / "sub").mkdir(parents=True)
    shutil.copy(ROOT / "samples" / "line.nc", indir / "line.nc")
    shutil.copy(ROOT / "samples" / "arc.nc", indir / "arc.ngc")
    shutil.copy(ROOT / "samples" / "g91.nc", indir / "sub" / "g91.gcode")
    (indir / "sub" / "broken.nc").write_text("G0 X0 Y0 Z50 A90 B0 C180\nG1 X10 F1000\nG1 X[1+2]\n")
    (indir / "notes.txt").write_text("not a program\n")
    return indir


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_batch_converts_the_good_ones_and_reports_the_broken_one(tmp_path: Path) -> None:
    indir = make_folder(tmp_path)
    before = snapshot(indir)
    outdir = tmp_path / "out"
    result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(outdir), "-j", "2"])
    assert result.exit_code == 1, result.output
    files = snapshot(outdir)
    for rel in ("line.nc", "arc.ngc", "sub/g91.gcode"):
        assert rel in files and files[rel].startswith(b"(redundpost")
        report = rel.rsplit(".", 1)[0] + ".report.json"
        assert report in files
    assert not any(name.startswith("sub/broken") for name in files)  # no partial file
    assert not any(name.endswith(".tmp") for name in files)
    row = next(ln for ln in result.output.splitlines() if ln.startswith("sub/broken.nc"))
    assert "ERROR" in row and "broken.nc:3:5:" in row
    assert "4 files, 3 ok, 1 failed" in result.output
    assert snapshot(indir) == before  # never writes into INDIR


def test_batch_refuses_an_output_folder_inside_the_input(tmp_path: Path) -> None:
    indir = make_folder(tmp_path)
    result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(indir / "out")])
    assert result.exit_code == 2 and "inside the input folder" in result.output
    assert not (indir / "out").exists()


def test_batch_all_good_exits_0(tmp_path: Path) -> None:
    indir = tmp_path / "in"
    indir.mkdir()
    shutil.copy(ROOT / "samples" / "line.nc", indir / "a.nc")
    result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(tmp_path / "o"), "-j", "1"])
    assert result.exit_code == 0, result.output
    assert "1 file, 1 ok, 0 failed" in result.output


def test_twin_stems_get_their_own_reports_and_upper_case_suffixes_count(tmp_path: Path) -> None:
    indir = tmp_path / "in"
    indir.mkdir()
    for name in ("part.nc", "part.mpf", "OTHER.NC"):
        shutil.copy(ROOT / "samples" / "line.nc", indir / name)
    outdir = tmp_path / "out"
    result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(outdir), "-j", "1", "-q"])
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in outdir.iterdir())
    assert names == ["OTHER.NC", "OTHER.report.json", "part.mpf", "part.mpf.report.json", "part.nc",
                     "part.nc.report.json"]


def test_temp_files_a_killed_run_left_are_removed_and_nothing_else(tmp_path: Path) -> None:
    """A worker killed mid-write leaves ``.NAME.XXXXXXXX.tmp`` beside its target (files.temp_beside);
    the batch removes those of its own targets (and of the ``<stem>_...`` files a dialect writes
    beside a program) once its last task ended, and no other file: not one a live writer (another
    convert onto the same target) still holds."""
    from redundpost.files import temp_beside

    indir = tmp_path / "in"
    indir.mkdir()
    shutil.copy(ROOT / "samples" / "line.nc", indir / "a.nc")
    outdir = tmp_path / "out"
    outdir.mkdir()
    for target in (outdir / "a.nc", outdir / "a.report.json", outdir / "a_001.src"):  # a dialect's sibling
        fd, _ = temp_beside(target)
        os.write(fd, b"half a program")
        os.close(fd)
    keep = [outdir / ".a.nc.notes.tmp", outdir / ".b.nc.12345678.tmp", outdir / "a.nc.12345678.tmp",
            outdir / ".ab.nc.12345678.tmp"]
    for k in keep:
        k.write_text("not ours\n")
    live_fd, live = temp_beside(outdir / "a.report.json")  # a writer still at work (holds its lock)
    try:
        result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(outdir), "-j", "1", "-q"])
        assert result.exit_code == 0, result.output
        names = sorted(p.name for p in outdir.iterdir())
    finally:
        os.close(live_fd)
    assert names == sorted(["a.nc", "a.report.json", live.name] + [k.name for k in keep])


def test_batch_status_and_html_beside_each_report_as_convert_writes_them(tmp_path: Path) -> None:
    """``batch --status --html``: each program's status table and visual report beside its report
    on the report's base name (the twins ``part.nc`` / ``part.mpf`` on their whole names), each
    byte for byte the file ``convert --status --html`` writes for the same program."""
    pytest.importorskip("plotly", reason="--html needs plotly (redundpost[html])")
    indir = tmp_path / "in"
    indir.mkdir()
    shutil.copy(ROOT / "samples" / "arc.nc", indir / "arc.nc")
    for name in ("part.nc", "part.mpf"):
        shutil.copy(ROOT / "samples" / "line.nc", indir / name)
    outdir = tmp_path / "out"
    result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(outdir), "-j", "2", "-q", "--status", "--html"])
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in outdir.iterdir())
    assert names == ["arc.html", "arc.nc", "arc.report.json", "arc.status.csv",
                     "part.mpf", "part.mpf.html", "part.mpf.report.json", "part.mpf.status.csv",
                     "part.nc", "part.nc.html", "part.nc.report.json", "part.nc.status.csv"]
    alone = tmp_path / "alone"
    alone.mkdir()
    res = CliRunner().invoke(main, ["convert", str(indir / "arc.nc"), "-o", str(alone / "arc.nc"), "-q",
                                    "--report", str(alone / "r.json"), "--status", str(alone / "s.csv"),
                                    "--html", str(alone / "p.html")])
    assert res.exit_code == 0, res.output
    assert (outdir / "arc.status.csv").read_bytes() == (alone / "s.csv").read_bytes()
    assert (outdir / "arc.html").read_bytes() == (alone / "p.html").read_bytes()


def test_batch_html_without_plotly_is_refused_once_before_any_file(tmp_path: Path, monkeypatch) -> None:
    """``batch --html`` where plotly is missing: one usage error (exit 2), no output folder written."""
    import builtins

    real_import = builtins.__import__

    def no_plotly(name, *args, **kw):
        if name == "plotly" or name.startswith("plotly."):
            raise ImportError("No module named 'plotly'")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_plotly)
    indir = make_folder(tmp_path)
    result = CliRunner().invoke(main, ["batch", str(indir), "-o", str(tmp_path / "out"), "-j", "1", "--html"])
    assert result.exit_code == 2 and "--html needs plotly" in result.output, result.output
    assert not (tmp_path / "out").exists()


APT_LINE = "$$ a line along the rail\nUNITS/MM\nFEDRAT/3000,MMPM\nFROM/0,0,50,0,0,1\nGOTO/{x},0,50\nFINI\n"


def test_batch_takes_apt_and_cl_files(tmp_path: Path) -> None:
    """*.apt *.cls *.clsf *.cl are converted (detected as APT, or as --input-dialect says), not
    skipped; the joint program of part.apt is part.apt.nc beside part.nc's own."""
    indir, outdir = tmp_path / "cam", tmp_path / "joint"
    indir.mkdir()
    (indir / "part.nc").write_text("G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\nG1 X60 F3000\nM30\n")
    for i, name in enumerate(("part.apt", "op2.cls", "OP3.CLSF", "op4.cl")):
        (indir / name).write_text(APT_LINE.format(x=40 + 10 * i))
    run = CliRunner().invoke(main, ["batch", str(indir), "-o", str(outdir), "-q"])
    assert run.exit_code == 0, run.output
    made = sorted(p.name for p in outdir.iterdir() if not p.name.endswith(".json"))
    assert made == ["OP3.CLSF.nc", "op2.cls.nc", "op4.cl.nc", "part.apt.nc", "part.nc"]
    # each ran its own path: a line of L mm at 50 mm/s from rest to rest with kr500-rail's 2000
    # mm/s^2 takes L / 50 + 50 / 2000 s (40, 50, 60, 70 mm; part.nc 60)
    reports = {r["source"]: r for r in (json.loads(p.read_text()) for p in outdir.glob("*.report.json"))}
    assert sorted(reports) == ["OP3.CLSF", "op2.cls", "op4.cl", "part.apt", "part.nc"]
    for name, travel in (("part.apt", 40), ("op2.cls", 50), ("OP3.CLSF", 60), ("op4.cl", 70), ("part.nc", 60)):
        assert reports[name]["duration_s"] == pytest.approx(travel / 50 + 50 / 2000, abs=0.005)
    forced = CliRunner().invoke(main, ["batch", str(indir), "-o", str(tmp_path / "j2"), "-q",
                                       "--input-dialect", "apt"])
    assert forced.exit_code == 1  # part.nc is not APT: that file fails, located, the others convert
    assert "part.nc:1:" in forced.output
