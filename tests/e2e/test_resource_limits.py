"""Resources bounded by the work, not by the input's shape: one enormous line, machine
files that never end or block, programs planned for hours. Each is one clean error (exit 2, the
place named), found without reading or tokenising more than the documented limit."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.inputs.rs274.parser import MAX_LINE_BYTES, read_lines
from redundpost.machine.model import MAX_URDF_BYTES

REPO = Path(__file__).resolve().parents[2]
BUILTIN = REPO / "redundpost" / "machine" / "builtin"
WING = REPO / "samples" / "wing-edge.nc"
H = "G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\n"


def _peak_rss_mb(args: list[str], timeout: float = 120) -> tuple[int, str, float]:
    """Run the CLI in a fresh interpreter; exit code, stderr and its peak RSS (MB, from
    resource.getrusage of that process)."""
    script = textwrap.dedent(f"""
        import resource, sys
        from redundpost.cli import main
        try:
            main({args!r}, standalone_mode=True)
        except SystemExit as e:
            code = e.code or 0
        else:
            code = 0
        print("RSS", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)
        sys.exit(code)
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout)
    rss = [ln for ln in res.stderr.splitlines() if ln.startswith("RSS ")]
    assert rss, res.stderr
    return res.returncode, res.stderr, int(rss[-1].split()[1]) / 1024.0


def test_a_20_mb_line_is_refused_with_its_line_in_flat_memory(tmp_path):
    # `G1 X1 X1 ...` on one line: before the limit the parser tokenised all of it (a 15 MB line:
    # 31 s and 1.8 GB peak); now the reader stops after MAX_LINE_BYTES of it
    src = tmp_path / "long.nc"
    with open(src, "w") as fh:
        fh.write(H + "G1 " + "X1 " * 7_000_000 + "\nM30\n")
    base_code, _, base_rss = _peak_rss_mb(["check", str(WING)])
    assert base_code == 0
    code, err, rss = _peak_rss_mb(["check", str(src)])
    assert code == 2 and "Traceback" not in err
    assert f"{src}:3:{MAX_LINE_BYTES + 1}: line longer than" in err
    assert rss < base_rss + 50, (rss, base_rss)  # a few MB for the 1 MiB piece, not 20 MB x tokens
    small = tmp_path / "small.nc"
    small.write_text(H + "G1 X1 F3000\nM30\n")
    base_code, _, base_rss = _peak_rss_mb(["convert", str(small), "-o", str(tmp_path / "small.joint.nc"), "-q"])
    assert base_code == 0
    out = tmp_path / "out.nc"
    code, err, rss = _peak_rss_mb(["convert", str(src), "-o", str(out), "-q"])
    assert code == 2 and "line longer than" in err and rss < base_rss + 50, (rss, base_rss)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.nc", "small.joint.nc", "small.nc"]


def test_a_long_line_in_a_joint_program_is_refused_by_verify(tmp_path):
    src = tmp_path / "a.nc"
    src.write_text(H + "G1 X10 F3000\nM30\n")
    joint = tmp_path / "a.joint.nc"
    joint.write_text("(redundpost joint program)\n(" + "x" * (2 * MAX_LINE_BYTES) + ")\nG90 G93\nM30\n")
    res = CliRunner().invoke(main, ["verify", str(joint), "--against", str(src)])
    assert res.exit_code == 2 and f"{joint}:2:" in res.output and "line longer than" in res.output


def test_a_line_of_exactly_the_limit_is_read(tmp_path):
    f = tmp_path / "edge.nc"
    body = "(" + "c" * (MAX_LINE_BYTES - 3) + ")\n"  # the limit counts the line end
    assert len(body.encode()) == MAX_LINE_BYTES
    f.write_text(body + "M30\n")
    lines = list(read_lines(f))
    assert len(lines) == 2 and len(lines[0]) == MAX_LINE_BYTES
    f.write_text("(" + "c" * (MAX_LINE_BYTES - 2) + ")\n")
    with pytest.raises(Exception, match="line longer than"):
        list(read_lines(f))


def _machine_with_urdf(tmp_path: Path, urdf: str, name: str = "m.toml") -> Path:
    text = (BUILTIN / "kr500-rail.toml").read_text()
    toml = tmp_path / name
    toml.write_text(text.replace('urdf = "kr500-rail.urdf"', f'urdf = "{urdf}"'))
    return toml


