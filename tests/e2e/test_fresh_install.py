"""The package as a user gets it: a wheel installed into a fresh venv, run from another folder.

The venv is made without ``--system-site-packages`` (that flag gives the *base* interpreter's
packages, which on a fresh machine are none); the test interpreter's dependency folders are listed in
a ``.pth`` file instead, so the installed wheel finds pinocchio, numba and lark exactly as this test
run has them, while ``redundpost`` itself can only come from the wheel.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

SCRIPT = (
    "import redundpost, redundpost.inputs.rs274.parser as p\n"
    "print(redundpost.__file__)\n"
    "b = p.parse_line('G0 X+1.5', 1)\n"
    "l = p._lark().parse('g1 y2')\n"
    "print(b.words[1].value, l.words[1].value)\n"
)


def _dependency_paths() -> list[str]:
    """sys.path entries of this interpreter that hold installed packages (site-packages folders,
    wherever the venv lies: CI's is inside the checkout); the checkout itself is never one."""
    keep = []
    for entry in sys.path:
        p = Path(entry or ".").resolve()
        if p.is_dir() and "site-packages" in p.parts:
            keep.append(str(p))
    return keep


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("fresh")
    wheels = tmp / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
         str(wheels), str(REPO)], capture_output=True, text=True, cwd=tmp)
    built = list(wheels.glob("redundpost-*.whl"))
    if build.returncode != 0 or not built:
        pytest.skip(f"cannot build a wheel here (setuptools/wheel missing?): {build.stderr[-300:]}")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = next((venv / "lib").glob("python*/site-packages"))
    (site / "_test_dependencies.pth").write_text("\n".join(_dependency_paths()) + "\n")
    # install the wheel's files with this interpreter's pip into the new venv's site-packages
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                    str(built[0])], check=True, capture_output=True, cwd=tmp)
    return venv


def _run(venv: Path, args: list[str], cwd: Path, cache: str) -> subprocess.CompletedProcess[str]:
    env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(cwd), "REDUNDPOST_CACHE_DIR": cache}
    return subprocess.run([str(venv / "bin" / "python"), *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=300)


def test_grammar_found_from_installed_wheel(installed: Path, tmp_path: Path) -> None:
    run = _run(installed, ["-c", SCRIPT], tmp_path, str(tmp_path / "cache"))
    assert run.returncode == 0, run.stderr
    where, *values = run.stdout.split()
    assert str(installed) in where  # the wheel's copy, not the checkout
    assert values == ["1.5", "2.0"]


def _compiled_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")]


def test_convert_from_another_folder_caches_outside_the_install(installed: Path, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cli = ["-m", "redundpost.cli"]
    version = _run(installed, [*cli, "--version"], tmp_path, str(cache))
    assert version.returncode == 0 and "redundpost" in version.stdout, version.stderr
    src = REPO / "samples" / "line.nc"
    run = _run(installed, [*cli, "convert", str(src), "-o", "out.nc", "-q"], tmp_path, str(cache))
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "out.nc").read_text().startswith("(redundpost")
    site = next((installed / "lib").glob("python*/site-packages"))
    assert _compiled_files(site / "redundpost") == []
    assert list(cache.glob("lark-*/*.lark"))  # the parsers were cached where the user's cache lives
    assert list((site / "redundpost").glob("_native*"))  # the C kernels came built in the wheel


def test_unwritable_cache_folder_only_costs_time(installed: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    src = REPO / "samples" / "line.nc"
    run = _run(installed, ["-m", "redundpost.cli", "convert", str(src), "-o", "out.nc", "-q"],
               tmp_path, str(blocker / "cache"))  # cannot be created: its parent is a file
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    site = next((installed / "lib").glob("python*/site-packages"))
    assert _compiled_files(site / "redundpost") == []


def test_wheel_carries_every_package_of_the_checkout(installed: Path, tmp_path: Path) -> None:
    """Every folder of the checkout with an ``__init__.py`` is importable from the installed wheel
    (a package missing from pyproject's list would be silently left out of it)."""
    names = sorted(".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "redundpost").rglob("__init__.py"))
    script = "import importlib, sys\nfor n in sys.argv[1:]:\n    importlib.import_module(n)\nprint('ok')"
    run = _run(installed, ["-c", script, *names], tmp_path, str(tmp_path / "cache"))
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-500:]
    assert "redundpost.inputs.clsf" in names
