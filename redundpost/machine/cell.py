"""The cell around the machine: obstacles, the clearance the arm must keep, pairs not checked.

A cell file (``--cell FILE``) and the machine TOML's ``[cell]`` table take the same keys (units:
mm, deg; every other key is refused)::

    min_clearance_mm = 10.0          # >= 0: a distance between two bodies below this fails the verdict
    exclude_pairs = [["link_2", "fixture"]]   # pairs of bodies never checked (URDF links, obstacle names)
    [[obstacles]]                    # in the machine TOML: [[cell.obstacles]]
    name* = "fixture"                # unique, not a URDF link's name
    shape* = "box"                   # "box" | "cylinder" | "sphere" | "mesh"
    size = [400.0, 300.0, 200.0]     # box: edge lengths X Y Z, mm, each > 0 (centred on its pose)
    radius = 50.0                    # cylinder, sphere: mm, > 0
    length = 300.0                   # cylinder: mm, > 0, along its z axis, centred on its pose
    file = "part.stl"                # mesh: binary or ASCII STL in mm, relative to the file naming it
    pose = [x, y, z, a, b, c]        # mm, KUKA ABC deg (R = Rz(a) Ry(b) Rx(c)); default all 0
    frame = "world"                  # "world" (the URDF's root link) or "program" (the program frame)

``--cell`` replaces the machine's obstacles and ``min_clearance_mm``; the ``exclude_pairs`` of both
apply (the machine's describe its own geometry). Self-collision of the machine is checked with or
without a cell, at the machine's ``min_clearance_mm`` (default :data:`DEFAULT_MIN_CLEARANCE_MM`).

Every bad key or value is a :class:`CellError` naming the file, the line where it can be found,
and what is wrong. Internally everything is SI (m, rad).
"""

from __future__ import annotations

import hashlib
import math
import re
import struct
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from redundpost.errors import MachineError
from redundpost.machine.reading import read_regular_file

DEFAULT_MIN_CLEARANCE_MM = 10.0
"""Clearance below which two bodies fail the verdict when neither the machine nor the cell says."""
CLEARANCE_WARN_FACTOR = 2.0
"""The per-line status warns below this many times ``min_clearance_mm`` (and fails below it)."""
SHAPES = ("box", "cylinder", "sphere", "mesh")
FRAMES = ("world", "program")
CELL_KEYS = ("min_clearance_mm", "exclude_pairs", "obstacles")
OBSTACLE_KEYS = ("name", "shape", "size", "radius", "length", "file", "pose", "frame")
MAX_CELL_BYTES = 1 << 20
"""Largest cell file read (1 MiB)."""
MAX_MESH_BYTES = 256 << 20
"""Largest STL file read (256 MiB)."""
MAX_SIZE_MM = 1e6
"""Largest obstacle dimension or pose component, mm (1 km: no cell is larger)."""


class CellError(MachineError):
    """A bad cell file or ``[cell]`` table: ``FILE:LINE: message`` (line 0: not known)."""

    def __init__(self, message: str, file: str, line: int = 0) -> None:
        super().__init__(message, file)
        self.line = line

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.message}" if self.line else f"{self.file}: {self.message}"


@dataclass(frozen=True)
class Obstacle:
    """One obstacle, SI: ``size`` (box edges, m), ``radius``/``length`` (m), ``triangles`` (mesh:
    (n, 3, 3) vertices in m in the obstacle's frame), ``pose`` (x, y, z m, a, b, c rad in ``frame``)."""

    name: str
    shape: str
    pose: tuple[float, ...]
    frame: str = "world"
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    triangles: np.ndarray | None = field(default=None, compare=False, repr=False)
    file: str = ""  # the file it was given in (for errors found later: an exclude pair, a name)
    line: int = 0


@dataclass(frozen=True)
class Cell:
    """The obstacles, the clearance every pair must keep (m) and the pairs not checked."""

    min_clearance_m: float = DEFAULT_MIN_CLEARANCE_MM / 1000.0
    obstacles: tuple[Obstacle, ...] = ()
    exclude_pairs: tuple[tuple[str, str], ...] = ()
    file: str = ""  # where it was read ("" : the default, no cell given)
    given: bool = False  # a cell with obstacles was given (--cell or [cell] obstacles)
    digest: str = ""  # a cell file's: :func:`cell_digest` of its bytes and its meshes' triangles

    @property
    def min_clearance_mm(self) -> float:
        return self.min_clearance_m * 1000.0

    def replaced_by(self, other: "Cell") -> "Cell":
        """``other`` (a --cell file) in place of this one (the machine's), keeping this one's exclusions."""
        pairs = tuple(dict.fromkeys(self.exclude_pairs + other.exclude_pairs))
        return Cell(other.min_clearance_m, other.obstacles, pairs, other.file, True, other.digest)


