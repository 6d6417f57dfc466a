"""Start-up: what a plain ``redundpost convert`` imports.

The start-up time itself is measured by ``benchmarks/start.py``, not here; this checks the part
that is a yes/no property: a convert without ``--html`` imports none of plotly and the page code
(``--html`` only), scipy (``tune`` only), the process pool (``batch``, ``tune``) or numba (no longer a dependency: the kernels are the C library of
:mod:`redundpost.native`, so a plain convert loads no JIT compiler of any kind); and the Lark
parsers load from the per-user cache exactly as built.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

CHILD = """
import json, sys
from redundpost.cli import main
try:
    main(["convert", sys.argv[1], "-o", sys.argv[2]], standalone_mode=False)
except SystemExit as e:
    if e.code:
        raise
watch = json.loads(sys.argv[3])
print(json.dumps(sorted(m for m in sys.modules if any(m == w or m.startswith(w + ".") for w in watch))))
"""


def _convert(out: Path, watch: list[str], env: dict[str, str] | None = None) -> list[str]:
    """Convert samples/line.nc to ``out`` in a fresh process; the loaded modules among ``watch``
    and their submodules."""
    done = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / "samples" / "line.nc"), str(out),
                           json.dumps(watch)], capture_output=True, text=True, timeout=900, env=env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


OPTIONAL = ["scipy", "plotly", "numba", "llvmlite",
            "redundpost.quality.html", "redundpost.jobs.executor", "multiprocessing"]


def test_plain_convert_imports_no_optional_library_and_no_jit(tmp_path):
    assert _convert(tmp_path / "plain.nc", OPTIONAL) == []
    assert (tmp_path / "plain.nc").stat().st_size > 0


def test_a_plain_convert_imports_lark_only_to_fill_the_cache(tmp_path):
    """The compiled scanner reads plain blocks and the fast path's patterns come from the cache
    (named by the grammar and lark's version), so a second plain convert never imports lark (40 ms
    of start-up), writes the same bytes, and a damaged entry is built again."""
    env = dict(os.environ, REDUNDPOST_CACHE_DIR=str(tmp_path / "cache"))
    assert _convert(tmp_path / "first.nc", ["lark"], env) != []  # an empty cache: built with lark
    assert _convert(tmp_path / "second.nc", ["lark"], env) == []
    assert (tmp_path / "second.nc").read_bytes() == (tmp_path / "first.nc").read_bytes()
    entries = list((tmp_path / "cache" / "fastpath").glob("gcode-*.json"))
    assert len(entries) == 1
    entries[0].write_text('{"prefix": "(", "items": 3}')
    assert _convert(tmp_path / "third.nc", ["lark"], env) != []  # damaged: lark builds it again
    assert (tmp_path / "third.nc").read_bytes() == (tmp_path / "first.nc").read_bytes()
    assert _convert(tmp_path / "fourth.nc", ["lark"], env) == []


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
