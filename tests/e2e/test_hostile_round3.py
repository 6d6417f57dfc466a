"""Careless and hostile input, round 3: degenerate time laws, clashing batch names, inputs that are
not regular files, lines without end, orphaned workers, and outputs that cannot be written. Each
is one clean error (the place named, no traceback) or a correct run."""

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
from variants import builtin_variant

REPO = Path(__file__).resolve().parents[2]
# one 1500 mm line along the rail after the start pose (line 3 is the move)
LINE_1500 = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 X3000 F6000\nM30\n"
# a 30 deg turn of the tool in place (line 3) after the start pose
TURN_30 = "G90 G94 G21\nG0 X1500 Y0 Z1000 A0 B90 C0\nG1 A30 F6000\nM30\n"


def _run(args: list[str]):
    res = CliRunner().invoke(main, args)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output
    return res


def _program(tmp_path: Path, text: str = LINE_1500, name: str = "p.nc") -> Path:
    src = tmp_path / name
    src.write_text(text)
    return src


# --- degenerate time laws ------------------------------------------------------------------------

@pytest.mark.parametrize("jerk", ["1e-300", "1e-100", "1e-60", "1e-40"])
def test_a_tiny_path_jerk_is_a_located_error_not_a_lost_line(tmp_path, jerk):
    src = _program(tmp_path)
    out = tmp_path / "o.nc"
    res = _run(["convert", str(src), "-o", str(out), "--path-jerk", jerk, "-q"])
    # the move on line 3 cannot be planned (or not within what can be sampled): exit 2 there
    assert res.exit_code == 2 and f"{src}:3:1: " in res.output, res.output
    assert not out.exists()


@pytest.mark.parametrize("edits, text", [
    ({"corner_angle_deg = 3.0": "corner_angle_deg = 3.0\njerk_mm_s3 = 1e-300\ns_curve = true"}, LINE_1500),
    ({"corner_angle_deg = 3.0": "corner_angle_deg = 3.0\njerk_mm_s3 = 1e-300\ns_curve = true"}, TURN_30),
    ({"acceleration_mm_s2 = 2000.0": "acceleration_mm_s2 = 1e-300"}, LINE_1500),
    ({"acceleration_mm_s2 = 2000.0": "acceleration_mm_s2 = 1e-300",
      "corner_angle_deg = 3.0": "corner_angle_deg = 3.0\ns_curve = true"}, LINE_1500),
    ({"orientation_acceleration_deg_s2 = 300.0": "orientation_acceleration_deg_s2 = 1e-300",
      "corner_angle_deg = 3.0": "corner_angle_deg = 3.0\ns_curve = true"}, TURN_30),
    ({"orientation_speed_deg_s = 30.0": "orientation_speed_deg_s = 1e-300"}, TURN_30),
])
def test_degenerate_time_law_limits_of_a_machine_are_located_errors(tmp_path, edits, text):
    machine = builtin_variant(tmp_path, edits)
    src = _program(tmp_path, text)
    out = tmp_path / "o.nc"
    for args in (["convert", str(src), "-o", str(out), "-q"], ["check", str(src)]):
        res = _run([*args, "--machine", str(machine)])
        assert res.exit_code == 2 and f"{src}:3:1: " in res.output, (args, res.output)
    assert not out.exists()


@pytest.mark.parametrize("edits, text", [
    ({"acceleration_mm_s2 = 2000.0": "acceleration_mm_s2 = 1e-300"}, LINE_1500),
    ({"orientation_speed_deg_s = 30.0": "orientation_speed_deg_s = 1e-300"}, TURN_30),
])
def test_degenerate_limits_under_the_optimal_law_are_located_errors_too(tmp_path, edits, text):
    # the optimal law's one solve samples the program (and its rail plan) under the same budget:
    # the block that cannot be sampled is refused at its line, not an array past numpy's size
    machine = builtin_variant(tmp_path, edits)
    src = _program(tmp_path, text)
    out = tmp_path / "o.nc"
    res = _run(["convert", str(src), "-o", str(out), "-q", "--machine", str(machine), "--time-law", "optimal"])
    assert res.exit_code == 2 and f"{src}:3:1: " in res.output, res.output
    assert not out.exists()


def test_a_zero_time_profile_names_the_block_and_the_limits(tmp_path):
    src = _program(tmp_path)
    res = _run(["convert", str(src), "-o", str(tmp_path / "o.nc"), "--path-jerk", "1e-300"])
    assert res.exit_code == 2
    # the block's length as programmed (1500 mm) and the jerk given, in the user's units
    assert "1500 mm" in res.output and "path jerk 1e-300 mm/s^3" in res.output, res.output


