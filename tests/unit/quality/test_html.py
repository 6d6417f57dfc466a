"""The visual report: the decimating trace, the page's data, and the page in a real browser.

Expected poses come from the URDF by hand: the rail runs along world +x from the origin, A1's
origin sits 1045 mm above the carriage, the workpiece frame is the world shifted by
(1000, -2000, 600) mm, so the wing's start pose X-40 Y0 Z80 is world (960, -2000, 680) mm and its
final pose X6000 Y0 Z80 is world (7000, -2000, 680) mm.

The browser tests open the page in headless Chromium (Debian ``chromium`` with its matching
``chromium-driver``) through selenium's WebDriver: the driver is the one built for that very
browser, so no protocol client has to track Chromium's DevTools versions, and it gives the
console log (JavaScript errors) and screenshots; they skip, saying why, where either is missing.
"""

from __future__ import annotations

import base64
import io
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from redundpost.cli import main
from redundpost.machine.model import load_machine
from redundpost.quality.trace import Recording, Trace

ROOT = Path(__file__).resolve().parents[3]
WING = ROOT / "samples" / "wing-edge.nc"
LINE = ROOT / "samples" / "line.nc"
START_WORLD = np.array([960.0, -2000.0, 680.0])  # mm, see the module docstring
FINAL_WORLD = np.array([7000.0, -2000.0, 680.0])


# --- the trace -------------------------------------------------------------------------------

COLS = {"t": (0, "first"), "e": (0, "max"), "s": (0, "absmax"), "p": (2, "at:e"), "q": (3, "first")}


def _rows(x: np.ndarray) -> dict[str, np.ndarray]:
    return {"t": x, "e": np.sin(0.37 * x) ** 2 + 1e-3 * x, "s": np.cos(0.21 * x) * x,
            "p": np.stack([x, -2 * x], axis=1), "q": np.stack([x, x + 1, x + 2], axis=1)}


def _feed(x: np.ndarray, cuts: list[int], budget: int) -> Trace:
    tr = Trace(COLS, budget)
    for a, b in zip([0] + cuts, cuts + [len(x)]):
        tr.add(**{k: v[a:b] for k, v in _rows(x).items()})
    return tr


