"""The reference LinuxCNC harness's TCP comparison (shared/tools/linuxcnc/tcp_dev.py) runs against
this package: it imports ``redundpost.machine.load_machine`` and uses the machine's FK.

An executed trajectory equal to the planned one must measure zero deviation; one whose rail stands
1 mm further along over the whole run, on a plan that moves the rail only, stays on the planned
line (the TCP moves along the rail direction, the same line) except past its end, where the
harness's nearest-point search sees exactly the 1 mm overshoot: max deviation 1 mm.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HARNESS = Path(__file__).resolve().parents[3] / "shared" / "tools" / "linuxcnc" / "tcp_dev.py"
AXES = ["E1_mm", "A1_deg", "A2_deg", "A3_deg", "A4_deg", "A5_deg", "A6_deg"]


def _run(tmp_path: Path, planned: np.ndarray, executed: np.ndarray) -> dict:
    t = np.arange(len(planned)) * 0.004
    csv = tmp_path / "planned.csv"
    csv.write_text("t_s," + ",".join(AXES) + "\n" + "\n".join(
        f"{ti:.6f}," + ",".join(f"{v:.6f}" for v in row) for ti, row in zip(t, planned)) + "\n")
    rows = np.zeros((len(executed), 10))
    rows[:, 1:8] = executed
    rows[:, 9] = 2  # motion type: feed
    samples = tmp_path / "samples.txt"
    np.savetxt(samples, rows, fmt="%.6f")
    out = subprocess.run([sys.executable, str(HARNESS), str(samples), str(csv)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.skipif(not HARNESS.is_file(), reason=f"the shared harness is not here ({HARNESS})")
def test_tcp_dev_of_the_reference_harness_runs_on_this_package(tmp_path: Path) -> None:
    posture = np.array([0.0, 90.0, -52.05508, 95.94, 0.0, 46.11508, 0.0])
    planned = np.repeat(posture[None], 200, axis=0)
    planned[:, 0] = np.linspace(500.0, 700.0, 200)  # the rail only: 200 mm along its axis
    same = _run(tmp_path, planned, planned)
    assert same["tcp_dev_max_mm"] <= 1e-9 and same["tcp_ori_dev_max_deg"] <= 1e-5, same
    shifted = planned.copy()
    shifted[:, 0] += 1.0
    moved = _run(tmp_path, planned, shifted)
    assert abs(moved["tcp_dev_max_mm"] - 1.0) <= 1e-6, moved
