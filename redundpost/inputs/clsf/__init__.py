"""Siemens NX CLSF cutter-location files (``--input-dialect clsf``): :mod:`redundpost.inputs.clsf.reader`."""

from redundpost.inputs.clsf.reader import DIALECT, NURBS_TOL, read_file, read_lines_of, read_text

__all__ = ["DIALECT", "NURBS_TOL", "read_file", "read_lines_of", "read_text"]
