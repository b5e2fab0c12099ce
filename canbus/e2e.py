"""End-to-end protection of a frame stream's sequence counter (AUTOSAR E2E style).

The feedback frames carry the low 16 bits of the plant's tick index k. A receiver that adopted
whatever sequence arrived could be steered by one foreign frame: a SpeedFeedback 30,000 ahead
would make every real sample look old for 3 s. :class:`SequenceWindow` accepts a frame only when
its k is ahead of the last accepted one by at most ``window`` (the plant skips periods when it is
preempted: a few, rarely tens); a jump beyond is rejected and counted, and adopted only when
``confirm`` frames in a row follow it one window apart each (the real stream after a long stall
does; one forged frame does not). Integer arithmetic only: it runs on the per-sample path.
"""

from __future__ import annotations

from canbus.frames import seq_unwrap

SEQ_WINDOW = 64  # [ticks] largest forward jump accepted at once: 6.4 ms of skipped periods at 10 kHz
SEQ_CONFIRM = 3  # frames in a row that re-synchronise the window after a longer jump


class SequenceWindow:
    """The accepted sequence of one frame stream; :meth:`accept` judges each frame's 16-bit seq."""

    __slots__ = ("_cand", "_cand_run", "confirm", "last", "out_of_window", "resyncs", "stale", "window")

    def __init__(self, window: int = SEQ_WINDOW, confirm: int = SEQ_CONFIRM) -> None:
        self.window = window
        self.confirm = confirm
        self.last = -1  # k of the last accepted frame (-1: none yet: the first frame sets it)
        self.stale = 0  # frames at or behind the last accepted k (duplicates, reordered, old)
        self.out_of_window = 0  # frames further ahead than the window, rejected (confirm - 1 per resync)
        self.resyncs = 0  # times a confirmed run of frames moved the window
        self._cand = -1
        self._cand_run = 0

    def accept(self, seq: int) -> int:
        """The frame's k when it is accepted, else -1 (counted as stale or out of window)."""
        if self.last < 0:
            self.last = seq
            return seq
        k = seq_unwrap(self.last, seq)
        d = k - self.last
        if d <= 0:
            self.stale += 1
            return -1
        if d <= self.window:
            self.last = k
            self._cand_run = 0
            return k
        if self._cand_run and 0 < k - self._cand <= self.window:
            self._cand_run += 1
        else:
            self._cand_run = 1
        self._cand = k
        if self._cand_run >= self.confirm:  # the third in a row is accepted: confirm - 1 were rejected
            self.resyncs += 1
            self.last = k
            self._cand_run = 0
            return k
        self.out_of_window += 1
        return -1

    def counters(self) -> dict[str, int]:
        return {"stale": self.stale, "out_of_window": self.out_of_window, "resyncs": self.resyncs}
