"""batch and tune on a real Dask cluster, compared byte for byte with local runs.

The cluster is a real ``dask scheduler`` and a ``dask worker`` process (2 worker processes, 1
thread each) on 127.0.0.1, started here in their own sessions; the redundpost runs are separate
CLI processes, as a user would start them. The workers run in another folder than the client,
which names its files by relative paths. Every process is bounded by a timeout, and the test
checks that no process of the cluster's (or of a ``local:N`` run's) session is left at the end.
"""

from __future__ import annotations

import json
import os
import pty
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

psutil = pytest.importorskip("psutil", reason="the Dask tests need psutil (a dependency of distributed)")
pytest.importorskip("distributed", reason="the Dask tests need dask.distributed: pip install -e '.[test]'")

ROOT = Path(__file__).resolve().parents[2]
RUN = 180  # s: bound of one redundpost run
SLOW = "N10 G90 G21 G94\nN20 G0 X0 Y0 Z50 A90 B0 C180\nN30 G1 X{x} F800\nN40 G1 X0\nN50 M30\n"


def redundpost(*args: str, cwd: Path, timeout: float = RUN, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "redundpost.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, **kw)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def session_members(sid: int) -> list[int]:
    """Processes (alive, not zombies) in session ``sid``."""
    out = []
    for p in psutil.process_iter(["status"]):
        try:
            if os.getsid(p.pid) == sid and p.info["status"] != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except (ProcessLookupError, PermissionError):
            pass
    return out


def wait_gone(sid: int, seconds: float) -> list[int]:
    deadline = time.monotonic() + seconds
    while (left := session_members(sid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def end_session(proc: subprocess.Popen, seconds: float = 20) -> list[int]:
    """SIGTERM the leader (dask's own shutdown), then SIGKILL what is left of its session."""
    sid = proc.pid
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(seconds)
        except subprocess.TimeoutExpired:
            pass
    left = wait_gone(sid, seconds)
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)
    return left


class Cluster:
    """``dask scheduler`` + ``dask worker --nworkers 2 --nthreads 1`` on 127.0.0.1."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir()
        self.file = folder / "scheduler.json"
        self.log = open(folder / "cluster.log", "w")
        env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(self.file)],
            cwd=folder, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
        self.worker: subprocess.Popen | None = None
        try:
            deadline = time.monotonic() + 60
            while not self.file.exists() or not self.file.read_text().strip():
                assert time.monotonic() < deadline and self.scheduler.poll() is None, self.logtext()
                time.sleep(0.1)
            self.address = json.loads(self.file.read_text())["address"]
            self.worker = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--nworkers", "2",
                 "--nthreads", "1", "--no-dashboard", "--local-directory", str(folder / "scratch")],
                cwd=folder, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True, env=env)
            while self.logtext().count("Register worker") < 2:
                assert time.monotonic() < deadline and self.worker.poll() is None, self.logtext()
                time.sleep(0.1)
        except BaseException:
            self.close()
            raise

    def logtext(self) -> str:
        self.log.flush()
        return (self.folder / "cluster.log").read_text()

    def worker_processes(self) -> list:
        """The worker processes (the children the nannies spawned), not the nannies' own process."""
        assert self.worker is not None
        return [c for c in psutil.Process(self.worker.pid).children(recursive=True)
                if "spawn_main" in " ".join(c.cmdline())]

    def close(self) -> list[int]:
        left = []
        if self.worker is not None:
            left += end_session(self.worker)
        left += end_session(self.scheduler)
        self.log.close()
        return left


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask") / "cluster")
    yield c
    sessions = [c.scheduler.pid] + ([c.worker.pid] if c.worker is not None else [])
    left = c.close()
    assert not left, f"cluster processes still alive after SIGTERM: {left}"
    assert not any(session_members(s) for s in sessions)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder of programs (one broken, two slow ones, twin stems, an entry that is skipped) and
    its local batch run (-j 2)."""
    base = tmp_path_factory.mktemp("batch")
    indir = base / "in"
    (indir / "sub").mkdir(parents=True)
    for name in ("line.nc", "arc.nc", "wing-edge.nc"):
        shutil.copy(ROOT / "samples" / name, indir / name)
    shutil.copy(ROOT / "samples" / "g91.nc", indir / "sub" / "g91.gcode")
    (indir / "sub" / "broken.nc").write_text("G0 X0 Y0 Z50 A90 B0 C180\nG1 X10 F1000\nG1 X[1+2]\n")
    (indir / "slow1.nc").write_text(SLOW.format(x=1500))
    (indir / "slow2.ngc").write_text(SLOW.format(x=1400))
    shutil.copy(ROOT / "samples" / "line.nc", indir / "line.mpf")  # twin stem: line.mpf.report.json
    (indir / "sub" / "gone.nc").symlink_to(indir / "sub" / "nowhere.nc")  # a SKIP row
    local = redundpost("batch", "in", "-o", "local", "-j", "2", cwd=base)
    assert local.returncode == 1, local.stderr  # the broken file
    assert "9 files, 7 ok, 2 failed" in local.stdout
    assert "SKIP" in local.stdout and "line.mpf.report.json" in snapshot(base / "local")
    return base, local


def check_same_as_local(base: Path, name: str, run: subprocess.CompletedProcess,
                        local: subprocess.CompletedProcess) -> None:
    assert run.returncode == local.returncode, run.stderr
    assert run.stdout == local.stdout  # the summary table, error messages (file:line:col) included
    ours, theirs = snapshot(base / name), snapshot(base / "local")
    assert sorted(ours) == sorted(theirs)  # no temporary or partial file either
    for rel in theirs:
        assert ours[rel] == theirs[rel], rel


def test_batch_on_a_scheduler_is_byte_identical_to_the_local_run(cluster, work):
    base, local = work
    run = redundpost("batch", "in", "-o", "remote", "--scheduler", cluster.address, cwd=base)
    check_same_as_local(base, "remote", run, local)
    assert "in/sub/broken.nc:3:5:" in run.stdout  # the name the user gave, not the workers' absolute path
    assert run.stderr.count("ok   ") == 7 and "FAIL sub/broken.nc" in run.stderr  # per-file lines (no tty)


def test_worker_killed_mid_file_the_batch_completes_without_partial_outputs(cluster, work):
    base, local = work
    out = base / "killed"
    before = {p.pid for p in cluster.worker_processes()}
    assert len(before) == 2
    proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", "batch", "in", "-o", "killed",
                             "--scheduler", cluster.address], cwd=base, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and proc.poll() is None and time.monotonic() < deadline:
            for w in cluster.worker_processes():  # the worker holding an output's temp file open
                try:
                    writing = [f.path for f in w.open_files() if f.path.startswith(str(out)) and f.path.endswith(".tmp")]
                except psutil.NoSuchProcess:
                    continue
                for path in writing:  # a program early in its run (not its short report at the end)
                    name = Path(path).name
                    final = base / "local" / name[1:].rsplit(".", 2)[0]
                    try:
                        early = Path(path).stat().st_size < final.stat().st_size // 2
                    except FileNotFoundError:  # committed meanwhile
                        continue
                    if "slow" in name and ".report.json." not in name and early:
                        victim, half = w, Path(path)
                        break
                if victim is not None:
                    break
            time.sleep(0.02)
        assert victim is not None, "no worker was caught writing a slow file"
        victim.send_signal(signal.SIGKILL)
        victim.wait(10)
        assert half.exists()  # the killed worker left its half-written temp file behind
        stdout, stderr = proc.communicate(timeout=RUN)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    run = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    check_same_as_local(base, "killed", run, local)  # the killed file done again elsewhere, complete
    assert not half.exists()
    assert victim.pid not in {p.pid for p in cluster.worker_processes()}
    assert "Restarting worker" in cluster.logtext() or "Worker process" in cluster.logtext()
    deadline = time.monotonic() + 60  # the nanny starts a new worker process: two again for the next test
    while len(cluster.worker_processes()) < 2 or cluster.logtext().count("Register worker") < 3:
        assert time.monotonic() < deadline, cluster.logtext()
        time.sleep(0.1)


def test_tune_on_a_local_cluster_gives_the_local_result(tmp_path):
    """Same seed -> the same gains and table on ``--scheduler local:2`` as with ``-j 2``."""
    shutil.copy(ROOT / "samples" / "arc.nc", tmp_path / "arc.nc")
    common = ["tune", "arc.nc", "--budget", "24", "--seed", "5"]  # robust: five CLIK runs per evaluation
    local = redundpost(*common, "-j", "2", "--write", "local.toml", cwd=tmp_path)
    assert local.returncode == 0, local.stderr
    proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", *common, "--scheduler", "local:2",
                             "--write", "dask.toml"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=RUN)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    assert not wait_gone(proc.pid, 10), "the local:2 cluster's workers outlived the run"

    def result_lines(text: str) -> list[str]:  # all but the run's own line, its timing and the file name
        return [ln for ln in text.splitlines() if not ln.startswith(("evaluations:", "simulator runs:", "search:", "wrote"))]

    assert result_lines(stdout) == result_lines(local.stdout)
    assert any(ln.startswith("gains = [") for ln in result_lines(stdout))
    assert "--scheduler local:2 (2 workers)" in stdout and "-j 2" in local.stdout
    assert (tmp_path / "dask.toml").read_bytes() == (tmp_path / "local.toml").read_bytes()


def test_unreachable_scheduler_is_one_error_exit_2_within_the_timeout(tmp_path):
    shutil.copy(ROOT / "samples" / "line.nc", tmp_path / "a.nc")
    with __import__("socket").socket() as s:  # a port nobody listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        for args in (["batch", ".", "-o", "../out"], ["tune", "a.nc", "--budget", "20"]):
            t0 = time.monotonic()
            run = redundpost(*args, "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "2",
                             cwd=tmp_path, timeout=60)
            assert run.returncode == 2
            assert time.monotonic() - t0 < 30
            lines = run.stderr.strip().splitlines()
            assert len(lines) == 1 and "cannot reach the Dask scheduler" in lines[0], run.stderr
            assert f"tcp://127.0.0.1:{port}" in lines[0] and "Traceback" not in run.stderr
    assert not (tmp_path.parent / "out").exists()


def test_a_scheduler_without_workers_is_refused(tmp_path):
    """A scheduler that answers but has no worker: exit 2 within the timeout, no output."""
    folder = tmp_path / "lonely"
    folder.mkdir()
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", "0", "--no-dashboard", "--scheduler-file", str(folder / "s.json")],
                             cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not (folder / "s.json").exists() or not (folder / "s.json").read_text().strip():
            assert time.monotonic() < deadline and sched.poll() is None
            time.sleep(0.1)
        address = json.loads((folder / "s.json").read_text())["address"]
        (tmp_path / "in").mkdir()
        shutil.copy(ROOT / "samples" / "line.nc", tmp_path / "in" / "a.nc")
        run = redundpost("batch", "in", "-o", "out", "--scheduler", address, "--connect-timeout", "2",
                         cwd=tmp_path, timeout=60)
    finally:
        assert not end_session(sched)
    assert run.returncode == 2 and "has no workers" in run.stderr and "Traceback" not in run.stderr
    assert not (tmp_path / "out").exists()


def test_without_dask_local_runs_work_and_scheduler_says_how_to_install(tmp_path):
    """dask.distributed made unimportable: the local pool needs none of it; --scheduler: exit 2."""
    (tmp_path / "in").mkdir()
    shutil.copy(ROOT / "samples" / "line.nc", tmp_path / "in" / "a.nc")
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None; "
            "from redundpost.cli import main; main(sys.argv[1:])")

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True, text=True,
                              timeout=RUN)

    ok = run("batch", "in", "-o", "out", "-j", "1", "-q")
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "out" / "a.nc").read_bytes().startswith(b"(redundpost")
    for args in (["batch", "in", "-o", "out2"], ["tune", "in/a.nc", "--budget", "20"]):
        refused = run(*args, "--scheduler", "local:2")
        assert refused.returncode == 2
        assert "pip install 'redundpost[dask]'" in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "out2").exists()


def test_progress_bar_on_a_terminal_and_none_with_q(cluster, tmp_path):
    (tmp_path / "in").mkdir()
    for name in ("line.nc", "arc.nc"):
        shutil.copy(ROOT / "samples" / name, tmp_path / "in" / name)

    def stderr_on_a_tty(*args: str) -> tuple[int, str]:
        master, slave = pty.openpty()
        proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", *args], cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        deadline = time.monotonic() + RUN
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:  # the child closed its end
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        os.close(master)
        proc.wait(RUN)
        return proc.returncode, b"".join(chunks).decode(errors="replace")

    rc, text = stderr_on_a_tty("batch", "in", "-o", "o1", "--scheduler", cluster.address)
    assert rc == 0 and "converting" in text and "100%" in text, text
    rc, text = stderr_on_a_tty("batch", "in", "-o", "o2", "-q", "--scheduler", cluster.address)
    assert rc == 0 and text == "", text


def test_robust_tune_spreads_every_generation_over_the_cluster_workers():
    """In-process: the robust criterion (the default) on ``local:2`` evaluates every search
    candidate as one task (its five CLIK runs, nominal + four perturbed, on one worker), both
    workers take some, the references stay on the client, and every evaluation equals that of
    the run in this process (same seed); the cluster's processes end with the executor."""
    import distributed

    from redundpost.jobs.dask_executor import DaskExecutor
    from redundpost.jobs.tune import tune

    arc = ROOT / "samples" / "arc.nc"
    here = tune(arc, budget=24, seed=5, jobs=1)
    assert here.robust and len(here.scenarios) == 4
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    with DaskExecutor("local:2", 60) as ex, distributed.get_task_stream(ex.client) as stream:
        there = tune(arc, budget=24, seed=5, executor=ex)
        workers = set(ex.client.nthreads())
    tasks = [t for t in stream.data if str(t["key"]).startswith("_worker_run-")]
    assert len(tasks) == there.search_runs > 0  # one task per search evaluation, none elsewhere
    assert {t["worker"] for t in tasks} == workers and len(workers) == 2
    assert np.array_equal(there.gains, here.gains) and there.criterion == here.criterion
    assert [e.criterion for e in there.evaluations] == [e.criterion for e in here.evaluations]

    def raw(evaluation) -> list[bytes | None]:  # every case's error statistics, bit for bit
        return [None if c is None else c.sum.tobytes() + c.max.tobytes() for c in (evaluation.stats, *evaluation.cases)]

    assert [raw(e) for e in there.evaluations] == [raw(e) for e in here.evaluations]
    assert all(len(e.cases) == 4 for e in there.evaluations)
    assert "--scheduler local:2 (2 workers)" == there.where

    def cluster_processes() -> set[int]:  # new children, but multiprocessing's resource tracker
        out = set()                        # (one per interpreter, lives until this one exits)
        for p in psutil.Process().children(recursive=True):
            try:
                if p.status() != psutil.STATUS_ZOMBIE and "resource_tracker" not in " ".join(p.cmdline()):
                    out.add(p.pid)
            except psutil.NoSuchProcess:
                pass
        return out - before

    deadline = time.monotonic() + 20
    while cluster_processes():
        assert time.monotonic() < deadline, "the local:2 cluster's processes outlived the executor"
        time.sleep(0.1)


def test_sigterm_to_a_batch_on_a_local_cluster_ends_its_workers_at_once(tmp_path):
    """Like a local pool's (tests/unit/core/test_signals.py): the worker processes of ``local:2`` are ended,
    not left to finish their files; exit 128 + 15, one line, no temporary file, the file being
    written at the signal has no output, no process of the run is left."""
    (tmp_path / "in").mkdir()
    for k in range(4):
        shutil.copy(ROOT / "samples" / "wing-edge.nc", tmp_path / "in" / f"w{k}.nc")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", "batch", "in", "-o", "out", "-q",
                             "--scheduler", "local:2"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        early = None
        deadline = time.monotonic() + RUN
        while early is None and proc.poll() is None and time.monotonic() < deadline:
            for tmp in out.glob(".w*.nc.*.tmp") if out.is_dir() else ():
                try:
                    if tmp.stat().st_size < 500_000:  # early in a 2.6 MB program
                        early = out / tmp.name[1:].rsplit(".", 2)[0]
                        break
                except FileNotFoundError:
                    continue
            time.sleep(0.02)
        assert early is not None, "no program was caught early in its writing"
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert stderr.strip().splitlines() == ["redundpost: interrupted: ended by SIGTERM (outputs of unfinished "
                                           "runs removed)"]
    assert not wait_gone(proc.pid, 15), "a process of the run outlived it"
    assert not early.exists() and not early.with_name(early.stem + ".report.json").exists()
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.endswith(".tmp")], names
    programs = {n[:-3] for n in names if n.endswith(".nc")}
    assert programs == {n[: -len(".report.json")] for n in names if n.endswith(".report.json")}  # in pairs
