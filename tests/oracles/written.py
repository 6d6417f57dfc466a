"""Reading a written rs274-named joint program by hand in the tests (regular expressions, not
redundpost's readers: an independent view of what the file holds)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def written_motion(out: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Values (k, axes) in mm / deg of the written blocks (every line with ``E1=``) and the block
    times (k - 1,) s of all but the first (G0 to the start): 60 / F."""
    vals, dts = [], []
    for line in out.read_text().splitlines():
        if "E1=" not in line:
            continue
        words = dict(re.findall(r"([A-Z][A-Z0-9_]*)=(-?[0-9.]+)", line))
        vals.append([float(words[n]) for n in names])
        f = re.search(r" F([0-9.]+)", line)
        if len(vals) > 1:
            dts.append(60.0 / float(f.group(1)))
    return np.array(vals), np.array(dts)


def written_blocks(out: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`written_motion`'s values and each block's written time (s): the first block at 0,
    then the sum of the block times."""
    values, dts = written_motion(out, names)
    return values, np.concatenate([[0.0], np.cumsum(dts)])
