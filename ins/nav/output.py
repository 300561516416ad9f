"""The navigator's solution rows: which samples are output (all, or the first of each 1/rate bin of
navigator time) and the rows gathered until they are collected."""
from __future__ import annotations

import math

import numpy as np

from ins.strapdown import nom_to_solution
from ins.types import SolutionBatch


def first_in_bins(ts: np.ndarray, rate_hz: float | None, last_bin: float):
    """(mask, last bin): every sample for no rate, else the first sample of each 1/rate bin after
    ``last_bin`` (bins numbered floor(t·rate), with 1e-9 so a stamp on a bin edge opens it)."""
    n = len(ts)
    if rate_hz is None or rate_hz <= 0:
        return np.ones(n, dtype=bool), last_bin
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out, last_bin
    b = np.floor(ts * rate_hz + 1e-9)
    first = np.r_[True, b[1:] != b[:-1]] & (b > last_bin)
    out[first] = True
    return out, max(last_bin, float(b[-1]))


class OutputRows:
    def __init__(self, rate_hz: float | None) -> None:
        self.rate_hz = rate_hz
        self.last_bin = -math.inf
        self._parts: list = []

    def mask(self, ts: np.ndarray) -> np.ndarray:
        """Output mask of samples about to be run; the bin moves past them."""
        m, self.last_bin = first_in_bins(ts, self.rate_hz, self.last_bin)
        return m

    def peek(self, ts: np.ndarray) -> np.ndarray:
        """Output mask of samples that may be run (the bin does not move: :meth:`ran` says how far)."""
        return first_in_bins(ts, self.rate_hz, self.last_bin)[0]

    def ran(self, t_last: float) -> None:
        """The samples up to t_last were run."""
        if self.rate_hz is not None and self.rate_hz > 0:
            self.last_bin = max(self.last_bin, float(np.floor(t_last * self.rate_hz + 1e-9)))

    def add(self, ts: np.ndarray, nom: np.ndarray, sig: np.ndarray) -> None:
        if len(nom):
            self._parts.append((ts, nom, sig))

    def take(self) -> SolutionBatch:
        if not self._parts:
            return SolutionBatch.empty()
        p = self._parts
        self._parts = []
        return nom_to_solution(np.concatenate([x[0] for x in p]), np.vstack([x[1] for x in p]),
                               np.vstack([x[2] for x in p]))
