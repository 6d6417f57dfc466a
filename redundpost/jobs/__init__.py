"""What the commands do: convert, batch, check, tune, and where batch's and tune's tasks run.

The modules are imported by the command that needs them (a plain ``convert`` does not import the
process pool of :mod:`redundpost.jobs.executor` or Dask); the one default the CLI reads before any
command runs lives here, so reading it imports nothing.
"""

#: s: how long a ``--scheduler`` address may take to answer (and to have at least one worker)
CONNECT_TIMEOUT_S = 10.0