def load_cell(path: str | Path) -> Cell:
    """A cell file (module docstring); :class:`CellError` on anything wrong with it."""
    path = Path(path)
    data = read_regular_file(path, MAX_CELL_BYTES, "cell file", str(path), "--cell: ")
    try:
        text = data.decode("utf-8").lstrip("\ufeff")
    except UnicodeDecodeError as err:
        raise CellError(f"not UTF-8 text (byte 0x{data[err.start]:02x})", str(path),
                        data[: err.start].count(b"\n") + 1) from None
    try:
        cfg = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+)", str(err))
        raise CellError(f"malformed TOML: {err}", str(path), int(m.group(1)) if m else 0) from None
    cell = parse_cell(cfg, path, text, "")
    return replace(cell, digest=cell_digest(data, cell.obstacles))


DIGEST_HEX = 16
"""Hex digits of a cell's digest in a program's header (64 bits of SHA-256)."""


def cell_digest(data: bytes, obstacles: tuple[Obstacle, ...]) -> str:
    """SHA-256 of a cell file's bytes and, in order, its mesh obstacles' triangles (m, float64
    little-endian), as :data:`DIGEST_HEX` hex digits: what a program's header records of the cell
    it was converted in, so verify finds a changed cell file or mesh."""
    h = hashlib.sha256(data)
    for ob in obstacles:
        if ob.triangles is not None:
            h.update(np.ascontiguousarray(ob.triangles, dtype="<f8").tobytes())
    return h.hexdigest()[:DIGEST_HEX]


def parse_cell(cfg: Any, path: Path, text: str, table: str) -> Cell:
    """A parsed cell (``table``: ``"cell"`` for the machine TOML's ``[cell]``, ``""`` for a cell file)."""
    where = f"[{table}] " if table else ""
    lines = _Lines(text, table)
    if not isinstance(cfg, dict):
        raise CellError(f"{where}must be a table", str(path))
    unknown = [k for k in cfg if k not in CELL_KEYS]
    if unknown:
        raise CellError(f"{where}unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
                        f"(known: {', '.join(CELL_KEYS)})", str(path), lines.key(unknown[0]))
    clearance = cfg.get("min_clearance_mm", DEFAULT_MIN_CLEARANCE_MM)
    if not _number(clearance) or not 0 <= clearance <= MAX_SIZE_MM:
        raise CellError(f"{where}min_clearance_mm: must be a number >= 0 (mm), got {clearance!r}", str(path),
                        lines.key("min_clearance_mm"))
    pairs_raw = cfg.get("exclude_pairs", [])
    if not isinstance(pairs_raw, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(n, str) and n for n in p) for p in pairs_raw):
        raise CellError(f"{where}exclude_pairs: need a list of pairs of names [[\"a\", \"b\"], ...], "
                        f"got {pairs_raw!r}", str(path), lines.key("exclude_pairs"))
    entries = cfg.get("obstacles", [])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise CellError(f"{where}obstacles: must be an array of tables [[{table + '.' if table else ''}obstacles]]",
                        str(path), lines.key("obstacles"))
    obstacles = tuple(_obstacle(e, i, path, lines) for i, e in enumerate(entries))
    names = [o.name for o in obstacles]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise CellError(f"obstacle {i + 1}: name {name!r} used twice", str(path), obstacles[i].line)
    return Cell(float(clearance) / 1000.0, obstacles, tuple((a, b) for a, b in pairs_raw), str(path),
                bool(obstacles))


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _obstacle(e: dict[str, Any], i: int, path: Path, lines: "_Lines") -> Obstacle:
    line = lines.obstacle(i)
    where = f"obstacle {i + 1}"

    def fail(key: str, what: str) -> CellError:
        return CellError(f"{where} {key}: {what}", str(path), lines.obstacle_key(i, key) or line)

    unknown = [k for k in e if k not in OBSTACLE_KEYS]
    if unknown:
        raise fail(unknown[0], f"unknown key (known: {', '.join(OBSTACLE_KEYS)})")
    name = e.get("name")
    if not isinstance(name, str) or not name:
        raise fail("name", f"required, a non-empty string, got {name!r}")
    where = f"obstacle {i + 1} ({name})"
    shape = e.get("shape")
    if shape not in SHAPES:
        raise fail("shape", f"must be one of {', '.join(SHAPES)}, got {shape!r}")
    needed = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",), "mesh": ("file",)}[shape]
    for key in needed:
        if key not in e:
            raise fail(key, f"required for shape {shape!r}")
    for key in ("size", "radius", "length", "file"):
        if key in e and key not in needed:
            raise fail(key, f"not a key of shape {shape!r} (it takes {', '.join(needed)})")
    frame = e.get("frame", "world")
    if frame not in FRAMES:
        raise fail("frame", f"must be \"world\" or \"program\", got {frame!r}")
    pose = e.get("pose", [0.0] * 6)
    if not isinstance(pose, list) or len(pose) != 6 or not all(_number(v) and abs(v) <= MAX_SIZE_MM for v in pose):
        raise fail("pose", f"need six finite numbers [x, y, z, a, b, c] (mm, deg), got {pose!r}")
    pose_si = tuple(float(v) / 1000.0 for v in pose[:3]) + tuple(math.radians(float(v)) for v in pose[3:])
    size = radius = length = None
    triangles = None
    if shape == "box":
        s = e["size"]
        if not isinstance(s, list) or len(s) != 3 or not all(_number(v) and 0 < v <= MAX_SIZE_MM for v in s):
            raise fail("size", f"need three positive numbers [x, y, z] (mm), got {s!r}")
        size = tuple(float(v) / 1000.0 for v in s)
    for key in ("radius", "length"):
        if key in needed:
            v = e[key]
            if not _number(v) or not 0 < v <= MAX_SIZE_MM:
                raise fail(key, f"must be a positive number (mm), got {v!r}")
            if key == "radius":
                radius = float(v) / 1000.0
            else:
                length = float(v) / 1000.0
    if shape == "mesh":
        f = e["file"]
        if not isinstance(f, str) or not f:
            raise fail("file", f"must be a file name, got {f!r}")
        try:
            triangles = read_stl(path.parent / f) / 1000.0
        except CellError as err:
            raise fail("file", err.message) from None
    return Obstacle(name, shape, pose_si, frame, size, radius, length, triangles, str(path), line)  # type: ignore[arg-type]


