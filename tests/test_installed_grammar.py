"""The grammar ships as package data: parse a line from a wheel installed in a fresh venv."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = (
    "import redundpost, redundpost.gcode.parser as p\n"
    "assert 'site-packages' in redundpost.__file__ or 'build_lib' in redundpost.__file__, redundpost.__file__\n"
    "b = p.parse_line('G0 X+1.5', 1)\n"
    "l = p._lark().parse('g1 y2')\n"
    "print(b.words[1].value, l.words[1].value)\n"
)


def test_grammar_found_from_installed_wheel(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO)],
        capture_output=True, text=True, cwd=tmp_path)
    built = list(wheels.glob("redundpost-*.whl"))
    if build.returncode != 0 or not built:
        build_lib_fallback(tmp_path)
        return
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(built[0])],
                   check=True, capture_output=True, cwd=tmp_path)
    run = subprocess.run([str(python), "-c", SCRIPT], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1.5", "2.0"]


def build_lib_fallback(tmp_path: Path) -> None:
    """Where no wheel can be built (pip wheel needs its build backend from the package index):
    let setuptools lay out the installed tree (package_dir and package_data applied as for a
    wheel) and import from it alone, outside the repo."""
    lib = tmp_path / "build_lib"
    done = subprocess.run([sys.executable, "-c", "from setuptools import setup; setup()", "build_py",
                           "--build-lib", str(lib)], capture_output=True, text=True, cwd=REPO)
    if done.returncode != 0:
        pytest.skip(f"cannot build the package here: {done.stderr[-300:]}")
    env = {"PYTHONPATH": str(lib), "PATH": "/usr/bin:/bin"}
    run = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1.5", "2.0"]