def test_verify_names_the_source_of_a_degenerate_time_law_in_the_header(tmp_path):
    # verify plans the source with the header's time law (the trapezoid law's S-curve, which verify
    # re-plans): a tampered jerk is refused at the source's line
    src = _program(tmp_path)
    out = tmp_path / "o.nc"
    assert _run(["convert", str(src), "-o", str(out), "--s-curve", "--time-law", "trapezoid", "-q"]).exit_code == 0
    text = out.read_text()
    assert "path jerk 20000 mm/s^3" in text
    out.write_text(text.replace("path jerk 20000 mm/s^3", "path jerk 1e-300 mm/s^3"))
    res = _run(["verify", str(out), "--against", str(src)])
    assert res.exit_code == 2 and f"{src}:3:1: the time law cannot move along this block" in res.output, res.output


def test_a_written_program_short_of_the_programmed_end_never_passes(tmp_path, monkeypatch):
    # the time law's own guard switched off: the 1500 mm line is sampled as no motion at all, and
    # the verdict alone must see that the written program ends where it started
    from redundpost.path import sampler

    monkeypatch.setattr(sampler, "_check_covered", lambda *args: None, raising=False)
    src = _program(tmp_path)
    out, report = tmp_path / "o.nc", tmp_path / "o.json"
    res = _run(["convert", str(src), "-o", str(out), "--report", str(report), "--path-jerk", "1e-300", "-q"])
    assert res.exit_code == 1, res.output
    verdict = json.loads(report.read_text())["verdict"]
    assert not verdict["ok"]
    missing = [p for p in verdict["problems"] if "programmed end" in p]
    assert missing and re.search(r"ends 1500(\.\d+)? mm", missing[0]), verdict["problems"]


# --- batch output names after the dialect's transformations --------------------------------------

@pytest.mark.parametrize("sources, shown", [
    # both become the KRL identifier wing_edge (and, as twins, wing_edge_nc)
    (["wing-edge.nc", "wing_edge.nc"], "wing_edge_nc.src"),
    # KRL module names are cut to 20 characters: both are a_very_long_program_
    (["a_very_long_program_name_one.nc", "a_very_long_program_name_two.nc"], "a_very_long_program_.src"),
])
def test_krl_batch_names_that_meet_after_the_dialect_fail_before_converting(tmp_path, sources, shown):
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    for name in sources:
        _program(indir, LINE_1500, name)
    res = _run(["batch", str(indir), "-o", str(outdir), "--dialect", "krl", "-j", "1"])
    assert res.exit_code == 2, res.output
    assert all(name in res.output for name in sources) and shown in res.output, res.output
    assert not outdir.exists() or not any(outdir.rglob("*")), "nothing may be converted"


def test_krl_batch_names_differ_as_the_controller_compares_them(tmp_path):
    from redundpost.jobs.batch import output_names

    indir, outdir = tmp_path / "in", tmp_path / "out"
    # Wing/wing differ only in case (KRL and the controller's file system ignore it); part_001.src
    # is the name of part.src's first motion module
    files = [indir / n for n in ("Wing.nc", "wing.ngc", "part.nc", "part_001.nc")]
    names = output_names(indir, outdir, files, "krl")
    programs = [names[f][0].name for f in files]
    keys = [p.casefold() for p in programs]
    assert len(set(keys)) == 4, programs
    stems = {k[:-len(".src")] for k in keys}
    assert not any(k[:-len(".src")].rsplit("_", 1)[0] in stems and re.fullmatch(r".+_\d{3}", k[:-len(".src")])
                   for k in keys), programs
    reports = [names[f][1] for f in files]
    assert len(set(reports)) == 4


# --- inputs that are not regular files: read once, parsed as a file with the same content ---------

def _cli(*args: str, stdin=None, input_bytes: bytes | None = None, timeout: float = 120,
         memory_bytes: int | None = None) -> subprocess.CompletedProcess:
    """``redundpost ARGS`` in a process of its own (a FIFO or /dev/stdin must be a real one)."""
    def limit() -> None:
        if memory_bytes is not None:
            import resource

            resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))

    return subprocess.run([sys.executable, "-m", "redundpost.cli", *args], stdin=stdin, input=input_bytes,
                          capture_output=True, timeout=timeout, preexec_fn=limit)


def _without_source(text: str) -> str:
    """A joint program without its ``(source: NAME)`` header line (the input's name)."""
    return "".join(line for line in text.splitlines(True) if not line.startswith("(source: "))