def read_stl(path: Path) -> np.ndarray:
    """The triangles (n, 3, 3) of a binary or ASCII STL file, in the file's units; CellError if it
    is neither or holds no triangle."""

    try:
        data = read_regular_file(path, MAX_MESH_BYTES, "STL file", str(path))
    except MachineError as err:
        raise CellError(err.message, str(path)) from None
    if len(data) >= 84:
        n = struct.unpack_from("<I", data, 80)[0]
        if len(data) == 84 + 50 * n and n > 0:  # binary: 80-byte header, count, 50 bytes per triangle
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            tri = rec["v"].astype(float)
            if not np.all(np.isfinite(tri)):
                raise CellError(f"STL file {path}: a vertex is not a finite number", str(path))
            return tri
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise CellError(f"STL file {path}: neither a binary STL (size 84 + 50 n bytes) nor ASCII STL",
                        str(path)) from None
    if not text.lstrip().startswith("solid"):
        raise CellError(f"STL file {path}: not an STL file (ASCII STL starts with 'solid')", str(path))
    values = re.findall(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)", text)
    try:
        v = np.array(values, dtype=float)
    except ValueError:
        raise CellError(f"STL file {path}: a vertex is not three numbers", str(path)) from None
    if len(v) == 0 or len(v) % 3 or not np.all(np.isfinite(v)):
        raise CellError(f"STL file {path}: no triangles (or a vertex count not a multiple of 3)", str(path))
    return v.reshape(-1, 3, 3)


class _Lines:
    """Where keys are in the TOML text (tomllib gives values, not lines): the line of the k-th
    obstacle's header, and of a key inside it or at the top of the table."""

    def __init__(self, text: str, table: str) -> None:
        self.rows = text.splitlines()
        prefix = re.escape(table + ".") if table else ""
        header = re.compile(r"^\s*\[\[\s*" + prefix + r"obstacles\s*\]\]")
        self.headers = [i + 1 for i, r in enumerate(self.rows) if header.match(r)]
        top = re.compile(r"^\s*\[\s*" + re.escape(table) + r"\s*\]") if table else None
        any_header = re.compile(r"^\s*\[")
        start = 0
        if top is not None:
            start = next((i + 1 for i, r in enumerate(self.rows) if top.match(r)), 0)
        end = next((i for i in range(start, len(self.rows)) if any_header.match(self.rows[i])), len(self.rows))
        self.top = (start, end)
        self.any_header = any_header

    def _find(self, key: str, lo: int, hi: int) -> int:
        pat = re.compile(r"^\s*" + re.escape(key) + r"\s*=")
        return next((i + 1 for i in range(lo, hi) if pat.match(self.rows[i])), 0)

    def key(self, key: str) -> int:
        return self._find(key, *self.top)

    def obstacle(self, i: int) -> int:
        return self.headers[i] if i < len(self.headers) else 0

    def obstacle_key(self, i: int, key: str) -> int:
        start = self.obstacle(i)
        if not start:
            return 0
        end = next((j for j in range(start, len(self.rows)) if self.any_header.match(self.rows[j])), len(self.rows))
        return self._find(key, start, end)
