"""Parse a program with LinuxCNC's own interpreter (librs274 through the ``gcode`` module that
LinuxCNC's preview uses); run with the system Python of Debian's linuxcnc-uspace.

Usage: /usr/bin/python3 interp.py PROGRAM.ngc LETTERS      (LETTERS: e.g. XABCUVW, the axis mask)
Prints one JSON object: ok, error (interpreter message and line), counts of the canonical
STRAIGHT_TRAVERSE / STRAIGHT_FEED / ARC_FEED calls and the last position the interpreter
commanded (X Y Z A B C U V W as the canon receives them: linear letters X Y Z U V W in inches,
A B C in degrees).

Tool words: LinuxCNC 2.9's interpreter reads tool data from a shared tool mmap that a running
LinuxCNC creates; without one, a T word crashes the gcode module (segmentation fault). As a
colleague found, libtooldata creates a private one: the mmap file is
``$HOME/.tool.mmap``, so HOME points at a temporary folder, ``tool_mmap_creator`` makes it (from a
zeroed EMC_TOOL_STAT), and ``tooldata_load`` reads a tool table with tools T1..T99 into it, as
the exported configuration's tool.tbl does.
"""

import ctypes
import json
import os
import sys
import tempfile


def private_tool_table(tools=99):
    """A tool mmap of its own in a temporary HOME with tools T1..T``tools`` (zero offsets)."""
    home = tempfile.mkdtemp(prefix="rp-lcnc-tools.")
    os.environ["HOME"] = home
    lib = ctypes.CDLL("libtooldata.so.0")
    tool_stat = ctypes.create_string_buffer(1 << 20)  # a zeroed stand-in for EMC_TOOL_STAT
    if lib._Z17tool_mmap_creatorPK13EMC_TOOL_STATi(tool_stat, 0) != 0:
        raise RuntimeError("tool_mmap_creator failed")
    if lib._Z14tool_mmap_userv() != 0:
        raise RuntimeError("tool_mmap_user failed")
    lib._Z13tooldata_initb(ctypes.c_bool(False))
    table = os.path.join(home, "tool.tbl")
    with open(table, "w") as fh:
        fh.writelines("T%d P%d Z0 D0\n" % (i, i) for i in range(1, tools + 1))
    if lib._Z13tooldata_loadPKcPPc(table.encode(), None) != 0:
        raise RuntimeError("tooldata_load failed")


private_tool_table()
import gcode  # noqa: E402  (after the tool mmap exists)

BITS = {c: 1 << i for i, c in enumerate("XYZABCUVW")}


class Canon:
    """The interpreter's callbacks: counts moves, remembers the last position; others are no-ops."""

    def __init__(self, mask):
        self.mask = mask
        self.traverse = self.feed = self.arcs = 0
        self.last = None
        fd, self.parameter_file = tempfile.mkstemp(suffix=".var")
        os.close(fd)

    def get_axis_mask(self):
        return self.mask

    def get_external_length_units(self):
        return 1 / 25.4  # a mm machine: inches per machine unit

    def get_external_angular_units(self):
        return 1.0

    def get_tool(self, n):
        return (n,) + (0.0,) * 9 + (10.0, 0.0, 0.0, 0)

    def get_block_delete(self):
        return False

    def check_abort(self):
        return False

    def straight_traverse(self, *pos):
        self.traverse += 1
        self.last = pos

    def straight_feed(self, *pos):
        self.feed += 1
        self.last = pos

    def arc_feed(self, *args):
        self.arcs += 1

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return lambda *a, **k: None


def main():
    program, letters = sys.argv[1], sys.argv[2]
    canon = Canon(sum(BITS[c] for c in letters))
    rc, line = gcode.parse(program, canon, "G21", "G17 G21 G40 G49 G54 G80 G90 G94")
    out = {"ok": rc <= gcode.MIN_ERROR, "rc": rc, "traverse": canon.traverse, "feed": canon.feed,
           "arcs": canon.arcs,
           "last": None if canon.last is None else list(canon.last[:9])}
    if not out["ok"]:
        out["error"] = gcode.strerror(rc)
        out["error_line"] = line - 1
    print(json.dumps(out))


if __name__ == "__main__":
    main()
