"""Start-up: what a plain ``redundpost convert`` imports (issue 15).

The start-up time itself is measured by ``benchmarks/run_all.py``, not here; this checks the part
that is a yes/no property: a convert without ``--html`` imports neither plotly nor scipy.linalg
(numba probes for BLAS through ``scipy.linalg`` when its registries load; ``redundpost.jit``
answers that probe without scipy, see ``_load_registries_without_scipy``), and it still gives the
same joint program as a process that did import ``scipy.linalg`` first; a cached numba kernel loads
without numba's compiler registries.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys
{pre}
from redundpost.cli import main
try:
    main(["convert", sys.argv[1], "-o", sys.argv[2]], standalone_mode=False)
except SystemExit as e:
    if e.code:
        raise
watch = json.loads(sys.argv[3])
print(json.dumps(sorted(m for m in sys.modules if any(m == w or m.startswith(w + ".") for w in watch))))
"""


def _convert(out: Path, watch: list[str], pre: str = "", env: dict[str, str] | None = None) -> list[str]:
    """Convert samples/line.nc to ``out`` in a fresh process (``pre`` run first); the loaded modules
    among ``watch`` and their submodules."""
    done = subprocess.run([sys.executable, "-c", CHILD.format(pre=pre), str(ROOT / "samples" / "line.nc"), str(out),
                           json.dumps(watch)], capture_output=True, text=True, timeout=900, env=env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


OPTIONAL = ["scipy", "plotly"]


def test_plain_convert_imports_neither_plotly_nor_scipy_linalg(tmp_path):
    plain = _convert(tmp_path / "plain.nc", OPTIONAL)
    assert not [m for m in plain if m.startswith("plotly")], plain
    assert "scipy.linalg" not in plain, plain
    # the same conversion in a process where scipy.linalg (so numba's BLAS probe) is loaded first
    with_scipy = _convert(tmp_path / "scipy.nc", OPTIONAL, pre="import scipy.linalg")
    assert "scipy.linalg" in with_scipy
    assert (tmp_path / "plain.nc").read_bytes() == (tmp_path / "scipy.nc").read_bytes()


REGISTRIES = ["numba.np.arraymath", "numba.np.npyimpl"]

PROBE = """
import numpy as np
from redundpost.jit import kernel


@kernel
def weighted(x, w):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * w[i] + np.sin(x[i])
    return s
"""

KERNEL_CHILD = """
import json, sys
{pre}
sys.path.insert(0, sys.argv[1])
import numpy as np
import rp_probe_kernel
x = np.linspace(-3.0, 3.0, 101)
print(json.dumps([rp_probe_kernel.weighted(x, x[::-1].copy()).hex(),
                  sorted(m for m in sys.modules if any(m == w or m.startswith(w + ".") for w in sys.argv[2:]))]))
"""


def _warm(folder: Path, cache: Path, pre: str = "") -> tuple[str, list[str]]:
    """A fresh process calling a kernel of redundpost.jit (module in ``folder``, cached in ``cache``):
    its result (float hex) and the registries among REGISTRIES it imported."""
    done = subprocess.run([sys.executable, "-c", KERNEL_CHILD.format(pre=pre), str(folder), *REGISTRIES],
                          capture_output=True, text=True, timeout=900,
                          env=dict(os.environ, REDUNDPOST_CACHE_DIR=str(cache)))
    assert done.returncode == 0, done.stderr
    value, modules = json.loads(done.stdout.strip().splitlines()[-1])
    return value, modules


def test_cached_kernels_load_without_numbas_compiler_registries(tmp_path):
    """A run with a warm cache loads a redundpost.jit kernel's machine code without importing
    numba's implementation registries (only compiling needs them, ~0.3 s); the first run (empty
    cache: it compiles) and a run that refreshed numba's whole compiler context before loading
    compute the same bits. A kernel of its own: the solver's kernels are C now (a convert of
    line.nc compiles no numba kernel), and the other numba kernels are being ported too; this
    test goes with redundpost/jit.py."""
    folder, cache = tmp_path / "probe", tmp_path / "cache"
    folder.mkdir()
    (folder / "rp_probe_kernel.py").write_text(PROBE)
    value, compiled = _warm(folder, cache)
    assert "numba.np.arraymath" in compiled  # compiling needs the registries
    assert list(cache.rglob("*.nbi"))  # and cached it in the user's cache folder
    loaded_value, loaded = _warm(folder, cache)
    assert loaded == [], loaded
    refreshed_value, refreshed = _warm(folder, cache, pre="from numba.core.registry import cpu_target\n"
                                                            "cpu_target.target_context.refresh()")
    assert "numba.np.arraymath" in refreshed
    assert loaded_value == value and refreshed_value == value


PARSE = """
import json, sys
from redundpost.inputs.rs274 import parser
from redundpost.dialects import rs274_named
lines = open(sys.argv[1], encoding="utf-8").read().splitlines()
joint = open(sys.argv[2], encoding="utf-8").read().splitlines()
blocks = [repr(parser.parse_line(t, i + 1)) for i, t in enumerate(lines)]
def plain(node):  # the rule name as text (a built parser names rules by Token, a loaded one by str)
    if hasattr(node, "children"):
        return [str(node.data), [plain(c) for c in node.children]]
    return [node.type, str(node), node.line, node.column]
trees = [plain(rs274_named._lark().parse(t)) for t in joint]
print(json.dumps([blocks, trees]))
"""


def test_parsers_from_the_cache_parse_as_built_ones(tmp_path):
    """Lark's parsers are built once per user and cached (redundpost.cachedir): loaded from the
    cache, or rebuilt over a damaged cache file, they parse every line as a freshly built one."""
    cache = tmp_path / "cache"
    env = dict(os.environ, REDUNDPOST_CACHE_DIR=str(cache))
    src, joint = ROOT / "samples" / "wing-edge.nc", ROOT / "tests" / "golden" / "line.joint.nc"

    def parse() -> list:
        done = subprocess.run([sys.executable, "-c", PARSE, str(src), str(joint)], capture_output=True, text=True,
                              timeout=600, env=env)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout.strip().splitlines()[-1])

    built = parse()
    files = sorted(cache.glob("lark-*/*.lark"))
    assert [f.name.split("-")[0] for f in files] == ["gcode", "joint"]
    assert parse() == built
    for f in files:
        f.write_bytes(f.read_bytes()[:100])  # a damaged (half-written) cache file
    assert parse() == built
    assert len(built[0]) > 100 and len(built[1]) > 100
