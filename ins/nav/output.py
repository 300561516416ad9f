"""The navigator's solution rows: which samples are output (all, or the first of each 1/rate bin of
navigator time) and the rows gathered until they are collected."""
from __future__ import annotations

import math

import numpy as np

from ins.log.solution import first_in_bins
from ins.strapdown import nom_to_solution
from ins.types import SolutionBatch


def output_mask(ts: np.ndarray, rate_hz: float | None, last_bin: float):
    """(mask, last bin): every sample for no rate, else the first sample of each 1/rate bin after
    ``last_bin`` (:func:`ins.log.solution.first_in_bins`; 1e-9 so a stamp a rounding error below
    a bin edge opens the next bin)."""
    if rate_hz is None or rate_hz <= 0:
        return np.ones(len(ts), dtype=bool), last_bin
    if len(ts) == 0:
        return np.zeros(0, dtype=bool), last_bin
    return first_in_bins(ts, rate_hz, last_bin, eps=1e-9)


class OutputRows:
    def __init__(self, rate_hz: float | None) -> None:
        self.rate_hz = rate_hz
        self.last_bin = -math.inf
        self._parts: list = []

    def mask(self, ts: np.ndarray) -> np.ndarray:
        """Output mask of samples about to be run; the bin moves past them."""
        m, self.last_bin = output_mask(ts, self.rate_hz, self.last_bin)
        return m

    def peek(self, ts: np.ndarray) -> np.ndarray:
        """Output mask of samples that may be run (the bin does not move: :meth:`ran` says how far)."""
        return output_mask(ts, self.rate_hz, self.last_bin)[0]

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