def test_a_program_on_a_pipe_converts_as_the_same_file_would(tmp_path):
    src = _program(tmp_path)
    ref, piped = tmp_path / "ref.nc", tmp_path / "piped.nc"
    assert _cli("convert", str(src), "-o", str(ref), "-q").returncode == 0
    res = _cli("convert", "/dev/stdin", "-o", str(piped), "--report", str(tmp_path / "r.json"),
               "--status", str(tmp_path / "s.csv"), "-q", input_bytes=LINE_1500.encode())
    assert res.returncode == 0, res.stderr.decode()
    assert _without_source(piped.read_text()) == _without_source(ref.read_text())
    assert "no motion" not in res.stderr.decode()


def test_a_named_fifo_is_read_once_and_never_hangs(tmp_path):
    import threading

    src = _program(tmp_path)
    ref = tmp_path / "ref.nc"
    assert _cli("convert", str(src), "-o", str(ref), "-q").returncode == 0
    fifo = tmp_path / "fifo.nc"
    os.mkfifo(fifo)
    opened = []

    def writer() -> None:  # one writer, once: a second open of the FIFO by the reader would block
        with open(fifo, "w") as fh:
            opened.append(1)
            fh.write(LINE_1500)

    for args in (["convert", str(fifo), "-o", str(tmp_path / "f.nc"), "--status", str(tmp_path / "f.csv"), "-q"],
                 ["check", str(fifo)], ["verify", str(ref), "--against", str(fifo)]):
        t = threading.Thread(target=writer, daemon=True)
        t.start()
        res = _cli(*args, timeout=120)
        t.join(10)
        assert res.returncode == 0, (args, res.stderr.decode())
        assert len(opened) == 1 and not t.is_alive()
        opened.clear()
    assert _without_source((tmp_path / "f.nc").read_text()) == _without_source(ref.read_text())


def test_a_tool_vector_program_on_a_pipe_is_scanned_from_the_same_copy(tmp_path):
    # the tool-vector scan reads the file before the reader does: from a pipe both must see it
    head = (REPO / "samples" / "ring-chamfer.nc").read_text().splitlines()
    moves = [i for i, line in enumerate(head) if line.lstrip().startswith(("N", "G")) and "A3=" in line]
    text = "\n".join(head[:moves[0] + 20]) + "\nM30\n"
    src = _program(tmp_path, text, "tv.nc")
    ref, piped = tmp_path / "ref.nc", tmp_path / "piped.nc"
    assert _cli("convert", str(src), "-o", str(ref), "-q").returncode == 0
    res = _cli("convert", "/dev/stdin", "-o", str(piped), "-q", input_bytes=text.encode())
    assert res.returncode == 0, res.stderr.decode()
    assert "orientation error axis" in piped.read_text()
    assert _without_source(piped.read_text()) == _without_source(ref.read_text())


# --- lines without end: bounded before decoding, detection included -------------------------------

@pytest.mark.parametrize("args", [
    ["convert", "/dev/zero", "-o", "{tmp}/o.nc"],
    ["convert", "/dev/zero", "--input-dialect", "apt", "-o", "{tmp}/o.nc"],
    ["check", "/dev/zero"],
    ["verify", "/dev/zero", "--against", "{line}"],
    ["verify", "{ref}", "--against", "/dev/zero"],
])
def test_dev_zero_is_refused_at_line_1_quickly_with_bounded_memory(tmp_path, args):
    src = _program(tmp_path)
    ref = tmp_path / "ref.nc"
    assert _cli("convert", str(src), "-o", str(ref), "-q").returncode == 0
    args = [a.format(tmp=tmp_path, line=src, ref=ref) for a in args]
    # 3 GB of address space holds the interpreter and its libraries, not an endless line
    res = _cli(*args, timeout=60, memory_bytes=3 << 30)
    err = res.stderr.decode()
    assert res.returncode == 2 and "/dev/zero:1:1048577: line longer than 1,048,576 bytes" in err, err
    assert "Traceback" not in err and "MemoryError" not in err


