"""The machine: its kinematic model, axes and limits (:mod:`redundpost.machine.model`).

``load_machine`` is re-exported here: ``from redundpost.machine import load_machine`` is the import
the reference LinuxCNC harness (``shared/tools/linuxcnc/tcp_dev.py``) and scripts written against
redundpost 0.1 use.
"""

from redundpost.machine.model import load_machine

__all__ = ["load_machine"]
