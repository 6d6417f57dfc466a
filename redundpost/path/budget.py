"""How long a program may run and how many IPO samples (blocks) it may make: a typo such as
``G1 X6000 F0.1`` (F100 meant) plans 3.6e6 s of motion, about 9e8 samples and ~90 GB of output.

The sampler asks the budget about every batch of planned blocks *before* sampling it (the block
times are known from the time law then), so a program over the budget is refused at the block
that takes it over, after only the work of the blocks before it. Defaults (documented in the
README): 24 h of motion (:data:`MAX_DURATION_S`) and 25 million IPO samples
(:data:`MAX_SAMPLES`, about 28 h at the 4 ms clock and ~2.5 GB of joint program at one block
per sample); ``convert --max-duration S`` / ``--max-blocks N`` set others, 0 means no limit.
The sample count bounds the blocks written (a block is a kept sample).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from redundpost.errors import GcodeError, UsageError

MAX_DURATION_S = 86400.0
"""Default longest planned motion, s (24 h)."""
MAX_SAMPLES = 25_000_000
"""Default most IPO samples (each at most one written block)."""
HARD_MAX_S = 1e9
"""Planned motion refused even without a limit, s (31 years; keeps the grid indices in int64)."""


@dataclass(frozen=True)
class Budget:
    """Limits of one run: ``max_duration_s`` (s) and ``max_samples``; None: unlimited."""

    max_duration_s: float | None = MAX_DURATION_S
    max_samples: int | None = MAX_SAMPLES
    file: str = "<input>"

    @classmethod
    def from_options(cls, max_duration_s: float | None = None, max_blocks: int | None = None,
                     file: str = "<input>") -> "Budget":
        """From the CLI's options: None takes the default, 0 means unlimited; negative or not
        finite is a :class:`UsageError`."""
        if max_duration_s is not None and not (max_duration_s >= 0 and np.isfinite(max_duration_s)):
            raise UsageError(f"--max-duration must be a number of seconds >= 0 (0: no limit), got {max_duration_s:g}")
        if max_blocks is not None and max_blocks < 0:
            raise UsageError(f"--max-blocks must be >= 0 (0: no limit), got {max_blocks}")
        dur = MAX_DURATION_S if max_duration_s is None else (float(max_duration_s) or None)
        blocks = MAX_SAMPLES if max_blocks is None else (int(max_blocks) or None)
        return cls(dur, blocks, file)

    def check_duration(self, lines: np.ndarray, t_end: np.ndarray) -> None:
        """A batch of planned blocks: source ``lines`` and the program time at each block's end
        (s). Raise :class:`GcodeError` at the first block over the limit (over :data:`HARD_MAX_S`
        even without one: the sample grid's indices would overflow)."""
        reach = "the planned motion reaches {:.6g} s by the end of this block, "
        self._refuse_first(~(t_end <= HARD_MAX_S), lines, t_end,
                           reach + f"more than redundpost can sample ({HARD_MAX_S:g} s)")
        if self.max_duration_s is not None:
            self._refuse_first(t_end > self.max_duration_s, lines, t_end,
                               reach + f"over the limit of {self.max_duration_s:g} s (a feed typo? "
                               "--max-duration S allows longer programs)")

    def check_samples(self, lines: np.ndarray, samples_after: np.ndarray) -> None:
        """The sample count once each block of the batch is sampled; :class:`GcodeError` at the
        first block over the limit."""
        if self.max_samples is not None:
            self._refuse_first(samples_after > self.max_samples, lines, samples_after.astype(np.int64),
                               "the program makes {:,} IPO samples by the end of this block, over the "
                               f"limit of {self.max_samples:,} samples (each at most one written block; "
                               "--max-blocks N allows more)")

    def _refuse_first(self, over: np.ndarray, lines: np.ndarray, values: np.ndarray, message: str) -> None:
        """:class:`GcodeError` at the first block where ``over`` holds; ``message`` formats its value."""
        hit = np.flatnonzero(over)
        if len(hit):
            k = int(hit[0])
            value = values[k].item()
            raise GcodeError(message.format(value), self.file, int(lines[k]), 1)
