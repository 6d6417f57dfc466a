"""redundpost: G-code post-processor for kinematically redundant robots.

Reads 6-axis Cartesian G-code (X Y Z A B C), resolves the redundant rail axis by closed-loop inverse
kinematics (CLIK) at the controller's IPO clock, and writes a 7-axis joint-space program plus an
error report. The public Python API is re-exported here; the CLI (:mod:`redundpost.cli`) is a thin
layer over it.
"""

from __future__ import annotations

__version__ = "0.1.0"
