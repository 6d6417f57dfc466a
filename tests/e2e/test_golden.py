"""Golden files (the LinuxCNC interpreter-test pattern): each sample program (``samples/*.nc``, and the
cutter-location samples ``*.apt`` ``*.cls``) in, its expected joint program and report beside it,
diffed byte for byte. Regenerate: ``python tests/golden/regenerate.py``.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import pytest

from redundpost.jobs.convert import ConvertSettings, convert

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden"
SAMPLES = sorted((ROOT / "samples").glob("*.nc"))
CL_SAMPLES = sorted([*(ROOT / "samples").glob("*.apt"), *(ROOT / "samples").glob("*.cls")])
"""The cutter-location samples (APT, NX CLSF), read as detected; their golden files are named by stem
as the G-code samples' are (the stems differ from theirs)."""


@pytest.mark.parametrize("src", SAMPLES + CL_SAMPLES, ids=[p.stem for p in SAMPLES + CL_SAMPLES])
def test_sample_matches_its_golden_files(src: Path, tmp_path: Path) -> None:
    out, report = tmp_path / f"{src.stem}.joint.nc", tmp_path / f"{src.stem}.report.json"
    convert(src, out, ConvertSettings.build(report=report))
    for got, name in ((out, f"{src.stem}.joint.nc"), (report, f"{src.stem}.report.json")):
        want = GOLDEN / name
        assert want.exists(), f"missing golden file {name}: run python tests/golden/regenerate.py"
        if got.read_bytes() != want.read_bytes():
            diff = difflib.unified_diff(want.read_text().splitlines(), got.read_text().splitlines(),
                                        str(want), str(got), n=1, lineterm="")
            pytest.fail(f"{name} differs from its golden file:\n" + "\n".join(list(diff)[:40]))


def test_every_sample_has_golden_files() -> None:
    names = {p.name for p in GOLDEN.iterdir()}
    assert len({p.stem for p in SAMPLES + CL_SAMPLES}) == len(SAMPLES + CL_SAMPLES)
    for src in SAMPLES + CL_SAMPLES:
        assert {f"{src.stem}.joint.nc", f"{src.stem}.report.json"} <= names
