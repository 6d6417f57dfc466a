"""End-to-end conversion: the main job of the tool."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import redundpost.solver.clik as clik_module
from redundpost.cli import main
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.errors import UsageError
from redundpost.machine.model import load_machine

ROOT = Path(__file__).resolve().parents[2]
WING = ROOT / "samples" / "wing-edge.nc"
LINE = ROOT / "samples" / "line.nc"
AXES = ("E1", "A1", "A2", "A3", "A4", "A5", "A6")
MOTION = re.compile(r"^N\d+ G[01] ")


@pytest.fixture(scope="module")
def wing(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("wing")
    out, rep = folder / "wing.joint.nc", folder / "wing.json"
    result = CliRunner().invoke(main, ["convert", str(WING), "-o", str(out), "--report", str(rep), "-q"])
    assert result.exit_code == 0, result.output
    return out, json.loads(rep.read_text())


def motion_lines(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if MOTION.match(ln)]


def axis_values(line: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r"\b([A-Z]\d)=(-?\d+\.\d+)", line)}


def test_wing_follows_the_path_within_10_um_and_the_rail_travels(wing) -> None:
    out, rep = wing
    assert rep["emitted"]["position_dev_mm_max"] < 0.01
    assert rep["emitted"]["orientation_dev_deg_max"] < 0.01
    # the default rail is planned (least travel through the corridor); the wing's 6 m edge is longer
    # than the arm reaches along the rail, so the rail moves over more than 1 m all the same
    assert rep["rail"]["strategy"] == "plan"
    assert rep["rail_mm"]["max"] - rep["rail_mm"]["min"] > 1000.0
    assert rep["lyapunov"]["stable"] and rep["verdict"]["ok"]
    # The rail column of the written program itself moves as far.
    rail = [axis_values(ln)["E1"] for ln in motion_lines(out)]
    assert max(rail) - min(rail) > 1000.0


def test_every_block_carries_all_seven_axes_with_fixed_decimals(wing) -> None:
    out, rep = wing
    lines = motion_lines(out)
    # one block per IPO sample but for the programmed block ends a fraction of a cycle after a
    # sample, merged into their neighbours where the tolerance allows: a handful shorter than 4 ms stay
    assert len(lines) == rep["emitted"]["blocks"] and 0.97 * rep["samples"] < len(lines) < rep["samples"] - 100
    assert sum(60.0 / float(ln.rsplit("F", 1)[1]) < 0.004 - 0.5e-6 for ln in lines[1:]) < 10
    for ln in lines:
        words = re.findall(r"\b([A-Z]\d)=(-?\d+\.(\d+))", ln)
        assert [w[0] for w in words] == list(AXES), ln
        assert [len(w[2]) for w in words] == [4, 5, 5, 5, 5, 5, 5], ln


def test_g93_block_times_add_up_to_the_planned_duration(wing) -> None:
    out, rep = wing
    lines = motion_lines(out)
    assert lines[0].split()[1] == "G0" and all(ln.split()[1] == "G1" for ln in lines[1:])
    total = sum(60.0 / float(ln.rsplit("F", 1)[1]) for ln in lines[1:])
    # F has 4 decimals: each block time is exact to ~1e-9 relative.
    assert total == pytest.approx(rep["duration_s"], rel=1e-7)


def test_pass_through_words_and_comments_in_order(wing) -> None:
    out, _ = wing
    text = out.read_text().splitlines()
    first_motion = next(i for i, ln in enumerate(text) if MOTION.match(ln))
    assert text.index("T1 M6 (router D10)") < text.index("S18000 M3") < first_motion
    assert text[-2:] == ["M5", "M30"]
    assert sum(1 for ln in text if ln == "M30") == 1


def test_header_names_source_machine_ipo_gains_mode_version(wing) -> None:
    out, _ = wing
    head = out.read_text().split("G90 G93")[0]
    for word in ("redundpost 0.1.0", "source: wing-edge.nc", "machine: kr500-rail", "ipo: 0.004 s",
                 "K_phi=10", "mode: clik"):
        assert word in head
    assert str(ROOT) not in head  # no absolute paths


def test_report_has_the_documented_keys(wing) -> None:
    _, rep = wing
    for key in ("samples", "ipo_s", "duration_s", "gains", "mode"):
        assert key in rep
    assert set(rep["error"]["position_mm"]) >= {"max", "rms"}
    assert set(rep["error"]["orientation_deg"]) >= {"max", "rms"}
    for c in ("x", "y", "z", "phi", "theta", "psi"):
        assert set(rep["error"]["components"][c]) >= {"max_abs", "rms", "sum_abs"}
    assert set(rep["lyapunov"]) >= {"vdot_model_max", "vdot_measured_max", "negative_fraction", "stable"}
    assert set(rep["rail_mm"]) >= {"min", "max"}
    assert rep["limits"]["violations"] == []
    assert rep["singular_intervals"] == []
    assert set(rep["emitted"]) >= {"blocks", "position_dev_mm_max", "orientation_dev_deg_max"}
    # The model V' = -e^T K K e can never be positive.
    assert rep["lyapunov"]["vdot_model_max"] <= 0.0
    # rms <= max, and the position norm bounds each component.
    pm = rep["error"]["position_mm"]
    assert pm["rms"] <= pm["max"]
    assert max(rep["error"]["components"][c]["max_abs"] for c in "xyz") <= pm["max"] + 1e-12


def test_two_runs_are_byte_identical(wing, tmp_path: Path) -> None:
    out, _ = wing
    again = tmp_path / "again.nc"
    convert(WING, again, ConvertSettings.build())
    assert again.read_bytes() == out.read_bytes()


def test_stdout_output_and_default_output_name(tmp_path: Path) -> None:
    src = tmp_path / "line.nc"
    src.write_bytes(LINE.read_bytes())
    runner = CliRunner()
    result = runner.invoke(main, ["convert", str(src), "-o", "-", "-q"])
    assert result.exit_code == 0
    assert result.output.startswith("(redundpost 0.1.0 joint program)")
    result = runner.invoke(main, ["convert", str(src), "-q"])
    assert result.exit_code == 0
    default = tmp_path / "line.joint.nc"
    assert default.read_text() == runner.invoke(main, ["convert", str(src), "-o", "-", "-q"]).output
    assert src.read_bytes() == LINE.read_bytes()  # input untouched


def test_a_crash_mid_run_leaves_no_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"n": 0}
    real = clik_module.ClikSolver.run

    def exploding(self, chunk):  # noqa: ANN001
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("injected solver failure")
        return real(self, chunk)

    monkeypatch.setattr(clik_module.ClikSolver, "run", exploding)
    out, rep = tmp_path / "w.nc", tmp_path / "w.json"
    with pytest.raises(RuntimeError, match="injected"):
        convert(WING, out, ConvertSettings.build(report=rep, csv=tmp_path / "w.csv"))
    assert calls["n"] == 2
    assert list(tmp_path.iterdir()) == []


def test_bad_input_gives_file_line_column_and_no_output(tmp_path: Path) -> None:
    src = tmp_path / "bad.nc"
    src.write_text("G0 X0 Y0 Z50 A90 B0 C180\nG1 X10 F1000\nG1 X#1\n")
    out = tmp_path / "bad.joint.nc"
    result = CliRunner().invoke(main, ["convert", str(src), "-o", str(out)])
    assert result.exit_code == 2
    assert f"{src}:3:5:" in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_missing_input_file(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["convert", str(tmp_path / "nope.nc")])
    assert result.exit_code == 2 and "nope.nc" in result.output and "Traceback" not in result.output


def test_refused_options() -> None:
    with pytest.raises(UsageError, match="--every"):
        convert(LINE, "-", ConvertSettings.build(every=0))
    with pytest.raises(UsageError, match="exclude"):
        convert(LINE, "-", ConvertSettings.build(every=2, chord_tol_mm=0.01))
    with pytest.raises(UsageError, match="stability bound"):
        convert(LINE, "-", ConvertSettings.build(gains="1,1,1,10,2,600"))
    with pytest.raises(UsageError, match="overwrite the input"):
        convert(LINE, LINE, ConvertSettings.build())
    for bad in (float("nan"), float("inf"), -1.0, 0.0):
        with pytest.raises(UsageError, match="--path-tol must be a positive number"):
            convert(LINE, "-", ConvertSettings.build(path_tol_mm=bad))
        with pytest.raises(UsageError, match="--path-tol-deg must be a positive number"):
            convert(LINE, "-", ConvertSettings.build(path_tol_deg=bad))
        with pytest.raises(UsageError, match="--exact-tol must be a positive length"):
            convert(LINE, "-", ConvertSettings.build(exact_tol_mm=bad))
    for ipo in (0.0, 1e-9, 5.0, float("nan")):
        with pytest.raises(UsageError, match="--ipo must be between"):
            convert(LINE, "-", ConvertSettings.build(ipo_s=ipo))


def test_two_outputs_on_one_path_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "o.nc"
    with pytest.raises(UsageError, match="name the same file"):
        convert(LINE, out, ConvertSettings.build(report=out))
    with pytest.raises(UsageError, match="name the same file"):
        convert(LINE, out, ConvertSettings.build(report=tmp_path / "r.json", csv=tmp_path / "r.json"))
    with pytest.raises(UsageError, match="only the joint program"):
        convert(LINE, out, ConvertSettings.build(report=Path("-")))
    assert list(tmp_path.iterdir()) == []


def test_every_n_keeps_block_ends(tmp_path: Path) -> None:
    full, sparse = tmp_path / "full.nc", tmp_path / "sparse.nc"
    convert(WING, full, ConvertSettings.build())
    r = convert(WING, sparse, ConvertSettings.build(every=10))
    n_full, n_sparse = len(motion_lines(full)), len(motion_lines(sparse))
    blocks = 243  # motion blocks of the wing program (N50 .. the retract), each end kept
    assert n_full / 10 <= n_sparse <= n_full / 10 + blocks + 2
    assert r.report["emitted"]["position_dev_mm_max"] < 0.01


def test_chord_tolerance_drops_blocks_and_stays_within_it(tmp_path: Path) -> None:
    out = tmp_path / "chord.nc"
    r = convert(LINE, out, ConvertSettings.build(chord_tol_mm=0.005))
    n = len(motion_lines(out))
    assert n < r.report["samples"] / 5
    assert r.report["emitted"]["position_dev_mm_max"] < 0.005 + 0.002  # + rounding of the written values


def test_csv_has_one_row_per_sample(tmp_path: Path) -> None:
    csv = tmp_path / "s.csv"
    r = convert(LINE, tmp_path / "o.nc", ConvertSettings.build(csv=csv))
    rows = csv.read_text().splitlines()
    assert rows[0].startswith("t_s,line,e_x_mm")
    assert len(rows) == r.report["samples"] + 1


def test_limit_violation_stops_or_is_reported(tmp_path: Path) -> None:
    # Rail stroke cut to 1200 mm (the start puts the rail at the TCP x, 1000 mm): the 1500 mm line
    # needs more rail; the solver holds the rail at the end of its stroke and the arm reaches the
    # rest, A1 swinging from 90 to 57 deg. With A1's range cut to 60 deg as well, A1 is the limit.
    m = load_machine()
    folder = tmp_path / "cell"
    folder.mkdir()
    toml = (Path(m.toml_path)).read_text().replace("max = 8500.0", "max = 1200.0")
    (folder / "cell.toml").write_text(toml.replace('urdf = "kr500-rail.urdf"', f'urdf = "{m.urdf_path}"'))
    out = tmp_path / "o.nc"
    # the auto strategy's stroke hold on purpose (the planned rail would stay put on this line)
    result = CliRunner().invoke(main, ["convert", str(LINE), "-o", str(out), "--machine", str(folder / "cell.toml"),
                                       "--report", str(tmp_path / "r.json"), "--rail", "auto"])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "r.json").read_text())["rail_mm"]["max"] == 1200.0
    assert toml.count("min = -185.0") == 1  # A1
    (folder / "cell.toml").write_text(toml.replace('urdf = "kr500-rail.urdf"', f'urdf = "{m.urdf_path}"')
                                      .replace("min = -185.0", "min = 60.0"))
    out.unlink()
    result = CliRunner().invoke(main, ["convert", str(LINE), "-o", str(out), "--machine", str(folder / "cell.toml"),
                                       "--rail", "auto"])
    assert result.exit_code == 1 and "A1" in result.output and "limit" in result.output
    assert not out.exists()
    result = CliRunner().invoke(main, ["convert", str(LINE), "-o", str(out), "--machine", str(folder / "cell.toml"),
                                       "--allow-limits", "--report", str(tmp_path / "r.json"), "--rail", "auto"])
    assert result.exit_code == 1 and out.exists()
    rep = json.loads((tmp_path / "r.json").read_text())
    v = rep["limits"]["violations"][0]
    assert v["axis"] == "A1" and v["limit"] == 60.0 and v["value"] < 60.0 and v["line"] == 4  # N30 G1 X1500 is line 4


def test_exact_mode_is_exact(tmp_path: Path) -> None:
    r = convert(LINE, tmp_path / "o.nc", ConvertSettings.build(exact_tol_mm=1e-6))
    assert r.report["error"]["position_mm"]["max"] <= 1e-6
    assert r.report["corrector"]["iterations_total"] > 0
    assert r.report["mode"].startswith("exact")


def test_written_values_match_the_solver_to_their_decimals(tmp_path: Path) -> None:
    # Independent of the report: FK of the written values of the straight line program stays on
    # the line y = 0, z = 50 mm (program frame) within the CLIK error plus rounding.
    out = tmp_path / "o.nc"
    convert(LINE, out, ConvertSettings.build())
    m = load_machine()
    vals = np.array([[axis_values(ln)[a] for a in AXES] for ln in motion_lines(out)])
    P, _ = m.fk_batch(m.from_output(vals))
    assert np.abs(P[:, 1]).max() < 1e-5 and np.abs(P[:, 2] - 0.05).max() < 1e-5
    assert P[:, 0].min() > -1e-5 and P[:, 0].max() < 1.5 + 1e-5


def test_outputs_get_ordinary_file_permissions(tmp_path: Path) -> None:
    import os

    out = tmp_path / "o.nc"
    convert(LINE, out, ConvertSettings.build(report=tmp_path / "r.json"))
    mask = os.umask(0)
    os.umask(mask)
    for p in (out, tmp_path / "r.json"):
        assert p.stat().st_mode & 0o777 == 0o666 & ~mask


def test_program_without_motion_and_folder_outputs_are_refused(tmp_path: Path) -> None:
    """convert writes a program without motion for one (tests/unit/inputs/test_no_motion.py); tune has nothing
    to tune on, and a program with motion does not verify against one."""
    src = tmp_path / "comments.nc"
    src.write_text("(only a comment)\nM30\n")
    runner = CliRunner()
    for args in (["tune", str(src), "--budget", "20"],
                 ["verify", str(ROOT / "tests" / "golden" / "line.joint.nc"), "--against", str(src)]):
        result = runner.invoke(main, args)
        assert result.exit_code == 2 and "no motion" in result.output, (args, result.output)
        assert "Traceback" not in result.output
    folder = tmp_path / "adir.nc"
    folder.mkdir()
    result = runner.invoke(main, ["convert", str(LINE), "-o", str(folder)])
    assert result.exit_code == 2 and "is a folder" in result.output
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_symlinks_are_written_through_and_devices_stay_devices(tmp_path: Path) -> None:
    import os
    import stat

    real = tmp_path / "real.nc"
    link = tmp_path / "link.nc"
    link.symlink_to(real)
    convert(LINE, link, ConvertSettings.build())
    assert link.is_symlink() and real.read_text().startswith("(redundpost")
    convert(LINE, Path(os.devnull), ConvertSettings.build())
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)


def test_sigterm_leaves_no_temporary_file(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    src = tmp_path / "long.nc"
    moves = "\n".join(f"G1 X{(i % 2) * 3000} Y{i % 7}" for i in range(200))
    src.write_text(f"G0 X0 Y0 Z50 A90 B0 C180\nG1 F6000\n{moves}\nM30\n")  # ~10 min of motion
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "redundpost.cli", "convert", str(src), "-o", str(out / "o.nc"),
                             "--csv", str(out / "o.csv"), "-q"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out.exists() and any(out.iterdir())) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)  # until the temporary outputs exist
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 128 + signal.SIGTERM
    assert "Traceback" not in proc.stderr.read()
    assert list(out.iterdir()) == []


def test_a_dwell_is_one_block_that_keeps_its_time(tmp_path: Path) -> None:
    src = tmp_path / "dwell.nc"
    src.write_text("G0 X0 Y0 Z50 A90 B0 C180\nG1 X10 F3000\nG4 P1234.5\nG1 X20\nM30\n")
    out = tmp_path / "o.nc"
    r = convert(src, out, ConvertSettings.build(report=tmp_path / "r.json"))
    lines = motion_lines(out)
    times = [60.0 / float(ln.rsplit("F", 1)[1]) for ln in lines[1:]]
    # the dwell is the one block of 1234.5 s (written F0.048602673 -> 1234.5000037 s)
    assert sum(1 for t in times if t > 1.0) == 1
    assert max(times) == pytest.approx(1234.5, abs=1e-5)
    # 10 mm at F3000 twice (0.2 s cruise each, plus ramps) and the dwell: far fewer blocks than samples
    assert len(lines) < r.report["samples"] - 300000
    assert sum(times) == pytest.approx(r.report["duration_s"], rel=1e-8)


def test_the_rail_is_the_prismatic_axis_wherever_it_stands(tmp_path: Path) -> None:
    # The same machine with E1 listed last: the report's rail_mm must still be E1's positions.
    m = load_machine()
    text = Path(m.toml_path).read_text().replace('urdf = "kr500-rail.urdf"', f'urdf = "{m.urdf_path}"')
    head, *axes = text.split("[[axes]]")
    moved = tmp_path / "moved.toml"
    moved.write_text(head + "[[axes]]" + "[[axes]]".join(axes[1:] + [axes[0].rstrip() + "\n"]))
    # auto, whose rail moves along the line (the planned one stands still on it)
    a = convert(LINE, tmp_path / "a.nc", ConvertSettings.build(rail="auto")).report["rail_mm"]
    b = convert(LINE, tmp_path / "b.nc", ConvertSettings.build(machine=moved, rail="auto")).report["rail_mm"]
    assert load_machine(moved).axes[-1].name == "E1"
    assert b == a and a["travel"] > 1000.0