def test_non_regular_and_oversized_urdfs_are_refused_without_reading(tmp_path):
    fifo = tmp_path / "fifo.urdf"
    os.mkfifo(fifo)
    big = tmp_path / "big.urdf"
    with open(big, "wb") as fh:  # sparse: costs no disk
        fh.truncate(MAX_URDF_BYTES + 1)
    cases = {"zero": "/dev/zero", "urandom": "/dev/urandom", "fifo": str(fifo), "big": str(big),
             "folder": str(tmp_path)}
    tomls = {k: _machine_with_urdf(tmp_path, v, f"{k}.toml") for k, v in cases.items()}
    fifo_toml = tmp_path / "fifo.toml.d"
    os.mkfifo(fifo_toml)
    # in a subprocess with a timeout: before the fix /dev/zero and /dev/urandom were read until
    # the OOM killer came and the FIFO blocked forever
    script = textwrap.dedent(f"""
        from redundpost.errors import MachineError
        from redundpost.machine.model import load_machine
        for spec in {[str(t) for t in tomls.values()] + [str(fifo_toml)]!r}:
            try:
                load_machine(spec)
            except MachineError as err:
                print("ERR", err)
            else:
                print("LOADED", spec)
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out = res.stdout.splitlines()
    assert len(out) == 6 and all(ln.startswith("ERR") for ln in out), out
    assert sum("is not a regular file" in ln for ln in out) == 5
    assert f"is {MAX_URDF_BYTES + 1:,} bytes, more than the limit of {MAX_URDF_BYTES:,}" in out[3]


@pytest.mark.parametrize("content, message", [
    (b"# caf\xe9 (a cp1252 comment)\n", "is not UTF-8 text (byte 0xe9 on line 1"),
    (b"x = " + b"[" * 50000 + b"]" * 50000 + b"\n", "nested too deeply"),
])
def test_bad_machine_toml_text_is_one_clean_error(tmp_path, content, message):
    toml = tmp_path / "bad.toml"
    toml.write_bytes(content + (BUILTIN / "kr500-rail.toml").read_bytes())
    (tmp_path / "kr500-rail.urdf").write_bytes((BUILTIN / "kr500-rail.urdf").read_bytes())
    res = CliRunner().invoke(main, ["machine", "show", str(toml)])
    assert res.exit_code == 2 and message in res.output, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


def test_check_prints_the_planned_duration_by_hand(tmp_path):
    # 100 mm at F6000 (100 mm/s) with the 2000 mm/s^2 path acceleration: 0.05 s up and down over
    # 2.5 mm each, 95 mm at 100 mm/s: 1.05 s; IPO samples: t = 0, 0.004 .. 1.048 (262), and the end
    src = tmp_path / "hand.nc"
    src.write_text(H + "G1 X100 F6000\nM30\n")
    res = CliRunner().invoke(main, ["check", str(src)])
    assert res.exit_code == 0, res.output
    assert "programmed time 1.05 s (at the programmed feeds, before convert holds any back for the axes; " \
           "264 IPO samples at 0.004 s; longest block line 3, 1.05 s)" in res.output


def test_a_feed_typo_planned_for_1000_hours_is_refused_at_its_block(tmp_path):
    src = tmp_path / "typo.nc"
    src.write_text(H + "G1 X6000 F0.1\nM30\n")  # F100 meant: 6000 mm at 0.1 mm/min = 3.6e6 s
    res = CliRunner().invoke(main, ["check", str(src)])
    assert res.exit_code == 0 and "programmed time 3.6e+06 s (1000 h)" in res.output
    assert "convert refuses this program by default" in res.output
    out = tmp_path / "typo.joint.nc"
    res = CliRunner().invoke(main, ["convert", str(src), "-o", str(out), "--report", str(tmp_path / "r.json")])
    assert res.exit_code == 2
    assert f"{src}:3:1: the planned motion reaches 3.6e+06 s" in res.output and "--max-duration" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["typo.nc"]


def test_duration_and_block_limits_name_the_block_the_sampler_crosses_them_at(tmp_path):
    from redundpost.machine.model import load_machine
    from redundpost.pipeline import sample_file

    # the second method: the real sampler's samples; the first sample after 50 s and the 1001st
    # sample lie in the blocks the planner must name
    t_line, n_line, n = None, None, 0
    for chunk in sample_file(WING, load_machine("kr500-rail")):
        for t, line in zip(chunk.t, chunk.line):
            n += 1
            if t_line is None and t > 50.0:
                t_line = int(line)
            if n_line is None and n > 1000:
                n_line = int(line)
    for opts, line in ((["--max-duration", "50"], t_line), (["--max-blocks", "1000"], n_line)):
        res = CliRunner().invoke(main, ["convert", str(WING), "-o", str(tmp_path / "w.nc"), "-q", *opts])
        assert res.exit_code == 2 and f"{WING}:{line}:1:" in res.output, (opts, line, res.output)
    assert list(tmp_path.iterdir()) == []
    res = CliRunner().invoke(main, ["convert", str(WING), "-o", str(tmp_path / "w.nc"), "-q", "--max-blocks", "-5"])
    assert res.exit_code == 2 and "Invalid value for '--max-blocks'" in res.output


def test_check_and_convert_agree_on_an_empty_program(tmp_path):
    for text in ("", "G90 G21\nM30\n"):
        src = tmp_path / "empty.nc"
        src.write_text(text)
        chk = CliRunner().invoke(main, ["check", str(src)])
        conv = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "o.nc")])
        assert chk.exit_code == conv.exit_code == 0  # a program without motion converts to one
        assert "no motion" in chk.output and "no motion" in conv.output
