"""Reading written krl programs by hand in the tests (regular expressions over the main program
and its modules, not redundpost's reader: an independent view of what the files hold)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TARGET = re.compile(r"SPTP \{(.*)\}")


@dataclass
class SplineBlock:
    """One PTP_SPLINE ... ENDSPLINE block: its body lines (stripped), targets (k, axes) in KRL
    component order (A1..A6 then E1..), segment times (k - 1,) s from PART and END."""

    module: str
    body: list[str]
    targets: np.ndarray
    times: np.ndarray


@dataclass
class Program:
    """A krl program in file order: ``items`` are ("block", SplineBlock), ("wait", s),
    ("line", text) for every statement or comment between blocks (main program and modules)."""

    main: list[str]
    items: list[tuple[str, object]] = field(default_factory=list)

    @property
    def blocks(self) -> list[SplineBlock]:
        return [v for k, v in self.items if k == "block"]


def target(text: str) -> list[float]:
    return [float(c.split()[1]) for c in TARGET.search(text).group(1).split(",")]


def read_program(main: Path) -> Program:
    lines = main.read_bytes().decode("utf-8-sig").split("\r\n")
    prog = Program(lines)
    for line in lines:
        text = line.strip()
        call = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)\( \)", text)
        if call:
            _module(main.with_name(call.group(1) + ".src"), prog)
        elif (w := re.fullmatch(r"WAIT SEC ([0-9.]+)", text)):
            prog.items.append(("wait", float(w.group(1))))
        elif text:
            prog.items.append(("line", text))
    return prog


def _module(path: Path, prog: Program) -> None:
    body: list[str] | None = None
    for line in path.read_bytes().decode("utf-8-sig").split("\r\n"):
        text = line.strip()
        if text == "PTP_SPLINE":
            body = []
        elif text == "ENDSPLINE":
            targets = np.array([target(t) for t in body if t.startswith("SPTP")])
            parts = np.array([float(t.split("=")[1]) for t in body if t.startswith("TIME_BLOCK PART")])
            end = [float(t.split("=")[1]) for t in body if t.startswith("TIME_BLOCK END")][0]
            prog.items.append(("block", SplineBlock(path.stem, body, targets, parts / 100.0 * end)))
            body = None
        elif body is not None:
            body.append(text)
        elif (w := re.fullmatch(r"WAIT SEC ([0-9.]+)", text)):
            prog.items.append(("wait", float(w.group(1))))
        elif text and not text.startswith(("DEF ", "END")):
            prog.items.append(("line", text))