@pytest.mark.parametrize("n", [1, 7, 16, 17, 1000, 4097])
def test_trace_buckets_equal_a_direct_reduction_of_the_rows(n: int) -> None:
    budget = 16
    x = np.arange(n, dtype=float)
    tr = _feed(x, [n // 3, n // 3 + 1, (2 * n) // 3] if n > 3 else [], budget)
    # The stride is the smallest power of two that leaves fewer than `budget` full buckets.
    s = 1
    while n // s >= budget:
        s *= 2
    assert tr.stride == s
    full = (n // s) * s
    r = _rows(x)
    g = lambda v: v[:full].reshape((n // s, s) + v.shape[1:])  # noqa: E731
    want_t = r["t"][:full:s]
    want_e = g(r["e"]).max(axis=1)
    sg = g(r["s"])
    want_s = sg[np.arange(len(sg)), np.argmax(np.abs(sg), axis=1)]
    want_p = g(r["p"])[np.arange(n // s), np.argmax(g(r["e"]), axis=1)]
    rest = n - full
    if rest > 1:  # the partial bucket without the last row
        part = slice(full, n - 1)
        want_t = np.append(want_t, r["t"][full])
        want_e = np.append(want_e, r["e"][part].max())
        want_s = np.append(want_s, r["s"][part][np.argmax(np.abs(r["s"][part]))])
        want_p = np.vstack([want_p, r["p"][part][np.argmax(r["e"][part])]])
    if rest or s > 1:  # the last row on its own
        want_t = np.append(want_t, r["t"][-1])
        want_e = np.append(want_e, r["e"][-1])
        want_s = np.append(want_s, r["s"][-1])
        want_p = np.vstack([want_p, r["p"][-1]])
    got = tr.arrays()
    np.testing.assert_array_equal(got["t"], want_t)
    np.testing.assert_array_equal(got["e"], want_e)
    np.testing.assert_array_equal(got["s"], want_s)
    np.testing.assert_array_equal(got["p"], want_p.reshape(-1, 2))
    assert got["t"][-1] == n - 1  # the display ends at the final row
    assert got["e"].max() == r["e"].max()  # the peak is never decimated away


def test_trace_does_not_depend_on_the_chunk_sizes() -> None:
    x = np.arange(5000, dtype=float)
    a = _feed(x, [], 64).arrays()
    b = _feed(x, [1, 2, 3, 700, 701, 2999, 4998], 64).arrays()
    for k in COLS:
        np.testing.assert_array_equal(a[k], b[k])


def test_trace_memory_stays_within_its_budget() -> None:
    tr = Trace(COLS, 256)
    for k in range(200):
        tr.add(**_rows(np.arange(k * 5000, (k + 1) * 5000, dtype=float)))
    assert tr.rows == 1_000_000
    assert 128 <= tr.count < 256 and tr.stride == 4096
    assert all(len(v) == 256 for v in tr._buf.values())  # preallocated once, never grown
    assert "1,000,000 decimated to" in tr.describe()


# --- the page's data ---------------------------------------------------------------------------

plotly = pytest.importorskip("plotly", reason="plotly missing (the html extra): pip install -e '.[test]'")


def page_data(path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script id="report-data" type="application/json">(.*?)</script>', text, re.S)
    assert m, "no report data in the page"
    return json.loads(m.group(1).replace("<\\/", "</"))


def frames(data: dict) -> np.ndarray:
    a = data["anim"]
    pts = np.frombuffer(base64.b64decode(a["pts"]), dtype="<f4").astype(float)
    return pts.reshape(a["n"], a["points"], 3)


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The wing converted with --html, verified with --html, and a tampered copy verified."""
    d = tmp_path_factory.mktemp("html")
    out = {"joint": d / "wing.joint.nc", "convert": d / "wing.html", "verify": d / "verify.html",
           "bad": d / "bad.joint.nc", "verify_bad": d / "verify-bad.html", "dir": d}
    r = CliRunner().invoke(main, ["convert", str(WING), "-o", str(out["joint"]), "--report", str(d / "w.json"),
                                  "--html", str(out["convert"]), "-q"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["verify", str(out["joint"]), "--against", str(WING), "--html", str(out["verify"])])
    assert r.exit_code == 0, r.output
    # A2 + 0.01 deg on three blocks: the TCP moves ~0.5 mm (2.8 m lever): those lines fail.
    lines = out["joint"].read_text().splitlines()
    motion = [i for i, ln in enumerate(lines) if re.match(r"N\d+ G1 ", ln)]
    tampered = [motion[5000], motion[5001], motion[12000]]
    for i in tampered:
        lines[i] = re.sub(r"A2=(-?\d+\.\d+)", lambda m: f"A2={float(m.group(1)) + 0.01:.5f}", lines[i])
    out["bad"].write_text("\n".join(lines) + "\n")
    out["tampered"] = [i + 1 for i in tampered]  # 1-based file lines
    # a midpoint carries the line of the block ending its move: the one after a tampered block fails too
    out["failing"] = sorted(set(out["tampered"]) | {motion[motion.index(i) + 1] + 1 for i in tampered})
    # poses: each tampered block and the two midpoints beside it, the two neighbours sharing one
    out["failing_poses"] = 3 + 2 + 3
    r = CliRunner().invoke(main, ["verify", str(out["bad"]), "--against", str(WING), "--html",
                                  str(out["verify_bad"])])
    assert r.exit_code == 1, r.output
    return out


def test_convert_page_shows_the_machine_at_the_programmed_start_and_final_pose(pages) -> None:
    data = page_data(pages["convert"])
    pts = frames(data)
    joint = [ln for ln in pages["joint"].read_text().splitlines() if re.match(r"N\d+ G[01] ", ln)]
    e1_first = float(re.search(r"E1=(-?\d+\.\d+)", joint[0]).group(1))
    # frame 0: carriage on the rail at E1, A1's origin 1045 mm above it, the TCP at the start pose
    np.testing.assert_allclose(pts[0, 0], [e1_first, 0.0, 0.0], atol=1e-3)
    np.testing.assert_allclose(pts[0, 1], [e1_first, 0.0, 1045.0], atol=1e-3)
    np.testing.assert_allclose(pts[0, -1], START_WORLD, atol=0.01)
    np.testing.assert_allclose(pts[-1, -1], FINAL_WORLD, atol=0.01)
    # the tool is the 350 mm from the last joint origin (the flange) to the TCP
    assert np.linalg.norm(pts[:, -1] - pts[:, -2], axis=1) == pytest.approx(350.0, abs=1e-3)
    report = json.loads((pages["dir"] / "w.json").read_text())
    t = np.frombuffer(base64.b64decode(data["anim"]["t"]), dtype="<f4")
    assert t[0] == 0.0 and t[-1] == pytest.approx(report["duration_s"], rel=1e-6)


def test_convert_page_states_the_numbers_the_header_and_the_decimation(pages) -> None:
    text = pages["convert"].read_text(encoding="utf-8")
    report = json.loads((pages["dir"] / "w.json").read_text())
    assert '<span class="verdict ok" id="verdict">OK</span>' in text
    assert f"{report['samples']:,} / {report['duration_s']:.3f} s" in text
    assert "(source: wing-edge.nc)" in text and "(machine: kr500-rail)" in text  # the header as written
    note = re.search(r'id="decimation">([^<]*)<', text).group(1)
    assert note.startswith(f"IPO samples: {report['samples']:,} decimated to ")


def test_page_is_self_contained_and_deterministic(pages, tmp_path: Path) -> None:
    text = pages["convert"].read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", text) and "<link" not in text and "<img" not in text
    again = tmp_path / "again.html"
    r = CliRunner().invoke(main, ["convert", str(WING), "-o", str(tmp_path / "j.nc"), "--html", str(again), "-q"])
    assert r.exit_code == 0, r.output
    assert again.read_bytes() == pages["convert"].read_bytes()


def test_verify_page_lists_the_tampered_lines(pages) -> None:
    text = pages["verify_bad"].read_text(encoding="utf-8")
    assert '<span class="verdict fail" id="verdict">FAIL</span>' in text
    rows = re.findall(r"<tr><td>(\d+)</td><td>(\d+)</td><td>([0-9.]+)</td><td>([0-9.e+-]+)</td>", text)
    assert sorted({int(r[0]) for r in rows}) == pages["failing"]
    assert len(rows) == pages["failing_poses"]
    assert all(float(r[3]) > 0.1 for r in rows if int(r[0]) in pages["tampered"])
    assert f"poses over tolerance ({len(rows)})" in text
    good = pages["verify"].read_text(encoding="utf-8")
    assert '<span class="verdict ok" id="verdict">PASS</span>' in good
    assert "<h2>poses over tolerance</h2><p>none</p>" in good


def _failing(path: Path, joint: bool) -> list[tuple[int, str]]:
    """(source line, position mm as shown) of the page's table of poses over tolerance."""
    cell = r"<td>([^<]*)</td>"
    rows = re.findall("<tr>" + cell * (5 if joint else 4) + "</tr>", path.read_text(encoding="utf-8"))
    return sorted((int(r[1 if joint else 0]), r[3 if joint else 2]) for r in rows)


def test_a_failed_conversion_lists_the_same_poses_as_verify(tmp_path: Path) -> None:
    """--every 200 leaves chords off the path (the verdict fails): convert's page (its emitted
    check) and verify's page (its own path check) of the same program list the same poses."""
    out, page, vpage = tmp_path / "w.nc", tmp_path / "c.html", tmp_path / "v.html"
    r = CliRunner().invoke(main, ["convert", str(WING), "-o", str(out), "--every", "200", "--report",
                                  str(tmp_path / "r.json"), "--html", str(page), "-q"])
    assert r.exit_code == 1, r.output
    r = CliRunner().invoke(main, ["verify", str(out), "--against", str(WING), "--html", str(vpage)])
    assert r.exit_code == 1, r.output
    text = page.read_text(encoding="utf-8")
    assert '<span class="verdict fail" id="verdict">FAIL</span>' in text
    assert "emitted position deviation" in text  # the verdict's problem, stated at the top
    conv, ver = _failing(page, False), _failing(vpage, True)
    assert conv and conv == ver
    report = json.loads((tmp_path / "r.json").read_text())
    worst = max(conv, key=lambda r: float(r[1]))
    assert worst == (report["emitted"]["position_dev_max_line"], f"{report['emitted']['position_dev_mm_max']:.4g}")


def test_page_of_a_500k_sample_program_stays_under_10_mb(pages) -> None:
    """The trace of 522,005 samples (a long program's size) rendered as a
    page: decimated to at most 8192 buckets, the file under 10 MB."""
    from redundpost.quality import html

    m = load_machine()
    tr = html.convert_trace(m)
    n, chunk = 522_005, 8192
    home = m.q_home
    for a in range(0, n, chunk):
        k = np.arange(a, min(n, a + chunk))
        t = k * 0.004
        q = np.tile(home, (len(k), 1))
        q[:, 0] = 1.0 + 6.0 * (0.5 - 0.5 * np.cos(t / 300.0))
        q[:, 2] += 0.2 * np.sin(t / 7.0)
        p = np.stack([t, 0 * t, 0 * t], axis=1) * 1e-3
        e = 1e-5 * np.stack([np.sin(t), np.cos(t), np.sin(3 * t)], axis=1)
        tr.add(t=t, line=10 + k // 60, q=q, p=p, v=np.full(len(k), 0.1), err=np.linalg.norm(e, axis=1),
               ang=0 * t, e=e, vdot_meas=-e[:, 0] ** 2, vdot_model=-e[:, 1] ** 2, pw=p, lw=10 + k // 60, tw=t)
    report = json.loads((pages["dir"] / "w.json").read_text())  # a real report for the numbers at the top
    poses = html.verify_trace(m)
    for a in range(0, 2 * n, chunk):  # one block per sample: as many midpoints
        k = np.arange(a, min(2 * n - 1, a + chunk))
        t = k * 0.002
        p = np.stack([t, 0 * t, 0 * t], axis=1) * 1e-3
        q = np.tile(home, (len(k), 1))
        poses.add(t=t, line=k, src=k, q=q, p=p, err=np.abs(np.sin(t)) * 1e-3, ang=0 * t, pw=p, lw=k, sw=k, tw=t)
    buf = io.StringIO()
    html.write_html(buf, m, html.convert_page(report, "long.nc"), Recording(tr, ["(header)"], poses), "convert",
                    0.01, 0.01, {})
    size = len(buf.getvalue().encode("utf-8"))
    assert size < 10_000_000, size
    assert "IPO samples: 522,005 decimated to" in buf.getvalue()
    assert "written poses (blocks and midpoints): 1,044,009 decimated to" in buf.getvalue()
    assert tr.count <= html.BUDGET


def test_missing_plotly_is_a_clear_error_exit_2_and_writes_nothing(tmp_path: Path) -> None:
    code = ("import sys; sys.modules['plotly'] = None\n"  # what an install without the extra sees
            "from redundpost.cli import main\n"
            "sys.argv = ['redundpost'] + sys.argv[1:]\nmain()\n")
    out = tmp_path / "line.joint.nc"
    for args in (["convert", str(LINE), "-o", str(out), "--html", str(tmp_path / "r.html"), "-q"],
                 ["verify", str(ROOT / "tests" / "golden" / "line.joint.nc"), "--against", str(LINE),
                  "--html", str(tmp_path / "v.html")]):
        r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert "--html needs plotly: pip install 'redundpost[html]'" in r.stderr
        assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


# --- in a real browser -------------------------------------------------------------------------

BROWSER_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 # no GPU in CI: WebGL (plotly's 3D scene) runs on Chromium's software renderer
                 "--enable-unsafe-swiftshader", "--window-size=1400,4400"]


@pytest.fixture(scope="module")
def browser():
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.skip("headless Chromium is not installed (Debian packages chromium and chromium-driver; "
                    ".ci/run installs them): the page is not opened in a browser")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium missing: pip install -e '.[test]'")
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="redundpost-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for flag in BROWSER_FLAGS + [f"--user-data-dir={profile}"]:
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(driver), options=opts)
    drv.set_page_load_timeout(120)
    try:
        yield drv
    finally:
        drv.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _open(drv, path: Path) -> list[dict]:
    """Load a page and wait until its script has run; returns the console entries logged."""
    drv.get(path.as_uri())
    deadline = time.monotonic() + 120
    while drv.execute_script("return document.body && document.body.getAttribute('data-ready')") != "1":
        assert time.monotonic() < deadline, "the page's script never finished"
        time.sleep(0.2)
    time.sleep(1.0)  # WebGL draws on the next animation frames
    return drv.get_log("browser")


def _open_again_if_left(drv, path: Path) -> None:
    """The module's browser may show another page (tests run in any order): back to ``path``."""
    if drv.current_url != path.as_uri():
        assert _errors(_open(drv, path)) == []


def _shot(drv):
    from PIL import Image

    return Image.open(io.BytesIO(drv.get_screenshot_as_png())).convert("RGB")


def _region(drv, img, element_id: str) -> np.ndarray:
    r = drv.execute_script(f"var r = document.getElementById('{element_id}').getBoundingClientRect();"
                           "return [r.left, r.top, r.width, r.height, window.devicePixelRatio];")
    x, y, w, h, dpr = (float(v) for v in r)
    assert w > 100 and h > 100, (element_id, r)
    box = tuple(int(round(v * dpr)) for v in (x, y, x + w, y + h))
    assert box[3] <= img.size[1], f"{element_id} is below the screenshot"
    return np.asarray(img.crop(box), dtype=np.int16)


def _near(px: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> int:
    return int(np.sum(np.all(np.abs(px - np.array(rgb)) <= tol, axis=2)))


def _errors(log: list[dict]) -> list[dict]:
    return [e for e in log if e.get("level") == "SEVERE" or "Uncaught" in e.get("message", "")]


@pytest.fixture(scope="module")
def convert_loaded(pages, browser) -> list[dict]:
    """The wing's convert page open in the browser (once for the tests below); its console log."""
    return _open(browser, pages["convert"])


def test_convert_page_renders_in_chromium(pages, browser, convert_loaded) -> None:
    _open_again_if_left(browser, pages["convert"])
    log = convert_loaded
    assert _errors(log) == [], _errors(log)
    # nothing loaded from anywhere: the page is one file
    assert browser.execute_script("return performance.getEntriesByType('resource').length") == 0
    img = _shot(browser)
    scene = _region(browser, img, "scene")
    assert _near(scene, (255, 127, 14)) > 300  # the arm (orange)
    assert _near(scene, (85, 85, 85), 12) > 300  # the rail (grey)
    assert _near(scene, (23, 190, 207)) > 30  # the tool (cyan)
    assert _near(scene, (26, 152, 80), 30) > 300  # the path, green: every CLIK error far below 0.01 mm
    for plot in ("axes", "error", "deviation", "vdot", "feed"):
        px = _region(browser, img, plot)
        non_white = float(np.mean(np.any(px < 235, axis=2)))
        assert non_white > 0.01, (plot, non_white)
        assert _near(px, (99, 110, 250)) > 100, plot  # the first curve (plotly's first colour) is drawn


def test_moving_the_slider_changes_the_pose(pages, browser, convert_loaded) -> None:
    _open_again_if_left(browser, pages["convert"])
    browser.execute_script("window.redundpostShow(0);")
    time.sleep(1.0)
    data = page_data(pages["convert"])
    pts = frames(data)
    n = data["anim"]["n"]
    arm_trace, tool_trace = data["anim"]["arm"], data["anim"]["tool"]
    get = ("var d = document.getElementById('scene').data;"
           f"return [d[{arm_trace}].x, d[{arm_trace}].y, d[{arm_trace}].z, d[{tool_trace}].x, d[{tool_trace}].y, "
           f"d[{tool_trace}].z].map(function (a) {{ return Array.from(a); }});")
    before = _region(browser, _shot(browser), "scene")
    first = browser.execute_script(get)
    k = n - 1
    browser.execute_script(f"var s = document.getElementById('slider'); s.value = {k};"
                           "s.dispatchEvent(new Event('input'));")
    assert browser.execute_script("return document.body.getAttribute('data-frame')") == str(k)
    time.sleep(1.0)
    after = _region(browser, _shot(browser), "scene")
    moved = browser.execute_script(get)
    arm0, arm1 = np.array(first[:3]).T, np.array(moved[:3]).T
    np.testing.assert_allclose(arm0, pts[0, :-1], atol=1e-3)
    np.testing.assert_allclose(arm1, pts[k, :-1], atol=1e-3)
    np.testing.assert_allclose(np.array(moved[3:]).T[-1], FINAL_WORLD, atol=0.01)  # the TCP at the final pose
    assert arm1[0, 0] - arm0[0, 0] > 1000.0  # the carriage travelled along the rail (the planned rail: 2.37 m)
    changed = int(np.sum(np.any(np.abs(after - before) > 30, axis=2)))
    assert changed > 2000, changed  # and the picture shows it
    label = browser.execute_script("return document.getElementById('time').textContent")
    t = np.frombuffer(base64.b64decode(data["anim"]["t"]), dtype="<f4")
    assert label == f"t = {t[k]:.3f} s"


def test_collision_shapes_move_with_the_machine(pages, browser, convert_loaded) -> None:
    """The links' collision shapes (no licensed visual meshes: the URDF's shapes are drawn) follow
    the joint values in the page's script: at a frame, every drawn outline point is where
    Pinocchio's forward kinematics of that frame's joint values puts it."""
    _open_again_if_left(browser, pages["convert"])
    data = page_data(pages["convert"])
    a = data["anim"]
    m = load_machine()
    model, pdata = m.model, m.model.createData()
    Q = np.frombuffer(base64.b64decode(a["q"]), dtype="<f4").astype(float).reshape(a["n"], a["nq"])
    shapes = a["shapes"]
    assert len(shapes) >= 12  # the KR 500's carriage, base, column, arms, wrist, flange, spindle
    for k in (a["n"] // 3, a["n"] - 1):
        browser.execute_script(f"window.redundpostShow({k});")
        got = browser.execute_script(
            "var d = document.getElementById('scene').data;"
            f"return {json.dumps([s[0] for s in shapes])}.map(function (i) {{"
            " return [Array.from(d[i].x), Array.from(d[i].y), Array.from(d[i].z)]; });")
        pin.forwardKinematics(model, pdata, Q[k])
        for (index, joint, local_b64), xyz in zip(shapes, got):
            local = np.frombuffer(base64.b64decode(local_b64), dtype="<f4").astype(float).reshape(-1, 3)
            T = pdata.oMi[joint]
            want = local @ np.asarray(T.rotation).T + np.asarray(T.translation) * 1000.0
            np.testing.assert_allclose(np.array(xyz).T, want, atol=0.05)


def test_verify_page_renders_the_failing_lines_in_chromium(pages, browser) -> None:
    log = _open(browser, pages["verify_bad"])
    assert _errors(log) == [], _errors(log)
    img = _shot(browser)
    scene = _region(browser, img, "scene")
    assert _near(scene, (255, 127, 14)) > 300
    assert _near(scene, (215, 48, 39), 30) > 20  # the over-tolerance poses marked red
    rows = browser.execute_script("return document.querySelectorAll('#failing tr').length")
    assert rows - 1 == pages["failing_poses"]  # the header row and one per failing pose
    for absent in ("vdot", "error"):  # no CLIK run in verify
        assert browser.execute_script(f"return getComputedStyle(document.getElementById('{absent}')).display") == "none"
    assert not math.isnan(float(browser.execute_script("return document.getElementById('slider').max")))
