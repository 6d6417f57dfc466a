"""Signals to real running processes: a batch with two workers and a convert, ended by
SIGTERM, SIGHUP or a terminal's Ctrl-C (SIGINT to the process group). Afterwards no process of
the tree is alive, no temporary file is left in the output folder, the exit code is 128 + signal
and stderr holds one line, no traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
CLI = [sys.executable, "-m", "redundpost.cli"]


def _children(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("sig, to_group", [(signal.SIGTERM, False), (signal.SIGHUP, False),
                                           (signal.SIGINT, True)])
def test_signal_to_a_running_batch_ends_workers_and_leaves_no_temp_files(tmp_path, sig, to_group):
    indir, outdir = tmp_path / "in", tmp_path / "out"
    indir.mkdir()
    for k in range(4):  # programs that convert for seconds, so both workers are mid-run at the signal
        _long_program(indir / f"w{k}.nc")
    proc = subprocess.Popen([*CLI, "batch", str(indir), "-o", str(outdir), "-j", "2", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        # signal while both workers are converting (their temporary outputs exist)
        started = _wait_for(lambda: outdir.is_dir() and len(list(outdir.glob(".*.tmp"))) >= 2, 120)
        assert started, "the workers never started writing"
        workers = _children(proc.pid)
        assert len(workers) >= 2
        if to_group:
            os.killpg(proc.pid, sig)  # what Ctrl-C in a terminal does
        else:
            os.kill(proc.pid, sig)
        code = proc.wait(30)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 128 + sig, err
    assert "Traceback" not in err and f"ended by {signal.Signals(sig).name}" in err
    assert _wait_for(lambda: not any(_alive(w) for w in workers), 15), "a worker outlived the batch"
    assert not [p.name for p in outdir.rglob("*") if p.name.endswith(".tmp")]


def _long_program(path: Path) -> None:
    """200 moves along the rail, about 750,000 IPO samples: a convert of about 2 s."""
    moves = "\n".join(f"G1 X{1500 * (k % 2 == 0)} F6000" for k in range(200))
    path.write_text(f"G90 G21 G94\nG0 X0 Y0 Z50 A90 B0 C180\n{moves}\nM30\n")


def test_sighup_during_convert_leaves_no_temp_file(tmp_path):
    """A convert that runs for seconds (the wing converts in a fraction of one, too short to be
    sure the signal lands mid-run): 200 moves along the rail, about 750,000 IPO samples."""
    src = tmp_path / "src" / "long.nc"
    src.parent.mkdir()
    _long_program(src)
    work = tmp_path / "out"
    work.mkdir()
    out = work / "long.joint.nc"
    proc = subprocess.Popen([*CLI, "convert", str(src), "-o", str(out), "--report", str(work / "r.json"),
                             "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: len(list(work.glob(".*.tmp"))) >= 1, 120)  # the program, mid-run
        proc.send_signal(signal.SIGHUP)
        code = proc.wait(60)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 129, err
    assert list(work.iterdir()) == [] and "Traceback" not in err


def test_the_sigalrm_rearm_is_cancelled_once_cleanup_begins():
    # the handler re-arms SIGALRM (for exceptions swallowed inside C callbacks); once cleanup
    # starts it must not fire: here a cleanup of 1.5 s would otherwise be interrupted after 1 s
    script = textwrap.dedent("""
        import os, signal, time
        from redundpost import signals
        signals.install()
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except signals.Terminated as err:
            signals.unwinding()
            time.sleep(1.5)  # the cleanup
            os.kill(os.getpid(), signal.SIGTERM)  # a second signal during cleanup is ignored
            print("clean", err.signum)
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=30)
    assert res.returncode == 0 and res.stdout.split() == ["clean", str(int(signal.SIGTERM))], res.stderr


def test_a_terminated_raised_in_a_generator_finaliser_prints_no_traceback():
    """Python reports an exception raised while a generator is closed by the garbage collector as
    "Exception ignored ... Traceback" on stderr; a Terminated there (the SIGALRM re-arm firing
    while the run unwinds) is dropped instead, and other such exceptions are still reported."""
    import subprocess
    import sys
    code = """if True:
        import gc
        from redundpost import signals
        def reader(exc):
            try:
                yield 1
            finally:
                raise exc
        signals.install()
        for exc in (signals.Terminated(15), ValueError("kept")):
            g = reader(exc)
            next(g)
            del g
            gc.collect()
    """
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "Terminated" not in res.stderr and "ended by" not in res.stderr
    assert res.stderr.count("Traceback") == 1 and "ValueError: kept" in res.stderr


def test_a_signal_while_the_temp_file_is_made_leaves_no_file(tmp_path, monkeypatch):
    """temp_beside: a signal (or any error) after mkstemp and before the caller holds the file
    removes it (the caller cannot: it never got the name)."""
    from redundpost import files, signals

    def interrupted(fd, op):
        raise signals.Terminated(15)

    monkeypatch.setattr(files.fcntl, "flock", interrupted)
    with pytest.raises(signals.Terminated):
        files.temp_beside(tmp_path / "o.nc")
    assert list(tmp_path.iterdir()) == []


def test_written_output_is_whole_or_absent(tmp_path):
    """files.written: the text appears under its name only when the block ends normally; an
    OSError while writing, or a folder that cannot be made, is one UsageError naming the target and
    leaves nothing behind."""
    from redundpost import files
    from redundpost.errors import UsageError

    with files.written(tmp_path / "ok.csv") as fh:
        fh.write("a,b\n")
    assert (tmp_path / "ok.csv").read_text() == "a,b\n"

    with pytest.raises(UsageError, match=r"full\.csv: cannot write: No space left on device"):
        with files.written(tmp_path / "full.csv") as fh:
            fh.write("partial")
            raise OSError(28, "No space left on device")
    blocker = tmp_path / "plain-file"
    blocker.write_text("")
    with pytest.raises(UsageError, match=r"x\.csv: cannot write"):
        with files.written(blocker / "x.csv"):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.csv", "plain-file"]