def test_detection_reads_at_most_the_line_limit_of_a_line(tmp_path):
    # a 64 MiB line after a KUKA.CNC directive: detection decides on line 1, reads line 2 no further
    # than the readers would, and the reader refuses line 2
    big = tmp_path / "big.nc"
    with open(big, "wb") as fh:
        fh.write(b"G90\n" + b"X" * (64 << 20) + b"\n")
    code = ("import resource, sys\n"
            "from redundpost.inputs import detect\n"
            "from redundpost import dialects\n"
            f"print(detect({str(big)!r}), dialects.detect({str(big)!r}))\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    found, peak_kib = res.stdout.splitlines()
    assert found == "rs274 None"
    base = subprocess.run([sys.executable, "-c", code.replace(str(big), str(_program(tmp_path)))],
                          capture_output=True, text=True, timeout=60)
    # the 64 MiB line is never held whole: the peak grows by a few MiB at most
    assert int(peak_kib) - int(base.stdout.splitlines()[1]) < 16 << 10, (peak_kib, base.stdout)


# --- workers end with their parent ---------------------------------------------------------------

def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("command", ["batch", "tune"])
def test_workers_end_when_their_parent_is_killed(tmp_path, command):
    import signal
    import time

    indir = tmp_path / "in"
    indir.mkdir()
    slow = LINE_1500.replace("F6000", "F60")  # 1500 mm at 60 mm/min: 25 min of motion, seconds to convert
    for i in range(6):
        _program(indir, slow, f"s{i}.nc")
    args = (["batch", str(indir), "-o", str(tmp_path / "out"), "-j", "2", "-q"] if command == "batch" else
            ["tune", str(REPO / "samples" / "wing-edge.nc"), "--budget", "400", "-j", "2", "-q"])
    proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            workers = _children(proc.pid)
        assert len(workers) >= 2, "the workers did not start"
        time.sleep(1.0)  # at work on their first items
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 30
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "workers outlived their killed parent"
    finally:
        for w in set(workers + _children(proc.pid) + [proc.pid]):  # orphans too, if the test failed
            try:
                os.kill(w, signal.SIGKILL)
            except OSError:
                pass
    if command == "batch":  # each worker removed its half-written files on the way out
        assert not [p.name for p in (tmp_path / "out").rglob("*") if p.name.startswith(".")]


# --- outputs that cannot be written: one error line, never a traceback -----------------------------

@pytest.mark.parametrize("args", [
    ["verify", "{ref}", "--against", "{src}"],
    ["check", "{src}"],
    ["machine", "show"],
    ["machine", "list"],
    ["convert", "{src}", "-o", "-", "-q"],
])
def test_stdout_on_dev_full_is_an_error_line(tmp_path, args):
    src = _program(tmp_path)
    ref = tmp_path / "ref.nc"
    assert _cli("convert", str(src), "-o", str(ref), "-q").returncode == 0
    with open("/dev/full", "w") as full:
        res = subprocess.run([sys.executable, "-m", "redundpost.cli", *[a.format(src=src, ref=ref) for a in args]],
                             stdout=full, stderr=subprocess.PIPE, timeout=120)
    err = res.stderr.decode()
    assert res.returncode == 2 and err.strip().splitlines() == ["redundpost: error: stdout: cannot write: "
                                                                "No space left on device"], err


@pytest.mark.parametrize("args", [["machine", "show"], ["verify", "{ref}", "--against", "{src}"],
                                  ["convert", "{src}", "-o", "-", "-q"]])
def test_a_closed_stdout_ends_quietly(tmp_path, args):
    src = _program(tmp_path)
    ref = tmp_path / "ref.nc"
    assert _cli("convert", str(src), "-o", str(ref), "-q").returncode == 0
    r, w = os.pipe()
    os.close(r)  # nobody reads: the first write gets EPIPE (SIGPIPE is ignored by Python)
    try:
        res = subprocess.run([sys.executable, "-m", "redundpost.cli", *[a.format(src=src, ref=ref) for a in args]],
                             stdout=w, stderr=subprocess.PIPE, timeout=120)
    finally:
        os.close(w)
    assert res.returncode == 141 and res.stderr.decode() == "", res.stderr.decode()


def _loop(tmp_path: Path, name: str) -> Path:
    a, b = tmp_path / name, tmp_path / f"other-{name}"
    a.symlink_to(b)
    b.symlink_to(a)
    return a


def test_symlink_loops_as_output_folders_and_files_are_clean_errors(tmp_path):
    indir = tmp_path / "in"
    indir.mkdir()
    _program(indir)
    for args, loop in ((["batch", str(indir), "-o", "{loop}", "-j", "1"], "out"),
                       (["tune", str(REPO / "samples" / "wing-edge.nc"), "--budget", "12", "--write", "{loop}"],
                        "tuned.toml"),
                       (["machine", "export", "linuxcnc", "{loop}"], "cfg")):
        target = _loop(tmp_path, loop)
        res = _run([a.format(loop=target) for a in args])
        assert res.exit_code == 2 and "symlink loop" in res.output and str(target) in res.output, (args, res.output)
        assert "J_sum" not in res.output  # refused before tuning


def test_machine_export_into_a_read_only_folder_is_a_clean_error(tmp_path):
    if os.geteuid() == 0:  # root writes into a 0555 folder: sysfs refuses even root
        folder = Path("/sys/kernel")
        if not folder.is_dir():
            pytest.skip("no /sys/kernel")
    else:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
    before = sorted(p.name for p in folder.iterdir())
    res = _run(["machine", "export", "linuxcnc", str(folder)])
    assert res.exit_code == 2 and f"redundpost: error: {folder}: cannot write" in res.output, res.output
    assert sorted(p.name for p in folder.iterdir()) == before  # no temporary file left behind
