"""The firmware's multiply-accumulate unit: a ring of int32 samples and int64 dot products over it
(runtime, integers only).

A Grünwald–Letnikov operator is one MAC per sample of memory (``acc += d[j]·e[k−j]``, as a DSP's
MAC instruction or a Cortex-M4's SMLAL runs it). The model runs that loop as a numpy dot product
of two int64 vectors: the same integer arithmetic, exact, because the weights' block format
(tables.block_weights) keeps every partial sum below 2^62, so int64 never wraps; a pure-Python
loop would cost ~25 ns per tap, ~0.5 ms per step at N = 10,000. No float exists here: the arrays
are int64 and the result is returned as a Python int.
"""

from __future__ import annotations

import numpy as np


class SampleRing:
    """The last N samples, newest first, always as one contiguous window: a mirrored ring of 2N
    int64 words (each sample is written at ``p`` and ``p + N``; the window is ``buf[p:p + N]``).
    A C port holds N int32 words and splits the MAC at the wrap, or keeps the mirror."""

    __slots__ = ("buf", "head", "n")

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f"a sample ring needs at least one sample, got {n}")
        self.n = n
        self.buf = np.zeros(2 * n, dtype=np.int64)
        self.head = 0

    def reset(self) -> None:
        """All samples 0 (the history before the first sample)."""
        self.buf[:] = 0
        self.head = 0

    def push(self, x: int) -> None:
        """Insert the newest sample (an int32 value)."""
        n = self.n
        p = self.head - 1 if self.head else n - 1
        self.head = p
        buf = self.buf
        buf[p] = x
        buf[p + n] = x

    def window(self) -> np.ndarray:
        """The N samples, newest first (a view: valid until the next push)."""
        p = self.head
        return self.buf[p : p + self.n]

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        return iter(int(v) for v in self.window())


def weight_vector(table) -> np.ndarray:
    """A const table of integer weights as the int64 vector :func:`mac` takes (configure time)."""
    return np.asarray(list(table), dtype=np.int64)


def mac(weights: np.ndarray, window: np.ndarray) -> int:
    """Σ_j weights[j]·window[j] with an int64 accumulator (both int64 vectors of one length)."""
    return int(np.dot(weights, window))
