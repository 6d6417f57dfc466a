"""Every output dialect: the registry, a write-then-read round trip, and verify on a converted sample."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from redundpost import dialects
from redundpost.dialects.base import JointBlock, PassThrough, ProgramInfo, SiblingFiles
from redundpost.errors import UsageError
from redundpost.jobs.convert import ConvertSettings, convert
from redundpost.machine.model import load_machine
from redundpost.program import Event
from redundpost.quality.verify import verify

SAMPLES = Path(__file__).resolve().parents[3] / "samples"
INFO = ProgramInfo(version="0.0", source="x.nc", machine="kr500-rail", ipo_s=0.004,
                   gains=(("K_x", 100.0),), mode="clik", orientation_error="rotvec", nullspace_gain=2.0,
                   density="every 1 IPO samples")


class _Folder(SiblingFiles):
    """Files beside ``target``, written at once (the round trip needs no pending outputs)."""

    def __init__(self, target: Path) -> None:
        self.target = target
        self.open_files: list = []

    def open(self, name: str):
        fh = open(self.target.parent / name, "w", encoding="utf-8", newline="")
        self.open_files.append(fh)
        return fh


@pytest.fixture(scope="module")
def machine():
    return load_machine("kr500-rail")


def test_registry_knows_its_dialects_and_refuses_others():
    assert dialects.DEFAULT in dialects.names()
    for name in dialects.names():
        assert dialects.get(name).name == name
    assert {"rs274-named", "linuxcnc", "krl"} <= set(dialects.names())
    with pytest.raises(UsageError, match="unknown dialect 'sinumerik'.*known: rs274-named"):
        dialects.get("sinumerik")


@pytest.mark.parametrize("name", dialects.names())
def test_write_then_read_gives_the_values_within_the_written_precision(name, machine, tmp_path):
    """Random postures written and read back: equal to within half the last written digit
    (0.5e-4 mm, 0.5e-5 deg), block times 60 / F equal to the written dt within F's rounding."""
    d = dialects.get(name)
    rng = np.random.default_rng(7)
    lo = np.array([a.lower * a.scale for a in machine.axes])
    hi = np.array([a.upper * a.scale for a in machine.axes])
    values = lo + (hi - lo) * rng.random((50, len(machine.axes)))
    dts = np.concatenate([[0.0], rng.uniform(0.0005, 2.0, 49)])
    path = tmp_path / f"P{d.suffix}"
    folder = _Folder(path)
    with open(path, "w", encoding="utf-8", newline="") as out:
        w = d.writer(out, machine, INFO, folder)
        w.events([Event("T", "T1", 3), Event("M", "M6", 3), Event("comment", "router (D10)", 3)])
        written = w.blocks(values, dts)
        w.events([Event("M", "M5", 9)])
        w.finish()
    for fh in folder.open_files:
        fh.close()
    items = list(d.read_items(path, machine))
    blocks = [b for b in items if isinstance(b, JointBlock)]
    assert len(blocks) == 50
    half = np.array([0.5e-4 if a.kind == "prismatic" else 0.5e-5 for a in machine.axes])
    got = np.stack([b.values for b in blocks])
    assert np.all(np.abs(got - values) <= half * (1 + 1e-9))
    assert np.array_equal(got, written)
    assert blocks[0].kind == "G0" and all(b.kind == "G1" for b in blocks[1:])
    times = np.array([b.time_s for b in blocks[1:]])
    if name == "krl":  # PART: 6 decimals of percent of the block time, largest remainder (one block)
        assert np.allclose(times, dts[1:], rtol=0, atol=1e-8 * math.fsum(dts) + 0.5e-6)  # one unit of PART, END to 6 decimals
        assert math.fsum(times) == pytest.approx(math.fsum(dts), abs=0.5e-6)
    else:  # F = 60 / dt to about 8 significant digits
        assert np.allclose(times, dts[1:], rtol=1e-7, atol=0)
    words = [w for i in items if isinstance(i, PassThrough) for w in i.words]
    assert words[:3] == ["T1", "M6", "M5"]
    header = d.read_header(path)
    assert header["machine"] == "kr500-rail" and header["ipo"] == "0.004 s"
    assert dialects.detect(path).name == name


@pytest.mark.parametrize("name", dialects.names())
def test_converted_sample_verifies_in_every_dialect(name, machine, tmp_path):
    out = tmp_path / f"LINE{dialects.get(name).suffix}"
    result = convert(SAMPLES / "line.nc", out, ConvertSettings.build(machine, dialect=name))
    assert result.ok, result.problems
    checked = verify(out, SAMPLES / "line.nc", machine)  # the dialect detected from the header
    assert checked.passed, checked.line()
    assert checked.blocks == result.report["emitted"]["blocks"]
    named = verify(out, SAMPLES / "line.nc", machine, dialect=name)
    assert named.passed and named.blocks == checked.blocks


def _block_times(path: Path, name: str, machine) -> np.ndarray:
    return np.array([b.time_s for b in dialects.get(name).read_blocks(path, machine) if b.time_s is not None])


def test_dense_form_merges_blocks_shorter_than_the_minimum(machine, tmp_path):
    """--every 1 stays one block per IPO sample; the sub-millisecond blocks that end programmed
    blocks (the wing has over a hundred) are merged where the tolerance allows, whatever the
    minimum asked for (never below one IPO cycle), and the merged program still passes verify
    (path, every block end reached, planned time). A minimum of 5 ms merges more."""
    src = SAMPLES / "wing-edge.nc"
    plain, merged = tmp_path / "plain.ngc", tmp_path / "merged.ngc"
    r0 = convert(src, plain, ConvertSettings.build(machine, dialect="linuxcnc", every=1, min_block_s=0.0))
    r1 = convert(src, merged, ConvertSettings.build(machine, dialect="linuxcnc", every=1, min_block_s=0.005))
    assert r0.ok and r1.ok, (r0.problems, r1.problems)
    t0, t1 = _block_times(plain, "linuxcnc", machine), _block_times(merged, "linuxcnc", machine)
    samples = r0.report["samples"]
    assert samples - 1 - 1000 < len(t0) < samples - 100  # dense, but over a hundred short ones merged
    assert np.count_nonzero(t0 < 0.004 - 0.5e-6) < 10  # a handful shorter than the 4 ms cycle stay
    assert np.count_nonzero(t1 < 0.005 - 0.5e-6) < len(t1) / 100 and len(t1) < len(t0)
    assert math.fsum(t1) == pytest.approx(math.fsum(t0), rel=1e-9)  # same planned time
    checked = verify(merged, src, machine)
    assert checked.passed, checked.line()
